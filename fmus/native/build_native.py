"""Build the native C FMUs of the EPS blocks: FMI 2.0 and FMI 3.0, each with Co-Simulation and Model Exchange.

    python -m fmus.native.build_native [--out DIR] [--only BLOCK ...] [--fmi 2 3] [--no-validate]

Writes <out>/fmi2/<Block>.fmu (binaries/linux64/<Block>.so) and <out>/fmi3/<Block>.fmu
(binaries/x86_64-linux/<Block>.so); <out> defaults to build/fmus/native. Every FMU carries its C sources in
sources/ (FMI 2: listed in <SourceFiles>; FMI 3: sources/buildDescription.xml) with the FMI headers, so it
can be rebuilt elsewhere with nothing but a C compiler.

One source of truth: the variables (names, value references, causality, variability, units, defaults,
including the ECU gains that models/ computes at import) come from ``fmus.declarations`` (no pythonfmu
needed), and the ECU's mode table and state layout from ``models.ecu``. From them this module generates a
C header per block (<Block>_vars.h) and both modelDescriptions.
The only native additions are the Model Exchange states and derivatives declared in ``NATIVE`` below;
their value references follow the Python ones, so every port keeps its value reference.

Needs only the system C compiler (gcc or $CC) and the FMI headers shipped with fmpy. The archives are
deterministic: sorted entries, fixed timestamps, a GUID derived from the generated header and the sources.
"""
import argparse
import dataclasses
import hashlib
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import uuid
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from fmus.declarations import DECLARATIONS, Var  # noqa: E402
from fmus.model_description import (fmi2_integer_enumerations, fmi2_native_model_description, fmi3_build_description,  # noqa: E402
                                    fmi3_model_description)
from models import ecu  # noqa: E402
from models.column import ColumnParams  # noqa: E402
from models.params import describe  # noqa: E402
from models.tire import TireParams  # noqa: E402

DEFAULT_EXPERIMENT = {"startTime": 0.0, "stopTime": 20.0, "stepSize": 0.001}
ZIP_DATE = (2020, 1, 1, 0, 0, 0)
PLATFORM = {2: "linux64", 3: "x86_64-linux"}
CFLAGS = ["-std=c99", "-O2", "-fPIC", "-fvisibility=hidden", "-ffp-contract=off", "-Wall", "-Wextra",
          "-Werror", "-pthread"]
LDFLAGS = ["-shared", "-s", "-Wl,-z,defs", "-lm"]
GLUE = ["eps_instance.c"]
HEADERS = ["eps_model.h", "eps_instance.h"]
LINALG = (["eps_linalg.c"], ["eps_linalg.h"])
FMI_HEADERS = {2: ["fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"],
               3: ["fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"]}


def _local(name, unit, description):
    return Var(name, "local", unit, description, 0.0, variability="continuous")


@dataclasses.dataclass
class NativeBlock:
    """What the C build adds to a block's Python declaration."""
    source: str                 # the physics file in fmus/native/
    params: type                # the models/ dataclass whose validation rules the parameters follow
    states: list                # (state variable, derivative variable, nominal) in state-vector order
    extra: list                 # native-only local variables (states and derivatives without a port)
    linalg: bool = True         # needs eps_linalg (matrix exponential)
    n_x: int = None             # internal state length (default: the continuous states)
    rules: dict = dataclasses.field(default_factory=dict)  # rules of parameters outside ``params``
    tables: object = None       # function -> extra C lines generated from models/ (e.g. the ECU modes)
    derivatives: bool = False   # input derivatives of orders 1-3 (FMI 2), order-1 output derivatives (FMI 2, 3)

    def __post_init__(self):
        if self.n_x is None:
            self.n_x = len(self.states)


_ECU_STATES = [("x3[1]", "rad/s", "Known-input observer: estimated omega_sw"),
               ("x3[2]", "rad/s", "Known-input observer: estimated omega_s"),
               ("x3[3]", "rad", "Known-input observer: estimated torsion"),
               ("xe[1]", "rad/s", "Extended observer: estimated omega_sw"),
               ("xe[2]", "rad/s", "Extended observer: estimated omega_s"),
               ("xe[3]", "rad", "Extended observer: estimated torsion"),
               ("xe[4]", "N.m", "Extended observer: estimated driver torque"),
               ("xe[5]", "N.m", "Extended observer: estimated load torque"),
               ("xd[1]", "rad/s", "Decoupled observer: estimated omega_sw"),
               ("xd[2]", "rad/s", "Decoupled observer: estimated omega_s"),
               ("xd[3]", "rad", "Decoupled observer: estimated torsion"),
               ("xd[4]", "N.m", "Decoupled observer: estimated driver torque"),
               ("xd[5]", "N.m/s", "Decoupled observer: estimated driver-torque rate"),
               ("xd[6]", "N.m", "Decoupled observer: estimated load torque"),
               ("xd[7]", "N.m/s", "Decoupled observer: estimated load-torque rate")]
_DER_UNIT = {"rad": "rad/s", "rad/s": "rad/s2", "m": "m/s", "N.m": "N.m/s", "N.m/s": "N.m/s2"}
_TIRE_STATES = [("zbar_y", "m", "Mean lateral bristle deflection zbar_y, eq. (9)"),
                ("zhat_y", "m", "Moment-weighted bristle deflection zhat_y, eq. (10)"),
                ("z_z", "rad", "Sticking (standstill) bristle state z_z, eq. (19)")]

NATIVE = {
    "SteeringColumn": NativeBlock(
        source="steering_column.c", params=ColumnParams,
        states=[("theta_sw", "omega_sw", 1.0), ("theta_s", "omega_s", 1.0),
                ("omega_sw", "alpha_sw", 1.0), ("omega_s", "alpha_s", 1.0)],
        extra=[_local("alpha_s", "rad/s2", "Column acceleration d(omega_s)/dt (state derivative)")],
        n_x=5, derivatives=True),  # x[4]: tau_driver's rate at the end of the last step
    "LuGreTire": NativeBlock(
        source="lugre_tire.c", params=TireParams, linalg=False, n_x=6, derivatives=True,
        states=[(n, f"der({n})", nom) for (n, _, _), nom in zip(_TIRE_STATES, (1e-5, 1e-5, 1e-2))],
        extra=[_local(n, u, d) for n, u, d in _TIRE_STATES]
        + [_local(f"der({n})", _DER_UNIT[u], f"Time derivative of {n}") for n, u, _ in _TIRE_STATES]),
    # continuous states x3, xe, xd; held between steps: u, the sampled measurements, the previous sensors
    "EpsEcu": NativeBlock(
        source="eps_ecu.c", params=ColumnParams, n_x=ecu.N_INTERNAL, tables=lambda: ecu_mode_table(),
        rules={"noise_omega_s": "nonnegative", "noise_tau_torsion": "nonnegative"},
        states=[(n, f"der({n})", nom) for (n, _, _), nom in
                zip(_ECU_STATES, (1, 1, 0.01, 1, 1, 0.01, 1, 1, 1, 1, 0.01, 1, 10, 1, 10))],
        extra=[_local(n, u, d) for n, u, d in _ECU_STATES]
        + [_local(f"der({n})", _DER_UNIT[u], f"Time derivative of {n}") for n, u, _ in _ECU_STATES],
        derivatives=True),
}


def native_variables(block):
    """The declared variables followed by the native-only locals; vr = index."""
    return list(DECLARATIONS[block].variables) + list(NATIVE[block].extra)


def ecu_mode_table():
    """C lines of the ECU mode table generated from ``models.ecu.MODES`` (index = mode value)."""
    lay = ecu.LAYOUT
    out = ["/* ECU mode table from models/ecu.py MODES (index = mode value, 0 unused) and its state layout */"]
    out += [f"enum {{ ECU_{name.upper()} = {first}, ECU_N_{name.upper()} = {n} }};" for name, (first, n) in lay.items()]
    out.append("enum { " + ", ".join(f"MODE_{m.name.upper()} = {i + 1}" for i, m in enumerate(ecu.MODES)) + " };")
    out.append(f"#define ECU_N_MODES {len(ecu.MODES)}")
    out.append("enum { " + ", ".join(f"SAMPLING_{name.upper()} = {i + 1}" for i, name in enumerate(ecu.SAMPLING)) + " };")
    rows = [(-1, (-1, -1), 0, 0)] + [(ecu.ESTIMATE_OFFSET[m.estimate], ecu.TORQUE_OFFSET[m.torques],
                                      int(m.command), int(m.feedforward)) for m in ecu.MODES]
    out.append("static const int ECU_ESTIMATE_AT[] = {" + ", ".join(str(r[0]) for r in rows) + "};")
    out.append("static const int ECU_DRIVER_TORQUE_AT[] = {" + ", ".join(str(r[1][0]) for r in rows)
               + "};  /* -1: the known input */")
    out.append("static const int ECU_LOAD_TORQUE_AT[] = {" + ", ".join(str(r[1][1]) for r in rows) + "};")
    out.append("static const int ECU_COMMAND_ON[] = {" + ", ".join(str(r[2]) for r in rows) + "};")
    out.append("static const int ECU_FEEDFORWARD[] = {" + ", ".join(str(r[3]) for r in rows) + "};")
    return out + [""]


def c_name(name):
    """C identifier of a variable name: K[1] -> K_1, der(x3[2]) -> der_x3_2."""
    return re.sub(r"\W+", "_", name).strip("_")


def _c_double(x):
    text = repr(float(x))
    if not re.fullmatch(r"-?\d+(\.\d*)?(e[-+]?\d+)?", text):
        raise ValueError(f"value {x!r} has no C literal")
    return text


def _comment(text):
    return text.replace("*/", "* /")


def generate_header(block, token):
    """<Block>_vars.h: variables, value references, defaults, rules, units and the state layout."""
    nb = NATIVE[block]
    variables = native_variables(block)
    rules = {name: meta["rule"] for name, meta in describe(nb.params).items()}
    rules.update(nb.rules)
    index = {v.name: vr for vr, v in enumerate(variables)}
    guard = f"EPS_{block.upper()}_VARS_H"
    out = [f"/* {block} variables, generated by fmus/native/build_native.py from the Python declarations",
           f" * (fmus.declarations) and the native state declarations. Do not edit: rebuild. */",
           f"#ifndef {guard}", f"#define {guard}", "", '#include "eps_model.h"', "",
           f'#define EPS_MODEL_IDENTIFIER "{block}"', f'#define EPS_TOKEN "{token}"',
           f"#define EPS_N_VARS {len(variables)}", f"#define EPS_N_X {nb.n_x}",
           f"#define EPS_N_STATES {len(nb.states)}", "", "enum {"]
    for vr, v in enumerate(variables):
        out.append(f"    VR_{c_name(v.name)} = {vr},  /* {v.causality} [{v.unit}] {_comment(v.description)} */")
    out += ["};", "", "static const EpsVar EPS_VARIABLES[EPS_N_VARS] = {"]
    for v in variables:
        kind = "EPS_ENUM" if v.enum else "EPS_REAL"
        rule = rules.get(v.name, "any") if v.causality == "parameter" and not v.enum else "any"
        start = v.enum.index(v.start) + 1 if v.enum else v.start
        items = '"' + ", ".join(v.enum) + '"' if v.enum else "NULL"
        out.append(f'    {{"{v.name}", {kind}, EPS_{v.causality.upper()}, EPS_{v.variability.upper()}, '
                   f"EPS_RULE_{rule.upper()}, {len(v.enum) if v.enum else 0}, {_c_double(start)}, "
                   f'"{v.unit}", {items}}},')
    out += ["};", ""]
    if nb.states:
        out.append("static const unsigned EPS_STATE_VRS[EPS_N_STATES] = {"
                   + ", ".join(f"VR_{c_name(s)}" for s, _, _ in nb.states) + "};")
        out.append("static const unsigned EPS_DERIVATIVE_VRS[EPS_N_STATES] = {"
                   + ", ".join(f"VR_{c_name(d)}" for _, d, _ in nb.states) + "};")
        out.append("static const double EPS_NOMINALS[EPS_N_STATES] = {"
                   + ", ".join(_c_double(n) for _, _, n in nb.states) + "};")
    else:
        out += ["#define EPS_STATE_VRS NULL", "#define EPS_DERIVATIVE_VRS NULL", "#define EPS_NOMINALS NULL"]
    if nb.tables:
        out += [""] + nb.tables()
    out += ["", "#endif", ""]
    for s, d, _ in nb.states:
        if s not in index or d not in index:
            raise ValueError(f"{block}: state {s} or derivative {d} is not declared")
    return "\n".join(out)


def fmi_include_dir():
    """The FMI 2/3 headers shipped with fmpy."""
    import fmpy
    path = Path(fmpy.__file__).parent / "c-code"
    if not (path / "fmi3Functions.h").exists():
        raise SystemExit(f"error: no FMI headers in {path}")
    return path


def source_lists(block, fmi_version):
    """(C files to compile, header files) that go into sources/, model-specific last."""
    nb = NATIVE[block]
    c_files = [f"fmi{fmi_version}_glue.c"] + GLUE + (LINALG[0] if nb.linalg else []) + [nb.source]
    headers = HEADERS + (LINALG[1] if nb.linalg else []) + [f"{block}_vars.h"] + FMI_HEADERS[fmi_version]
    return c_files, headers


def instantiation_token(block):
    """GUID from the generated header (all declarations) and every C source of the block."""
    h = hashlib.sha256(generate_header(block, "TOKEN").encode())
    for fmi_version in (2, 3):
        for name in source_lists(block, fmi_version)[0]:
            h.update(name.encode() + b"\0" + (HERE / name).read_bytes())
    for name in HEADERS + LINALG[1]:
        h.update(name.encode() + b"\0" + (HERE / name).read_bytes())
    return "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"eps-cosim/native/{block}/{h.hexdigest()}")) + "}"


def compiler():
    cc = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if not cc:
        raise SystemExit("error: no C compiler (gcc or $CC) found")
    return cc


def stage_sources(block, fmi_version, token, folder):
    """Write sources/ of one FMU into folder; return (C files, every file name)."""
    c_files, headers = source_lists(block, fmi_version)
    folder.mkdir(parents=True, exist_ok=True)
    inc = fmi_include_dir()
    for name in c_files + headers:
        if name == f"{block}_vars.h":
            (folder / name).write_text(generate_header(block, token))
        elif name.startswith(f"fmi{fmi_version}") and name.endswith(".h"):
            shutil.copyfile(inc / name, folder / name)
        else:
            shutil.copyfile(HERE / name, folder / name)
    return c_files, sorted(c_files + headers)


def compile_binary(block, sources_dir, c_files, output):
    """Compile the staged sources into the shared library `output` (relative names: reproducible)."""
    cmd = [compiler()] + CFLAGS + ["-I."] + c_files + ["-o", str(output)] + LDFLAGS
    done = subprocess.run(cmd, cwd=sources_dir, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"{block}: compilation failed:\n{' '.join(cmd)}\n{done.stderr}")


def _write(zf, arcname, data):
    info = zipfile.ZipInfo(arcname, ZIP_DATE)
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = (0o755 if arcname.endswith(".so") else 0o644) << 16
    zf.writestr(info, data)


def build_fmu(block, fmi_version, out_dir):
    """Build <out_dir>/fmi<V>/<block>.fmu and return its path."""
    declaration = DECLARATIONS[block]
    nb = NATIVE[block]
    variables = native_variables(block)
    token = instantiation_token(block)
    tool = "eps-cosim fmus/native/build_native.py (native C)"
    with tempfile.TemporaryDirectory(prefix=f"eps-native-{block}-{fmi_version}-") as tmp:
        sources = Path(tmp) / "sources"
        c_files, all_files = stage_sources(block, fmi_version, token, sources)
        binary = Path(tmp) / f"{block}.so"
        compile_binary(block, sources, c_files, binary)
        entries = {f"sources/{name}": (sources / name).read_bytes() for name in all_files}
        entries[f"binaries/{PLATFORM[fmi_version]}/{block}.so"] = binary.read_bytes()
    if fmi_version == 2:
        entries["modelDescription.xml"] = fmi2_native_model_description(
            block, declaration.description, variables, token, DEFAULT_EXPERIMENT, tool, nb.states, c_files,
            derivative_order=int(nb.derivatives))
    else:
        entries["modelDescription.xml"] = fmi3_model_description(
            block, declaration.description, variables, token, DEFAULT_EXPERIMENT, tool, nb.states,
            derivative_order=int(nb.derivatives))
        entries["sources/buildDescription.xml"] = fmi3_build_description(
            block, c_files, f"{block}: shared FMI 3 glue, matrix helpers and the block physics")
    return _write_fmu(Path(out_dir) / f"fmi{fmi_version}" / f"{block}.fmu", entries)


def _write_fmu(path, entries):
    """Write the archive {name: bytes or str} to path (sorted entries, through a temporary file); path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp_path = path.with_suffix(f".fmu.{os.getpid()}.tmp")
    with zipfile.ZipFile(tmp_path, "w") as zf:
        for name in sorted(entries):
            data = entries[name]
            _write(zf, name, data if isinstance(data, bytes) else data.encode())
    tmp_path.replace(path)
    return path


def integer_variant(path, out_dir):
    """<out_dir>/fmi2-integer/<block>.fmu: the FMI 2 FMU at `path` with its Enumerations declared as Integers
    (fmus.model_description.fmi2_integer_enumerations), same binary, for importers without Enumerations."""
    with zipfile.ZipFile(path) as zf:
        entries = {name: zf.read(name) for name in zf.namelist()}
    entries["modelDescription.xml"] = fmi2_integer_enumerations(entries["modelDescription.xml"].decode())
    return _write_fmu(Path(out_dir) / "fmi2-integer" / Path(path).name, entries)


def build_all(out_dir=None, blocks=None, fmi_versions=(2, 3), jobs=2, integer_variants=False):
    """Build every requested FMU (in parallel); returns [(block, fmi version, path, seconds)]. With
    integer_variants, every FMI 2 FMU also gets its integer_variant (version label '2-integer')."""
    out_dir = Path(out_dir or ROOT / "build" / "fmus" / "native")
    todo = [(b, v) for b in (blocks or sorted(NATIVE)) for v in fmi_versions]

    def one(item):
        t0 = time.perf_counter()
        path = build_fmu(item[0], item[1], out_dir)
        return item[0], item[1], path, time.perf_counter() - t0

    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        results = list(pool.map(one, todo))
    if integer_variants:
        for block, version, path, _ in [r for r in results if r[1] == 2]:
            t0 = time.perf_counter()
            results.append((block, "2-integer", integer_variant(path, out_dir), time.perf_counter() - t0))
    return results


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(ROOT / "build" / "fmus" / "native"),
                    help="output folder (default build/fmus/native)")
    ap.add_argument("--only", nargs="*", choices=sorted(NATIVE), help="build only these blocks")
    ap.add_argument("--fmi", nargs="*", type=int, choices=(2, 3), default=[2, 3], help="FMI versions")
    ap.add_argument("--no-validate", action="store_true", help="skip fmpy validation of the results")
    args = ap.parse_args(argv)
    return report(build_all(args.out, args.only, tuple(args.fmi), integer_variants=True),
                  validate=not args.no_validate)


def report(results, validate=True, base=None, say=print):
    """Say one line per FMU (and fmpy's validation); returns the number of problems."""
    problems = 0
    for block, fmi_version, path, seconds in results:
        shown = path.relative_to(base) if base and base in path.parents else path
        line = f"{shown}  ({seconds:.2f} s)"
        if validate:
            from fmpy.validation import validate_fmu
            found = validate_fmu(str(path))
            problems += len(found)
            line += "  fmpy validate: " + ("no problems" if not found else "; ".join(found))
        say(line)
    return problems


if __name__ == "__main__":
    sys.exit(1 if main() else 0)
