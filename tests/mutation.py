"""Mutation tests of `cosim certify`: deliberately wrong FMUs of each block, every one of which must fail.

Each mutant is this project's native FMI 2 FMU of the block, wrapped by tests/fixtures/mutant.c (its binary
moved to resources/inner.so) or with its modelDescription edited:

- gain_5pct: a gain 5 % off (a parameter set after instantiation);
- sign_flipped: a sign flipped (a gain, or an output);
- one_step_late: every output one communication step late;
- held_at_zero: one output reads 0 for the first 0.9 s (most of a case);
- undeclared_unit: one output in another unit than the one it declares;
- forbidden_feedthrough: the modelDescription declares a direct feedthrough the contract forbids.

    python tests/mutation.py [--write docs/mutation.md]   # certify every mutant; print (or write) the kill table
"""
import math
import shutil
import subprocess
import sys
import tempfile
import zipfile
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

WRAPPER = ROOT / "tests" / "fixtures" / "mutant.c"
HELD_UNTIL = 0.9   # s
COLUMN_OUTPUTS = ("theta_sw", "omega_sw", "alpha_sw", "theta_s", "omega_s", "torsion", "tau_torsion", "delta",
                  "delta_dot")
TIRE_OUTPUTS = ("tau_load", "M_sa", "M_st", "beta")
ECU_OUTPUTS = ("tau_motor", "omega_sw_hat", "omega_s_hat", "torsion_hat", "tau_driver_hat", "tau_load_hat")

# block -> [(mutant, what is wrong, wrapper mutations [(kind, variable, value or None)], forbidden feedthrough)]
MUTANTS = {
    "SteeringColumn": [
        ("gain_5pct", "torsion-bar stiffness k 5 % high", [("set", "k", 1.05)], None),
        ("sign_flipped", "torque sensor tau_torsion with its sign flipped", [("scale", "tau_torsion", -1.0)], None),
        ("one_step_late", "every output one step late", [("delay", y, None) for y in COLUMN_OUTPUTS], None),
        ("held_at_zero", f"theta_sw reads 0 until t = {HELD_UNTIL:g} s", [("zero_until", "theta_sw", HELD_UNTIL)], None),
        ("undeclared_unit", "omega_s in deg/s, declared rad/s", [("scale", "omega_s", 180.0 / math.pi)], None),
        ("forbidden_feedthrough", "declares omega_s <- tau_motor", [], ("omega_s", "tau_motor")),
    ],
    "LuGreTire": [
        ("gain_5pct", "normal load F_max 5 % high", [("set", "F_max", 1.05)], None),
        ("sign_flipped", "tau_load with its sign flipped", [("scale", "tau_load", -1.0)], None),
        ("one_step_late", "every output one step late", [("delay", y, None) for y in TIRE_OUTPUTS], None),
        ("held_at_zero", f"tau_load reads 0 until t = {HELD_UNTIL:g} s", [("zero_until", "tau_load", HELD_UNTIL)], None),
        ("undeclared_unit", "tau_load in kN.m, declared N.m", [("scale", "tau_load", 1e-3)], None),
        ("forbidden_feedthrough", "declares M_sa <- delta_dot", [], ("M_sa", "delta_dot")),
    ],
    "EpsEcu": [
        ("gain_5pct", "LQR gain K 5 % high", [("set", f"K[{i}]", 1.05) for i in (1, 2, 3)], None),
        ("sign_flipped", "torsion gain K[3] with its sign flipped", [("set", "K[3]", -1.0)], None),
        ("one_step_late", "every output one step late", [("delay", y, None) for y in ECU_OUTPUTS], None),
        ("held_at_zero", f"tau_motor reads 0 until t = {HELD_UNTIL:g} s", [("zero_until", "tau_motor", HELD_UNTIL)], None),
        ("undeclared_unit", "tau_motor in kN.m, declared N.m", [("scale", "tau_motor", 1e-3)], None),
        ("forbidden_feedthrough", "declares tau_motor <- omega_s_meas", [], ("tau_motor", "omega_s_meas")),
    ],
}


def build_wrapper(dest):
    """Compile the mutant wrapper into dest/mutant.so."""
    import fmpy
    include = Path(fmpy.__file__).parent / "c-code"
    out = Path(dest) / "mutant.so"
    subprocess.run(["cc", "-shared", "-fPIC", "-O2", "-Wall", "-Werror", f"-I{include}", str(WRAPPER), "-o",
                    str(out), "-ldl"], check=True)
    return out


def _edit(model_description, mutations, forbidden):
    """The modelDescription of the mutant: Co-Simulation only, no FMU state, the set starts, the feedthrough.
    Returns (xml bytes, mutation.txt text)."""
    root = ET.fromstring(model_description)
    me = root.find("ModelExchange")
    if me is not None:
        root.remove(me)
    cs = root.find("CoSimulation")
    for flag in ("canGetAndSetFMUstate", "canSerializeFMUstate"):
        cs.set(flag, "false")
    variables = root.find("ModelVariables").findall("ScalarVariable")
    by_name = {v.get("name"): v for v in variables}
    index = {v.get("name"): i + 1 for i, v in enumerate(variables)}
    lines = []
    for kind, name, value in mutations:
        v = by_name[name]
        vr = v.get("valueReference")
        if kind == "set":   # value: the factor on the start value
            real = v.find("Real")
            value = float(real.get("start")) * value
            real.set("start", repr(value))
        lines.append(f"{kind} {vr}" + ("" if value is None else f" {value!r}"))
    if forbidden:
        output, input_ = forbidden
        for unknown in root.find("ModelStructure").iter("Unknown"):
            if unknown.get("index") == str(index[output]):
                deps = [d for d in (unknown.get("dependencies") or "").split() if d]
                unknown.set("dependencies", " ".join(deps + [str(index[input_])]))
                unknown.attrib.pop("dependenciesKind", None)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True), "\n".join(lines) + "\n"


def make_mutant(original, dest, name, mutations, forbidden, wrapper):
    """Write dest/<name>.fmu: the original FMU with the mutations (a wrapped binary) or the edited feedthrough."""
    with zipfile.ZipFile(original) as zf:
        entries = {n: zf.read(n) for n in zf.namelist() if not n.endswith("/")}
    identifier = ET.fromstring(entries["modelDescription.xml"]).find("CoSimulation").get("modelIdentifier")
    binary = f"binaries/linux64/{identifier}.so"
    xml, text = _edit(entries["modelDescription.xml"], mutations, forbidden)
    entries = {n: b for n, b in entries.items() if not n.startswith(("sources/", "binaries/"))}
    entries["modelDescription.xml"] = xml
    entries[binary] = Path(wrapper).read_bytes()
    with zipfile.ZipFile(original) as zf:
        entries["resources/inner.so"] = zf.read(binary)
    entries["resources/mutation.txt"] = text.encode()
    path = Path(dest) / f"{name}.fmu"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for n, b in entries.items():
            zf.writestr(n, b)
    return path


def build_mutants(fmu_dir, dest):
    """{(block, mutant): FMU path} of every mutant, from the native FMI 2 FMUs in fmu_dir."""
    wrapper = build_wrapper(dest)
    return {(block, name): make_mutant(Path(fmu_dir) / "native" / "fmi2" / f"{block}.fmu", dest,
                                       f"{block}_{name}", mutations, forbidden, wrapper)
            for block, mutants in MUTANTS.items() for name, _, mutations, forbidden in mutants}


def kill_table(fmu_dir):
    """[(block, mutant, what is wrong, killed, how)] for every mutant, certified against its block."""
    from cosim.apps.certify import certify
    dest = tempfile.mkdtemp(prefix="mutants_")
    try:
        paths = build_mutants(fmu_dir, dest)
        rows = []
        for block, mutants in MUTANTS.items():
            for name, what, _, _ in mutants:
                cert = certify(block, paths[(block, name)])
                failed = [r for r in cert.results if not r.passed]
                if cert.problem:
                    how = "refused before any case runs: meets no profile (forbidden feedthrough)"
                else:
                    kinds = sorted({r.kind for r in failed})
                    how = (f"{len(failed)} of {len(cert.results)} cases fail ({', '.join(kinds)}): "
                           + ", ".join(r.name for r in failed))
                rows.append((block, name, what, not cert.passed, how))
        return rows
    finally:
        shutil.rmtree(dest, ignore_errors=True)


def format_table(rows):
    lines = ["# Mutation tests of `cosim certify`", "",
             "Written by `python tests/mutation.py --write docs/mutation.md`; `tests/test_mutation.py` builds the same",
             "mutants, asserts that `certify` fails every one, and that this page is current.", "",
             "Each mutant is this project's native FMI 2 FMU of the block with one deliberate fault: wrapped by",
             "`tests/fixtures/mutant.c` (a parameter set after instantiation, an output scaled, delayed by one step or",
             f"held at 0 until t = {HELD_UNTIL:g} s) or with its modelDescription declaring a forbidden feedthrough. The",
             "ECU mutants still select the paper's designs by `mode`, so they run the equivalence cases too.", "",
             "| block | mutant | fault | killed | by |", "|---|---|---|---|---|"]
    for block, name, what, killed, how in rows:
        lines.append(f"| {block} | {name} | {what} | {'yes' if killed else '**no**'} | {how} |")
    killed = sum(r[3] for r in rows)
    lines += ["", f"{killed} of {len(rows)} mutants killed."]
    return "\n".join(lines) + "\n"


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    text = format_table(kill_table(ROOT / "build" / "fmus"))
    if argv[:1] == ["--write"]:
        Path(argv[1]).write_text(text)
        print(f"-> {argv[1]}")
    else:
        print(text, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
