"""Shared helpers of the native-FMU tests: build once per test process, drive FMUs with fmpy, the C host."""
import functools
import shutil
import subprocess
import sys
import tempfile
import atexit
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from fmus.native import build_native  # noqa: E402

BLOCKS = ("SteeringColumn", "LuGreTire", "EpsEcu")
VERSIONS = (2, 3)
_TMP = Path(tempfile.mkdtemp(prefix="eps-native-tests-"))
atexit.register(shutil.rmtree, _TMP, ignore_errors=True)


@functools.lru_cache(maxsize=None)
def native_fmus():
    """{(block, fmi version): path} of the six native FMUs, built from the current sources into a temp dir."""
    return {(b, v): p for b, v, p, _ in build_native.build_all(_TMP / "native", BLOCKS, VERSIONS)}


def fmi_include():
    return build_native.fmi_include_dir()


@functools.lru_cache(maxsize=None)
def host_binary():
    """tests/native/fmu_host.c compiled with the system compiler."""
    out = _TMP / "fmu_host"
    subprocess.run([build_native.compiler(), "-std=c99", "-O1", "-Wall", "-Wextra", "-Werror",
                    f"-I{fmi_include()}", str(Path(__file__).with_name("fmu_host.c")), "-o", str(out), "-ldl"],
                   check=True, capture_output=True, text=True)
    return out


@functools.lru_cache(maxsize=None)
def unpacked(path):
    """Folder with the extracted FMU (cached per path)."""
    return Path(extract(str(path), str(_TMP / "x" / f"{Path(path).parent.name}-{Path(path).stem}")))


def binary_of(path):
    md = read_model_description(str(path))
    plat = "linux64" if md.fmiVersion == "2.0" else "x86_64-linux"
    return unpacked(path) / "binaries" / plat / f"{md.coSimulation.modelIdentifier}.so"


def token_of(path):
    md = read_model_description(str(path))
    return md.guid if md.fmiVersion == "2.0" else md.instantiationToken


def run_host(*args, timeout=60):
    """Run the C host; returns the CompletedProcess (a crash shows as a negative returncode)."""
    return subprocess.run([str(host_binary())] + [str(a) for a in args], capture_output=True, text=True,
                          timeout=timeout)


class Fmu:
    """One instance of an FMI 2 or FMI 3 FMU (Co-Simulation or Model Exchange) by variable name, with logs."""

    def __init__(self, path, interface="CoSimulation", name="t"):
        from fmpy.fmi2 import FMU2Model, FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, \
            fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2StepFinishedTYPE, calloc, free
        from fmpy.fmi3 import FMU3Model, FMU3Slave
        self.md = read_model_description(str(path))
        self.version = 2 if self.md.fmiVersion == "2.0" else 3
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.messages = []
        directory = str(unpacked(path))
        ident = self.md.coSimulation.modelIdentifier
        if self.version == 2:
            cls = FMU2Slave if interface == "CoSimulation" else FMU2Model
            self.fmu = cls(guid=self.md.guid, unzipDirectory=directory, modelIdentifier=ident, instanceName=name)

            def log(env, inst, status, category, message):
                self.messages.append(message.decode(errors="replace"))
            self._logger = fmi2CallbackLoggerTYPE(log)
            cb = fmi2CallbackFunctions()
            cb.logger = self._logger
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            cb.stepFinished = fmi2StepFinishedTYPE()
            self._cb = cb
            self.fmu.instantiate(callbacks=cb)
        else:
            cls = FMU3Slave if interface == "CoSimulation" else FMU3Model
            self.fmu = cls(guid=self.md.instantiationToken, unzipDirectory=directory, modelIdentifier=ident,
                           instanceName=name)

            def log(env, status, category, message):
                self.messages.append(message.decode(errors="replace"))
            self.fmu.instantiate(logMessage=log)
        self.interface = interface

    def vr(self, name):
        return self.vars[name].valueReference

    def set(self, **values):
        for name, value in values.items():
            var = self.vars[name]
            if var.type in ("Integer", "Enumeration"):
                (self.fmu.setInteger if self.version == 2 else self.fmu.setInt64)([var.valueReference], [int(value)])
            else:
                (self.fmu.setReal if self.version == 2 else self.fmu.setFloat64)([var.valueReference], [float(value)])

    def get(self, names):
        get = self.fmu.getReal if self.version == 2 else self.fmu.getFloat64
        return np.array(get([self.vr(n) for n in names]))

    def init(self, t0=0.0, **params):
        if self.version == 2:
            self.fmu.setupExperiment(startTime=t0)
            self.set(**params)
            self.fmu.enterInitializationMode()
        else:
            self.set(**params)
            self.fmu.enterInitializationMode(startTime=t0)
        self.fmu.exitInitializationMode()

    def step(self, t, h):
        self.fmu.doStep(t, h)

    def set_input_derivatives(self, names, derivatives):
        """fmi2SetRealInputDerivatives of the inputs `names`, orders 1 .. len(derivatives) in one call
        (derivatives[k - 1]: the values of order k, in the order of `names`)."""
        self.fmu.setRealInputDerivatives([self.vr(n) for _ in derivatives for n in names],
                                         [k for k, _ in enumerate(derivatives, start=1) for _ in names],
                                         [float(x) for dk in derivatives for x in dk])

    def output_derivatives(self, names):
        """The first time derivatives of the outputs `names` (FMI 2 or FMI 3)."""
        vrs = [self.vr(n) for n in names]
        get = self.fmu.getRealOutputDerivatives if self.version == 2 else self.fmu.getOutputDerivatives
        return np.array(get(vrs, [1] * len(vrs)))

    def free(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def outputs_of(block):
    return [v.name for v in build_native.DECLARATIONS[block].variables if v.causality == "output"]


def run_cs(path, inputs, outputs, n=2000, h=1e-3, params=None):
    """Step one CS FMU n times; inputs(t) -> {name: value} set before each step; returns outputs before each step
    and after the last one, shape (n + 1, len(outputs))."""
    f = Fmu(path)
    f.init(**(params or {}))
    rows = []
    for i in range(n):
        t = i * h
        f.set(**inputs(t))
        rows.append(f.get(outputs))
        f.step(t, h)
    rows.append(f.get(outputs))
    f.free()
    return np.array(rows)


def rel_err(a, b):
    """max |a - b| per column, relative to the column's max |b| (columns that are all zero: absolute)."""
    a, b = np.asarray(a), np.asarray(b)
    scale = np.max(np.abs(b), axis=0)
    return np.max(np.abs(a - b), axis=0) / np.where(scale > 0, scale, 1.0)
