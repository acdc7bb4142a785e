"""The SSP round trip: export-ssp then `cosim run system.ssp` reproduces the scenario's own run (our annotation on
the DefaultExperiment carries what SSP 1.0 cannot say), another tool's archive runs with Jacobi and says so, the
export warns when the system diverges under Jacobi, and libcosim runs the exported torque_estimation at 1 ms."""
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "fixtures"))
sys.path.insert(0, str(ROOT / "tests"))
from cosim_testkit import run_cli  # noqa: E402
from interop_tools import shipped_cs  # noqa: E402

import cosim  # noqa: E402
from cosim.errors import ScenarioError  # noqa: E402
from cosim.master import simulate  # noqa: E402
from cosim.plan import build_plan  # noqa: E402
from cosim.apps.ssp_annotation import ANNOTATION, NS  # noqa: E402
from cosim.apps.ssp_export import export_ssp  # noqa: E402
from cosim.apps.ssp_import import load_ssp  # noqa: E402

SCENARIOS = ROOT / "cosim" / "scenarios"


SHIPPED_CS = shipped_cs(SCENARIOS)   # not a report or accuracy spec, no Model Exchange component


def _export(name, tmp_path, overrides=None, check_jacobi=True):
    scenario = cosim.load_scenario(SCENARIOS / f"{name}.yaml", overrides)
    plan = build_plan(scenario)
    path = tmp_path / f"{name}.ssp"
    return plan, path, export_ssp(plan, path, check_jacobi=check_jacobi)


def _master(path):
    root = etree.fromstring(zipfile.ZipFile(path).read("SystemStructure.ssd"))
    found = root.findall(f"ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation[@type='{ANNOTATION}']/cosim:Master",
                         NS)
    assert len(found) == 1
    return found[0]


@pytest.mark.parametrize("name", SHIPPED_CS)
def test_export_then_run_of_the_archive_reproduces_the_shipped_scenario(fmu_dir, tmp_path, name):
    """Every shipped co-simulation scenario, at full length: every recorded column within 1e-9 of its maximum of
    the scenario's own run (measured: 0, the same values; the signal source gives each sample exactly at its
    time). Step control, iterated loops, the multi-rate ECU and the order all come from the annotation."""
    plan, path, _ = _export(name, tmp_path, check_jacobi=False)
    ours = simulate(plan)
    imported = load_ssp(path)
    assert imported.ssp_warnings == [] and imported.ssp_notes == []
    theirs = cosim.run(imported)
    assert ours.status == theirs.status == "ok", (ours.error, theirs.error)
    assert theirs.columns == [f"{c}.{v}" for _, c, v in plan.outputs]   # the same recorded variables
    assert len(theirs.time) == len(ours.time) and np.array_equal(theirs.time, ours.time)
    for column in ours.columns:
        a, b = ours.values(column).astype(float), theirs.values(column).astype(float)
        assert np.max(np.abs(a - b)) <= 1e-9 * max(np.max(np.abs(a)), 1e-300), column


def test_the_annotation_carries_the_master_settings_and_no_derived_sampling(fmu_dir, tmp_path):
    plan, path, log = _export("torque_estimation_ecu_2ms", tmp_path)
    master = _master(path)
    assert dict(master.attrib) == {"algorithm": "gauss_seidel", "step": "0.001", "outputInterval": "0.001",
                                   "abortAbove": "1000000.0"}
    components = [dict(c.attrib) for c in master.findall("cosim:Component", NS)]
    assert components == [{"name": "column", "order": "0", "step": "0.001"},
                          {"name": "ecu", "order": "1", "step": "0.002", "samplingParameter": "sampling"},
                          {"name": "tire", "order": "2", "step": "0.001"},
                          {"name": "signals", "order": "3", "step": "0.001"}]   # the source last
    assert [o.get("name") for o in master.findall("cosim:Outputs/cosim:Output", NS)][:2] == \
        ["column.tau_driver", "column.omega_sw"]
    ecu_ssv = zipfile.ZipFile(path).read("resources/ecu.ssv").decode()
    assert 'name="sampling"' not in ecu_ssv and 'name="K[1]"' in ecu_ssv   # third-party tools: the FMU's default
    assert any(line.startswith("ecu.sampling: the value the master derives from the exchange is not in "
                               "resources/ecu.ssv") for line in log)
    imported = load_ssp(path)
    assert imported.data["components"]["ecu"]["sampling_parameter"] == "sampling"
    plan = cosim.validate(imported)
    ecu = plan.components["ecu"]
    assert ecu.parameters["sampling"] == ecu.info.enumeration_items("sampling")["end_of_step"]   # derived again
    assert plan.order == ["column", "ecu", "tire", "signals"] and plan.schedule.late == ["ecu"]
    jacobi = cosim.validate(load_ssp(path, {"run.algorithm": "jacobi"}))
    assert jacobi.components["ecu"].parameters["sampling"] == ecu.info.enumeration_items("sampling")["start_of_step"]


def test_the_export_warns_when_the_system_diverges_under_jacobi_and_names_a_step(fmu_dir, tmp_path):
    """Forced to the end-of-step form, the observer loop diverges under Jacobi at 1 ms (what libcosim or Ecos would
    do with the archive) and runs at 0.5 ms: a short Jacobi run at export time finds both."""
    r = run_cli("export-ssp", SCENARIOS / "torque_estimation.yaml", "--out", tmp_path / "forced.ssp", "--set",
                "components.ecu.parameters.sampling=end_of_step")
    assert r.returncode == 0, r.stderr
    warning = [line for line in r.stderr.splitlines() if line.startswith("warning: under Jacobi")]
    assert len(warning) == 1, r.stderr
    assert "this system diverges at run.step 0.001 s in a 1 s run (" in warning[0]
    assert "it runs at run.step 0.0005 s (export with --set run.step=0.0005 for those tools)" in warning[0]
    assert warning[0].endswith("`cosim run` of the archive follows its annotation (gauss_seidel)")
    assert warning[0] in zipfile.ZipFile(tmp_path / "forced.ssp").read("resources/export.log").decode()
    _, _, log = _export("torque_estimation", tmp_path)   # our ECU's default form runs under Jacobi at 1 ms
    assert not [line for line in log if line.startswith("warning:")]
    _, _, log = _export("driver_arm_loop", tmp_path)      # an algebraic loop: no step helps
    assert [line for line in log if line.startswith("warning:")][0].split("; ")[1] == \
        "no step down to 6.25e-05 s runs it"


def test_another_tools_archive_runs_with_jacobi_and_says_so_in_one_line(fmu_dir, tmp_path):
    """Our archive without its annotation stands for another tool's: it runs with Jacobi, like the scenario run
    with run.algorithm jacobi, and the command says so in one note."""
    _, path, _ = _export("closed_loop_observer", tmp_path, check_jacobi=False)
    root = etree.fromstring(zipfile.ZipFile(path).read("SystemStructure.ssd"))
    annotations = root.find("ssd:DefaultExperiment/ssd:Annotations", NS)
    annotations.getparent().remove(annotations)
    other = tmp_path / "other.ssp"
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(other, "w") as dst:
        for item in src.namelist():
            dst.writestr(item, etree.tostring(root) if item.endswith(".ssd") else src.read(item))
    imported = load_ssp(other)
    assert imported.data["run"]["algorithm"] == "jacobi" and imported.ssp_warnings == []
    assert imported.ssp_notes == [
        "SystemStructure.ssd has no org.eps-cosim.master annotation (not exported by cosim): run with "
        "run.algorithm jacobi, as libcosim, Ecos and fmpy.ssp run it (--set run.algorithm=gauss_seidel to change)"]
    r = run_cli("run", other, "--out", tmp_path / "out", "--no-plots")
    assert r.returncode == 0, r.stderr
    assert [line for line in r.stdout.splitlines() if line.startswith("note:")] == [f"note: {imported.ssp_notes[0]}"]
    theirs = cosim.run(imported)
    ours = cosim.run(cosim.load_scenario(SCENARIOS / "closed_loop_observer.yaml", {"run.algorithm": "jacobi"}))
    for column in ("column.omega_sw", "ecu.tau_motor"):
        a, b = ours.values(column), theirs.values(column)
        assert np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(a)), column


@pytest.mark.parametrize("edit,message", [
    (("Master", "algorithm", "sideways"), "Annotation 'org.eps-cosim.master' Master.algorithm: 'sideways' is not one "
                                          "of jacobi, gauss_seidel"),
    (("Master", "step", "fast"), "Annotation 'org.eps-cosim.master' Master.step: 'fast' is not a number"),
    (("Component", "order", "7"), "Annotation 'org.eps-cosim.master' Component.order: the orders [1, 2, 7] are not "
                                  "0 .. 2, each once"),
    (("Component", "name", "nobody"), "Annotation 'org.eps-cosim.master' Component 'nobody': 'nobody' is not a "
                                      "component of the system"),
    (("Component", "exchange", "sometimes"), "Annotation 'org.eps-cosim.master' Component 'column'.exchange: "
                                             "'sometimes' is not one of sampled"),
    (("Component", "step", "0.0015"), "components.column.step: 0.0015 s is neither a whole multiple nor a whole "
                                      "divisor of run.step (0.001 s)"),
])
def test_a_broken_annotation_is_a_one_line_error(fmu_dir, tmp_path, edit, message):
    _, path, _ = _export("closed_loop_observer", tmp_path, check_jacobi=False)
    element, attribute, value = edit
    root = etree.fromstring(zipfile.ZipFile(path).read("SystemStructure.ssd"))
    node = root.find(f".//cosim:{element}", NS)
    node.set(attribute, value)
    broken = tmp_path / "broken.ssp"
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(broken, "w") as dst:
        for item in src.namelist():
            dst.writestr(item, etree.tostring(root) if item.endswith(".ssd") else src.read(item))
    r = run_cli("validate", broken)
    assert r.returncode == 2 and r.stderr.startswith("error: ") and len(r.stderr.strip().splitlines()) == 1, r.stderr
    with pytest.raises(ScenarioError) as e:
        cosim.validate(load_ssp(broken))
    assert str(e.value).startswith(message), str(e.value)


def test_libcosim_runs_the_exported_torque_estimation_at_1ms_close_to_our_gauss_seidel_run(fmu_dir, tmp_path):
    """libcosim ignores the annotation and runs Jacobi at 1 ms; our ECU, at its FMU default (the start-of-step
    form; the derived end_of_step is not in the .ssv), runs there within 5 % of RMS of our Gauss-Seidel run
    (measured: omega_sw 0.16 %, the torque estimates 0.3 %)."""
    pytest.importorskip("libcosimpy")
    from interop_tools import libcosim_ssp as _libcosim
    plan, path, _ = _export("torque_estimation", tmp_path)
    ours = simulate(plan)
    columns = ["column.omega_sw", "ecu.tau_driver_hat", "ecu.tau_load_hat", "ecu.tau_motor"]
    theirs = _libcosim(path, 0.001, ours.steps, columns)
    assert np.all(np.isfinite(theirs))
    for j, column in enumerate(columns):
        a = ours.values(column)[1:]
        assert np.sqrt(np.mean((theirs[:, j] - a) ** 2)) <= 0.05 * np.sqrt(np.mean(a ** 2)), column


def test_libcosim_runs_the_exported_observer_loop_at_1ms_with_the_ecus_default_form(fmu_dir, tmp_path):
    """closed_loop_observer in libcosim at 1 ms: the ECU from the fmi2-integer build (libcosim sets no Enumeration,
    so mode is the integer 3, observer_known_inputs), at its default sampling form; within 5 % of RMS of our
    Gauss-Seidel run (measured 0.14 % for omega_sw)."""
    pytest.importorskip("libcosimpy")
    from interop_tools import libcosim_ssp as _libcosim
    scenario = cosim.load_scenario(SCENARIOS / "closed_loop_observer.yaml")
    ours = cosim.run(scenario)
    ecu = scenario.data["components"]["ecu"]
    ecu["fmu"] = str(fmu_dir / "native" / "fmi2-integer" / "EpsEcu.fmu")
    ecu["parameters"]["mode"] = 3
    plan = build_plan(cosim.from_dict(scenario.data, base_dir=scenario.base_dir))
    path = tmp_path / "observer.ssp"
    export_ssp(plan, path)
    assert "<ssv:Enumeration" not in zipfile.ZipFile(path).read("resources/ecu.ssv").decode()
    columns = ["column.omega_sw", "ecu.omega_sw_hat", "ecu.tau_motor"]
    theirs = _libcosim(path, 0.001, ours.steps, columns)
    for j, column in enumerate(columns):
        a = ours.values(column)[1:]
        assert np.sqrt(np.mean((theirs[:, j] - a) ** 2)) <= 0.05 * np.sqrt(np.mean(a ** 2)), column
