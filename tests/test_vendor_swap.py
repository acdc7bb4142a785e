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
from kit import TIRE_PORTS, vendor_fmus  # noqa: E402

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
