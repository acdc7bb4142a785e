"""Vendor-style FMUs (tests/vendor/, built here with pythonfmu) swapped into the shipped closed-loop scenarios
by changing only their component entry: every recorded column matches the original run to 1e-6 of its
maximum, in the same units, or the swap is refused with the reason."""
import json
import sys
from pathlib import Path

import numpy as np
import pytest

import cosim

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "vendor"))
sys.path.insert(0, str(ROOT / "tests" / "fixtures"))
from kit import ECU_PORTS, TIRE_PORTS, vendor_fmus  # noqa: E402
from cosim_testkit import run_cli  # noqa: E402

SCENARIOS = ROOT / "cosim" / "scenarios"
CLOSED_LOOPS = ("closed_loop_lqr", "closed_loop_observer", "torque_estimation")
_ORIGINAL = {}


def shipped(name, overrides=(), metrics=False):
    """A shipped scenario. Metrics are functions of the recorded columns and the lag metrics cost more than
    the run itself, so they are dropped on both sides alike; metrics=True keeps the others."""
    scenario = cosim.load_scenario(SCENARIOS / f"{name}.yaml", list(overrides))
    kept = [m for m in scenario.data.get("metrics", []) if metrics and m["type"] != "lag"]
    scenario.data["metrics"] = kept
    scenario.data["run"]["input_derivatives"] = 0   # the vendor FMUs (pythonfmu) hold their inputs: both sides
    return scenario


def original(name, metrics=False):
    if (name, metrics) not in _ORIGINAL:
        _ORIGINAL[(name, metrics)] = cosim.run(shipped(name, metrics=metrics))
    return _ORIGINAL[(name, metrics)]


def swapped(name, component, entry, overrides=(), metrics=False):
    scenario = shipped(name, overrides, metrics)
    scenario.data["components"][component] = entry
    return scenario


def assert_same_columns(a, b):
    assert a.status == b.status == "ok", (a.error, b.error)
    assert a.columns == b.columns
    for i, column in enumerate(a.columns):
        scale = np.max(np.abs(a.data[:, i]))
        assert np.max(np.abs(a.data[:, i] - b.data[:, i])) <= 1e-6 * scale, column


def column_entry(variant):
    return {"fmu": str(vendor_fmus()[variant]), "block": "SteeringColumn"}


@pytest.mark.parametrize("name", CLOSED_LOOPS)
def test_column_without_dependencies_couples_with_the_contract_feedthrough(fmu_dir, name):
    scenario = swapped(name, "column", column_entry("column_nodeps"))
    plan = cosim.validate(scenario)
    assert plan.order[0] == "column"  # the ECU sees this step's sensors, as with the built column
    note = [w for w in plan.warnings if "declares no output dependencies" in w]
    assert len(note) == 1 and note[0].startswith("components.column: column_nodeps.fmu") \
        and "coupled with the direct feedthrough of contract SteeringColumn" in note[0] \
        and "alpha_sw <- tau_driver" in note[0]
    assert_same_columns(original(name), cosim.run(scenario))


@pytest.mark.parametrize("name", CLOSED_LOOPS)
def test_column_without_units_runs_unverified_with_warnings_in_metrics(fmu_dir, tmp_path, name):
    scenario = swapped(name, "column", column_entry("column_nounits"))
    result = cosim.run(scenario)
    assert_same_columns(original(name), result)
    cosim.write_results(result, tmp_path, plots=False)
    warnings = json.loads((tmp_path / "metrics.json").read_text())["warnings"]
    note = [w for w in warnings if "declares no unit" in w]
    assert len(note) == 1 and note[0].startswith(
        "components.column: column_nounits.fmu declares no unit for 12 contract port(s); assumed the contract's, "
        "unverified: tau_driver [N.m], tau_load [N.m], tau_motor [N.m], theta_sw [rad], omega_sw [rad/s], ")


@pytest.mark.parametrize("name", CLOSED_LOOPS)
def test_forbidden_feedthrough_is_refused_naming_output_input_and_loop(fmu_dir, name):
    with pytest.raises(cosim.ScenarioError) as e:
        cosim.validate(swapped(name, "column", column_entry("column_forbidden")))
    assert str(e.value) == (
        "components.column: not a drop-in for block SteeringColumn: column_forbidden.fmu declares that output "
        "'omega_s' depends directly on input 'tau_motor', which the contract does not allow (omega_s <- none); "
        "in this scenario it closes the loop column.tau_motor -> column.omega_s -> ecu.omega_s_meas -> "
        "ecu.tau_motor -> column.tau_motor")


def tire_entry():
    return {"fmu": str(vendor_fmus()["tire_vendor_units"]), "block": "LuGreTire", "ports": dict(TIRE_PORTS)}


def test_tire_in_vendor_units_reproduces_torque_estimation(fmu_dir):
    # the tire is only in torque_estimation; its v signal (2.78, no unit:) is read in the contract's m/s
    scenario = swapped("torque_estimation", "tire", tire_entry(), metrics=True)
    result = cosim.run(scenario)
    a = original("torque_estimation", metrics=True)
    assert_same_columns(a, result)
    assert set(a.metrics) == {"tau_driver_rms_error", "tau_load_rms_error"}
    for name, value in a.metrics.items():  # in N.m, as with the built tire (not kN.m)
        assert result.metrics[name] == pytest.approx(value, rel=1e-6), name


def test_events_set_and_start_values_are_in_contract_units(fmu_dir):
    overrides = ["run.stop=1.0", "inputs[1].value=5.0"]  # --set: tire.v in m/s
    events = [{"time": 0.5, "set": "tire.v", "value": 1.0}]  # m/s
    a_scenario = shipped("torque_estimation", overrides)
    a_scenario.data["events"] = events
    b_scenario = swapped("torque_estimation", "tire", tire_entry(), overrides)
    b_scenario.data["events"] = events
    b_scenario.data["run"]["outputs"].append("tire.v")
    a_scenario.data["run"]["outputs"].append("tire.v")
    a, b = cosim.run(a_scenario), cosim.run(b_scenario)
    assert_same_columns(a, b)
    v = b.values("tire.v")
    assert v[0] == pytest.approx(5.0) and v[-1] == pytest.approx(1.0)  # recorded in m/s, not km/h
    plan = cosim.validate(b_scenario)
    assert plan.events[0].value == pytest.approx(3.6)  # the FMU receives km/h
    b_scenario.data["components"]["tire"]["start"] = {"delta": 0.01}  # rad
    assert cosim.validate(b_scenario).components["tire"].start["steer_deg"] == pytest.approx(0.5729577951308232)


def test_unknown_port_key_is_an_error_with_close_ports(fmu_dir):
    entry = tire_entry()
    entry["ports"]["delt"] = entry["ports"].pop("delta")
    with pytest.raises(cosim.ScenarioError) as e:
        cosim.validate(swapped("torque_estimation", "tire", entry))
    assert str(e.value) == ("components.tire.ports.delt: 'delt' is not a port of block LuGreTire "
                            "(did you mean 'delta' or 'delta_dot' or 'beta'?)")


def test_feedthrough_key_is_for_components_without_a_contract(fmu_dir):
    entry = dict(column_entry("column_nodeps"), feedthrough={"omega_s": []})
    with pytest.raises(cosim.ScenarioError) as e:
        cosim.validate(swapped("closed_loop_lqr", "column", entry))
    assert str(e.value) == ("components.column.feedthrough: a component with block: takes its feedthrough from the "
                            "contract of SteeringColumn; remove feedthrough:")


ECU_ENTRY_TEXT = """  ecu:
    block: EpsEcu
    parameters: {mode: state_feedback}
    design: {args: {q1: 3.0, q2: 12.0, r: 1.0}}   # args of EpsEcu's design hook
"""


def _swap_ecu_in_file(tmp_path, entry_text):
    """closed_loop_lqr.yaml with only its ecu entry replaced, as a user edits it."""
    text = (SCENARIOS / "closed_loop_lqr.yaml").read_text()
    assert ECU_ENTRY_TEXT in text   # the shipped entry this test replaces
    path = tmp_path / "closed_loop_lqr.yaml"
    path.write_text(text.replace(ECU_ENTRY_TEXT, entry_text))
    return path


def _columns(folder):
    lines = (folder / "results.csv").read_text().splitlines()
    return lines[0].split(","), np.array([[float(x) for x in line.split(",")] for line in lines[1:]])


def test_vendor_ecu_swaps_into_closed_loop_lqr_by_its_component_entry(fmu_dir, tmp_path):
    """ACME's ECU (deg/s, deg, kN.m, its own gains, no mode, no estimates) replaces our ECU by its entry only:
    our design travels with our entry, so nothing of ours is written into the vendor's FMU."""
    ports = ", ".join(f"{k}: {v}" for k, v in ECU_PORTS.items())
    scenario = _swap_ecu_in_file(tmp_path, f"  ecu: {{fmu: {vendor_fmus()['ecu']}, block: EpsEcu, ports: {{{ports}}}}}\n")
    ours, theirs = tmp_path / "ours", tmp_path / "theirs"
    for path, out in ((SCENARIOS / "closed_loop_lqr.yaml", ours), (scenario, theirs)):
        r = run_cli("run", path, "--quiet", "--no-plots", "--out", out)
        assert r.returncode == 0 and r.stderr == "", r.stderr
    (ha, a), (hb, b) = _columns(ours), _columns(theirs)
    assert ha == hb and "ecu.tau_motor" in ha          # the contract's names, in N.m
    scale = np.max(np.abs(a), axis=0)
    assert np.all(np.abs(a - b) <= 1e-6 * scale)        # measured: 1.7e-12 of tau_motor's maximum, at most


def test_our_design_left_on_a_vendor_ecu_is_not_applied_and_says_so(fmu_dir, tmp_path):
    ports = ", ".join(f"{k}: {v}" for k, v in ECU_PORTS.items())
    scenario = _swap_ecu_in_file(tmp_path, f"  ecu:\n    fmu: {vendor_fmus()['ecu']}\n    block: EpsEcu\n"
                                           f"    ports: {{{ports}}}\n    design: {{args: {{q1: 3.0, q2: 12.0, r: 1.0}}}}\n")
    r = run_cli("validate", scenario)
    assert r.returncode == 0
    assert r.stderr.splitlines() == [
        "warning: components.ecu.design: models.ecu:design_parameters sets 31 parameters (K[1], K[2], K[3], ...), "
        "none of which acme_ecu.fmu has: the design is for another implementation; not applied"]
    assert_same_columns(original("closed_loop_lqr"), cosim.run(cosim.load_scenario(scenario)))


def test_a_scenario_that_records_estimates_needs_the_observer_profile(fmu_dir):
    """torque_estimation records the torque estimates: a state-feedback ECU is refused by what it lacks."""
    entry = {"fmu": str(vendor_fmus()["ecu"]), "block": "EpsEcu", "ports": dict(ECU_PORTS)}
    with pytest.raises(cosim.ScenarioError) as e:
        cosim.validate(swapped("torque_estimation", "ecu", entry))
    assert str(e.value) == ("run.outputs[6]: 'tau_driver_hat' is a port of block EpsEcu that acme_ecu.fmu does not "
                            "have (needed by profile torque_observer; the FMU meets assist_controller)")
