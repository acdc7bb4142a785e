"""Small helpers to drive one FMU by hand with fmpy in tests."""
import shutil
import tempfile

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2CallbackLoggerTYPE


class Slave:
    """An instantiated FMI 2 co-simulation FMU with name-based access and captured log messages."""

    def __init__(self, path, name="instance", start=None):
        self.md = read_model_description(str(path))
        self.dir = extract(str(path), tempfile.mkdtemp(prefix="eps_test_"))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.messages = []

        def log(env, instance, status, category, message):
            self.messages.append((status, message.decode(errors="replace")))
        self._logger = fmi2CallbackLoggerTYPE(log)
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, \
            fmi2StepFinishedTYPE, calloc, free
        cb = fmi2CallbackFunctions()
        cb.logger = self._logger
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        cb.stepFinished = fmi2StepFinishedTYPE()
        self._cb = cb
        self.fmu.instantiate(callbacks=cb, loggingOn=True)
        for k, v in (start or {}).items():
            self.set(k, v)

    def set(self, name, value):
        if self.types[name] in ("Integer", "Enumeration"):
            self.fmu.setInteger([self.vr[name]], [int(value)])
        else:
            self.fmu.setReal([self.vr[name]], [float(value)])

    def get(self, *names):
        vals = self.fmu.getReal([self.vr[n] for n in names])
        return vals if len(names) > 1 else vals[0]

    def init(self, t0=0.0):
        self.fmu.setupExperiment(startTime=t0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def free(self):
        """Free the instance but keep the library loaded (unloading a pythonfmu binary is unsafe)."""
        try:
            self.fmu.fmi2FreeInstance(self.fmu.component)
        finally:
            shutil.rmtree(self.dir, ignore_errors=True)


def simulate(path, **kwargs):
    """fmpy.simulate_fmu on an instance of our own, freed without unloading the library afterwards."""
    from fmpy import simulate_fmu
    md = read_model_description(str(path))
    unzip = extract(str(path), tempfile.mkdtemp(prefix="eps_sim_"))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="sim")
    fmu.instantiate()
    try:
        return simulate_fmu(unzip, model_description=md, fmu_instance=fmu, **kwargs)
    finally:
        fmu.fmi2FreeInstance(fmu.component)
        shutil.rmtree(unzip, ignore_errors=True)
