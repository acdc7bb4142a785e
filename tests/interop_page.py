"""Write docs/interop.md: what our FMUs and exported SSP archives do in libcosim (libcosimpy), Ecos (ecospy) and
fmpy, against `cosim run`, measured now. The comparisons are those of tests/test_interop_libcosim.py,
tests/test_interop_ecos.py, tests/test_ssp.py and tests/test_ssp_roundtrip.py, with their tolerances.

    python tests/interop_page.py [--out docs/interop.md] [--quick]

--quick shortens the round trip of the shipped scenarios to 2 s (tests/test_pages.py); the rows stay the same.
"""
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import cosim  # noqa: E402
import interop_tools as it  # noqa: E402
import page_kit  # noqa: E402
from cosim.master import simulate  # noqa: E402
from cosim.plan import build_plan  # noqa: E402
from cosim.apps.ssp_export import export_ssp  # noqa: E402
from cosim.apps.ssp_import import load_ssp  # noqa: E402

FMU_DIR = page_kit.ROOT / "build" / "fmus"
SCENARIOS = page_kit.ROOT / "cosim" / "scenarios"
NATIVE_TOL = 1e-9      # tests/test_interop_libcosim.py
SSP_TOL = 1e-6         # tests/test_ssp.py
ECOS_TIRE_TOL = 2e-5   # tests/test_ssp.py: the tire's outputs, read after Ecos passed the next inputs on
ROUND_TRIP_TOL = 1e-9  # tests/test_ssp_roundtrip.py
TOOLS = {"libcosim": "libcosimpy", "Ecos": "ecospy", "fmpy": "fmpy", "cosim": "eps-cosim"}
HEADER = ["tool", "version", "scenario", "worst column deviation", "verdict"]


def _tool(name):
    return name, page_kit.version(TOOLS[name]) or "not installed"


def worst(ours, theirs, columns):
    """The largest deviation over columns: ours {column: values}, theirs an array, one column per entry."""
    return max(it.deviation(ours[c], theirs[:, j]) for j, c in enumerate(columns))


def verdict(dev, tol):
    return f"matches, tolerance {page_kit.sig1(tol)}" if dev <= tol else f"**differs**, tolerance {page_kit.sig1(tol)}"


def _row(tool, scenario, dev, text):
    return [*_tool(tool), scenario, "" if dev is None else page_kit.sig1(dev), text]


def _available(module):
    try:
        __import__(module)
        return None
    except (ImportError, OSError) as e:      # OSError: ecospy without libtbb
        return f"{module} unavailable: {e}"


def _enumerations(fmu):
    """Names of the Enumeration variables of an FMU."""
    info = cosim.fmu.read_fmu(fmu)
    return [n for n in info.variables if info.enumeration_items(n)]


# --- the native FMUs in each tool -----------------------------------------------------------------------------

def native_rows():
    tire_case = "column + tire (fmi2), wheel released at 0.5 rad"
    ecu_case = "column + ECU, `mode` state_feedback (fmi2-integer, mode = 2)"
    enum_case = "column + ECU, `mode` state_feedback (fmi2: an Enumeration)"
    ours_tire = {"column.omega_sw": cosim.run(it.column_and_tire_scenario()).values("column.omega_sw")[1:]}
    result = cosim.run(it.column_and_ecu_scenario())
    ecu_columns = ["column.omega_sw", "ecu.tau_motor"]
    ours_ecu = {c: result.values(c)[1:] for c in ecu_columns}
    rows = []
    missing = _available("libcosimpy")
    if missing:
        rows.append(_row("libcosim", "all", None, f"not run: {missing}"))
    else:
        theirs = it.libcosim_column_and_tire(FMU_DIR)
        dev = it.deviation(ours_tire["column.omega_sw"], theirs)
        rows.append(_row("libcosim", tire_case, dev, verdict(dev, NATIVE_TOL)))
        theirs, mode = it.libcosim_column_and_ecu(FMU_DIR)
        dev = worst(ours_ecu, theirs, ecu_columns)
        rows.append(_row("libcosim", ecu_case, dev, verdict(dev, NATIVE_TOL) + f"; mode read back: {mode}"))
        _, _, vr = it.libcosim_execution(FMU_DIR, "fmi2", (("ecu", "EpsEcu"),), ())
        enums = _enumerations(FMU_DIR / "native" / "fmi2" / "EpsEcu.fmu")
        unlisted = [n for n in enums if n not in vr["ecu"]]
        rows.append(_row("libcosim", enum_case, None,
                         f"refuses: lists {len(vr['ecu'])} variables of the ECU, none of its Enumerations "
                         f"({', '.join(unlisted)}), so `mode` cannot be set" if unlisted == enums else
                         f"lists the Enumerations {', '.join(n for n in enums if n in vr['ecu'])}"))
    missing = _available("ecospy")
    if missing:
        rows.append(_row("Ecos", "all", None, f"not run: {missing}"))
    else:
        theirs, _ = it.ecos_native(FMU_DIR, "fmi2", (("column", "SteeringColumn"), ("tire", "LuGreTire")),
                                   it.TIRE_LINKS, {"column.theta_sw_0": 0.5, "tire.v": 2.0}, ["column.omega_sw"])
        dev = it.deviation(ours_tire["column.omega_sw"], theirs[:, 0])
        rows.append(_row("Ecos", tire_case, dev, verdict(dev, NATIVE_TOL)))
        ecu = (("column", "SteeringColumn"), ("ecu", "EpsEcu"))
        params = {"column.theta_sw_0": 0.5, "ecu.mode": it.STATE_FEEDBACK}
        theirs, integers = it.ecos_native(FMU_DIR, "fmi2-integer", ecu, it.ECU_LINKS, params, ecu_columns)
        dev = worst(ours_ecu, theirs, ecu_columns)
        rows.append(_row("Ecos", ecu_case, dev, verdict(dev, NATIVE_TOL) + f"; mode read back: {integers['ecu.mode']}"))
        try:
            it.ecos_native(FMU_DIR, "fmi2", ecu, it.ECU_LINKS, params, ecu_columns)
            rows.append(_row("Ecos", enum_case, None, "runs"))
        except Exception as e:   # ecospy raises a bare Exception
            rows.append(_row("Ecos", enum_case, None, f"refuses: \"{e}\""))
    rows.append(fmpy_column_row())
    return rows


def fmpy_column_row():
    """The column alone, released at 0.5 rad with its inputs at 0, in fmpy.simulate_fmu against `cosim run`."""
    from fmpy import simulate_fmu
    fmu = FMU_DIR / "native" / "fmi2" / "SteeringColumn.fmu"
    columns = ["omega_sw", "theta_sw"]
    scenario = {"components": {"column": {"fmu": str(fmu), "parameters": {"theta_sw_0": 0.5}}},
                "inputs": [{"to": f"column.{u}", "type": "constant", "value": 0.0}
                           for u in ("tau_driver", "tau_motor", "tau_load")],
                "run": {"stop": it.N * it.H, "step": it.H, "outputs": [f"column.{c}" for c in columns]}}
    result = cosim.run(scenario)
    ours = {c: result.values(f"column.{c}") for c in columns}
    res = simulate_fmu(str(fmu), stop_time=it.N * it.H, step_size=it.H, output_interval=it.H,
                       start_values={"theta_sw_0": 0.5}, output=columns)
    theirs = np.column_stack([res[c] for c in columns])
    dev = worst(ours, theirs, columns)
    return _row("fmpy", "column alone (fmi2), released at 0.5 rad, inputs at 0, `fmpy.simulate_fmu`", dev,
                verdict(dev, NATIVE_TOL))


# --- the exported SSP archives in each tool -------------------------------------------------------------------

def ssp_rows(folder):
    rows = []
    for name in it.SSP_STEP:
        scenario = cosim.load_scenario(SCENARIOS / f"{name}.yaml", it.ssp_overrides(name))
        ours = cosim.run(scenario)
        assert ours.ok, ours.error
        path = folder / f"{name}.ssp"
        export_ssp(build_plan(scenario), path)
        after = {c: ours.values(c)[1:] for c in ours.columns}       # the other tools give the values after a step
        rows += [_libcosim_ssp(name, path, ours, after), _fmpy_ssp(name, path, ours, after),
                 _ecos_ssp(name, path, ours, after), _cosim_ssp(name, path, ours)]
    return rows


def _libcosim_ssp(name, path, ours, after):
    missing = _available("libcosimpy")
    if missing:
        return _row("libcosim", name, None, f"not run: {missing}")
    # libcosim's SSP parser aborts the process on what it cannot read: load it in a child first
    r = subprocess.run([sys.executable, "-c", it.libcosim_ssp_load_code(path)], capture_output=True, text=True,
                       timeout=300)
    if r.returncode != 0 or "loaded" not in r.stdout:
        said = " / ".join(Path(line.strip()).name if "/" in line.split(":")[0] else line.strip()
                          for line in r.stderr.splitlines() if line.strip())[-200:]
        why = ("; the archive sets the ECU's `mode` as ssv:Enumeration, and libcosim reads no FMI 2 Enumerations"
               if "ssv:Enumeration" in zipfile_text(path, "resources/ecu.ssv") else "")
        return _row("libcosim", name, None, f"refuses: the process aborts (exit {r.returncode}): `{said}`{why}")
    outputs = [c for c in ours.columns if c != "column.tau_driver"]
    theirs = it.libcosim_ssp(path, it.SSP_STEP[name], ours.steps, outputs + ["column.tau_driver"])
    # an input read back in libcosim is the value the FMU was given for the step just taken: our row before
    dev = max(worst(after, theirs[:, :-1], outputs),
              it.deviation(ours.values("column.tau_driver")[:-1], theirs[:, -1]))
    return _row("libcosim", name, dev, verdict(dev, SSP_TOL))


def _fmpy_ssp(name, path, ours, after):
    theirs = it.fmpy_ssp(path, it.SSP_STEP[name], ours.columns)
    dev = worst(after, theirs, ours.columns)
    return _row("fmpy", name, dev, verdict(dev, SSP_TOL) + "; `fmpy.ssp.simulate_ssp`, with the .ssv files merged "
                                                           "into one parameter set, as it applies no bindings")


def _ecos_ssp(name, path, ours, after):
    missing = _available("ecospy")
    if missing:
        return _row("Ecos", name, None, f"not run: {missing}")
    try:
        theirs = it.ecos_ssp(path, it.SSP_STEP[name], ours.steps, ours.columns, name)
    except Exception as e:    # ecospy raises a bare Exception
        return _row("Ecos", name, None, f"refuses: \"{e}\" (the ECU's `mode`, an ssv:Enumeration)")
    tire = [c for c in ours.columns if c.startswith("tire.")]
    rest = [c for c in ours.columns if c not in tire]
    dev_rest = max(it.deviation(after[c], theirs[:, ours.columns.index(c)]) for c in rest)
    dev_tire = max((it.deviation(after[c], theirs[:, ours.columns.index(c)]) for c in tire), default=0.0)
    text = verdict(dev_rest, SSP_TOL)
    if tire:
        text = (f"column and ECU: {text}, worst {page_kit.sig1(dev_rest)}; the tire's columns "
                f"{page_kit.sig1(dev_tire)}: Ecos has passed the next step's inputs on when they are read, and they "
                f"depend directly on them: {verdict(dev_tire, ECOS_TIRE_TOL)}")
    return _row("Ecos", name, max(dev_rest, dev_tire), text)


def _cosim_ssp(name, path, ours):
    scenario = load_ssp(path, {"run.input_derivatives": 0})    # as ours: the signal source gives no slopes
    theirs = cosim.run(scenario)
    if not theirs.ok:
        return _row("cosim", name, None, f"fails: {theirs.error}")
    dev = max(it.deviation(ours.values(c), theirs.values(c)) for c in ours.columns)
    warned = f"; {len(scenario.ssp_warnings)} import warnings" if scenario.ssp_warnings else ""
    return _row("cosim", name, dev, verdict(dev, SSP_TOL) + "; `cosim run system.ssp`" + warned)


def zipfile_text(path, member):
    import zipfile
    try:
        return zipfile.ZipFile(path).read(member).decode()
    except KeyError:
        return ""


# --- the round trip of every shipped co-simulation scenario ---------------------------------------------------

def round_trip_rows(folder, quick):
    rows = []
    for name in it.shipped_cs(SCENARIOS):
        scenario = cosim.load_scenario(SCENARIOS / f"{name}.yaml", {"run.stop": 2.0} if quick else None)
        plan = build_plan(scenario)
        path = folder / f"roundtrip_{name}.ssp"
        export_ssp(plan, path, check_jacobi=False)
        ours = simulate(plan)
        imported = load_ssp(path)
        theirs = cosim.run(imported)
        if ours.status != "ok" or theirs.status != "ok":
            rows.append(_row("cosim", name, None, f"fails: {ours.error or theirs.error}"))
            continue
        dev = max(it.deviation(ours.values(c).astype(float), theirs.values(c).astype(float)) for c in ours.columns)
        notes = [f"{len(imported.ssp_warnings)} import warnings"] if imported.ssp_warnings else []
        notes += [f"{len(imported.ssp_notes)} import notes"] if imported.ssp_notes else []
        same = theirs.columns == ours.columns and np.array_equal(theirs.time, ours.time)
        text = verdict(dev, ROUND_TRIP_TOL) + ("" if same else "; **the recorded columns or times differ**")
        rows.append(_row("cosim", name, dev, text + "".join(f"; {n}" for n in notes)
                         + f"; {ours.steps} steps"))
    return rows


# --- the Enumerations as Integers -----------------------------------------------------------------------------

def enumeration_rows():
    rows = []
    for block in ("EpsEcu", "LuGreTire", "SteeringColumn"):
        enum = cosim.fmu.read_fmu(FMU_DIR / "native" / "fmi2" / f"{block}.fmu")
        integer = cosim.fmu.read_fmu(FMU_DIR / "native" / "fmi2-integer" / f"{block}.fmu")
        for name in _enumerations(FMU_DIR / "native" / "fmi2" / f"{block}.fmu"):
            items = enum.enumeration_items(name)
            declared = integer.variables[name].type
            rows.append([f"{block}.{name}", declared,
                         ", ".join(f"{v} = {k}" for k, v in sorted(items.items(), key=lambda kv: kv[1]))])
    return rows


def page(argv, quick):
    started = time.perf_counter()
    machine = page_kit.machine(("eps-cosim", "fmpy", "libcosimpy", "ecospy", "numpy"))
    with tempfile.TemporaryDirectory(prefix="cosim-interop-page-") as tmp:
        folder = Path(tmp)
        native, ssp, trip = native_rows(), ssp_rows(folder), round_trip_rows(folder, quick)
    enums = enumeration_rows()
    took = time.perf_counter() - started
    lines = [
        "# The FMUs and the SSP archives in other tools",
        "",
        "What our native FMUs (`build/fmus/native/`) and the archives of `cosim export-ssp` do in libcosim "
        "(libcosimpy), Ecos (ecospy) and fmpy, compared with `cosim run`. *Worst column deviation*: the largest "
        "difference over the recorded columns, each as a fraction of that column's largest magnitude in our run, "
        "at one significant digit. The tolerances are those of the tests that check the same comparisons "
        "(`tests/test_interop_libcosim.py`, `tests/test_interop_ecos.py`, `tests/test_ssp.py`, "
        "`tests/test_ssp_roundtrip.py`). A refusal quotes the tool.",
        "",
        f"Written by `{page_kit.command(argv, __file__)}` in {took:.0f} s. {machine}.",
        "",
        "## The native FMUs, assembled in each tool",
        "",
        "2 s at 1 ms, held inputs, against `cosim run` with Jacobi (the coupling libcosim and Ecos use: every "
        "FMU steps, then the values pass on). libcosim and Ecos have no FMI 2 Enumerations: the ECU's mode is set "
        "through the fmi2-integer build (below).",
        "",
        page_kit.table(HEADER, native),
        "",
        "## The exported SSP archives in each tool",
        "",
        f"`cosim export-ssp` of the scenario with Jacobi, {it.SSP_STOP:g} s (release at {it.SSP_STOP / 2:g} s), "
        "held inputs, at the step each scenario runs under Jacobi (torque_estimation 0.5 ms: its observer loop "
        "diverges at 1 ms with the ECU's end-of-step form; closed_loop_lqr 1 ms), against `cosim run` of the "
        "scenario with the same settings. torque_estimation leaves `mode` at the ECU FMU's default "
        "(extended_observer); closed_loop_lqr sets it to state_feedback, an ssv:Enumeration in the archive.",
        "",
        page_kit.table(HEADER, ssp),
        "",
        "## The SSP round trip of every shipped co-simulation scenario",
        "",
        "`cosim export-ssp SCENARIO --out system.ssp`, then `cosim run system.ssp`, against the scenario's own run "
        + ("(shortened to 2 s by --quick)" if quick else "at full length")
        + ": the archive's annotation carries the algorithm, the step, the multi-rate ECU and the order, so the "
          "run is the same.",
        "",
        page_kit.table(HEADER, trip),
        "",
        "## Enumerations for importers without them: the fmi2-integer build",
        "",
        "`build/fmus/native/fmi2-integer/` holds the FMI 2 native FMUs with every Enumeration declared as an "
        "Integer (same binary, same value references; the items are listed in each variable's description). "
        "Set the item's value:",
        "",
        page_kit.table(["variable", "type in fmi2-integer", "values"], enums),
        "",
    ]
    return "\n".join(lines)


def main(argv=None):
    return page_kit.main(__doc__, page, "the round trip over 2 s runs (for the tests)", argv)


if __name__ == "__main__":
    code = main()
    # The page is written: end without the interpreter's teardown, where libcosim's and Ecos's objects are freed in
    # no fixed order; that once aborted a CI run after the page was written (glibc "corrupted double-linked
    # list", not reproduced in 46 runs since).
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code or 0)
