"""Units: parsing and conversion, a degree-input FMU swapped in through a port map, check-block."""
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
from cosim_testkit import fixture_fmus, run_cli  # noqa: E402

import cosim  # noqa: E402
from cosim import units  # noqa: E402


@pytest.mark.parametrize("a, b, scale, offset", [
    ("rad", "deg", 180 / math.pi, 0.0),
    ("deg", "rad", math.pi / 180, 0.0),
    ("m/s", "km/h", 3.6, 0.0),
    ("km/h", "m/s", 1 / 3.6, 0.0),
    ("N.m", "kN.m", 1e-3, 0.0),
    ("rad/s", "rpm", 60 / (2 * math.pi), 0.0),
    ("rad/s2", "deg/s2", 180 / math.pi, 0.0),
    ("K", "degC", 1.0, -273.15),
    ("N.m", "N.m", 1.0, 0.0),
    ("furlong", "furlong", 1.0, 0.0),   # same name: compatible even when unknown
    (None, "rad", 1.0, 0.0),            # no unit on one end: no conversion
])
def test_conversion(a, b, scale, offset):
    s, o = units.conversion(a, b)
    assert s == pytest.approx(scale, rel=1e-12)
    assert o == pytest.approx(offset, abs=1e-12)


def test_incompatible_and_unknown():
    with pytest.raises(units.UnitMismatch, match="different dimensions"):
        units.conversion("rad", "m")
    with pytest.raises(units.UnitMismatch, match="unknown unit 'furlong'"):
        units.conversion("furlong", "m")


def test_unit_definitions_win_over_parsing():
    defs = {"deg": units.Unit((0, 0, 0, 0, 0, 0, 0, 1), 0.5, 0.0)}  # a deliberately odd definition
    assert units.conversion("deg", "rad", defs, None) == (0.5, 0.0)


def column_with_tire(fmus, tire, ports=None):
    """A lag 'column' whose input is the tire torque; the tire reads the column's angle and speed."""
    tire_spec = {"fmu": str(fmus[tire])}
    if ports:
        tire_spec["ports"] = ports
    return {
        "components": {"col": {"fmu": str(fmus["lag_rad"]), "parameters": {"a": 0.5, "x0": 0.3}},
                       "rate": {"fmu": str(fmus["gain_rate"]), "parameters": {"k": -0.5}},
                       "tire": tire_spec},
        "connections": [{"from": "col.y", "to": "tire.delta"}, {"from": "col.y", "to": "rate.u"},
                        {"from": "rate.y", "to": "tire.delta_dot"}, {"from": "tire.tau", "to": "col.u"}],
        "run": {"stop": 2.0, "step": 0.01, "algorithm": "gauss_seidel"},
    }


def test_degree_tire_through_port_map_matches_radian_tire():
    fmus = fixture_fmus()
    rad = cosim.run(column_with_tire(fmus, "tire_rad"))
    deg = cosim.run(column_with_tire(fmus, "tire_deg", {"delta": "steer_deg", "delta_dot": "steer_rate",
                                                          "tau": "torque"}))
    assert rad.status == deg.status == "ok"
    assert rad.columns == deg.columns  # contract names as columns: results compare directly
    np.testing.assert_allclose(deg.values("col.y"), rad.values("col.y"), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(deg.values("tire.tau"), rad.values("tire.tau"), rtol=1e-12, atol=1e-14)
    assert abs(rad.values("col.y")[-1] - 0.3) > 0.05  # the tire torque really acts
    # the recorded input is the converted value the FMU sees, in its own unit (deg)
    np.testing.assert_allclose(deg.values("tire.delta"), np.degrees(rad.values("tire.delta")), rtol=1e-12)


def test_incompatible_units_rejected_for_connections_and_signals():
    fmus = fixture_fmus()
    data = column_with_tire(fmus, "tire_kg", {"delta": "steer_deg", "delta_dot": "steer_rate", "tau": "torque"})
    data["components"]["tire"]["fmu"] = str(fmus["tire_kg"])
    with pytest.raises(cosim.ScenarioError) as e:
        cosim.validate(cosim.from_dict(data))
    assert str(e.value) == ("connections[0]: incompatible units: 'col.y' [rad] -> 'tire.delta' "
                            "(FMU variable 'steer_deg') [kg] (different dimensions)")
    # a signal with a unit is checked too
    data["connections"] = [c for c in data["connections"] if c["to"] != "tire.delta"]
    data["inputs"] = [{"to": "tire.delta", "type": "constant", "value": 1.0, "unit": "rad"}]
    with pytest.raises(cosim.ScenarioError) as e:
        cosim.validate(cosim.from_dict(data))
    assert str(e.value) == ("inputs[0].unit: incompatible units: signal [rad] -> 'tire.delta' "
                            "(FMU variable 'steer_deg') [kg] (different dimensions)")


def test_incompatible_connection_names_both_ends():
    fmus = fixture_fmus()
    data = {"components": {"a": {"fmu": str(fmus["tire_rad"])}, "b": {"fmu": str(fmus["tire_kg"]),
                                                                      "ports": {"delta": "steer_deg"}}},
            "connections": [{"from": "a.tau", "to": "b.delta"}],
            "run": {"stop": 1, "step": 0.1}}
    with pytest.raises(cosim.ScenarioError) as e:
        cosim.validate(cosim.from_dict(data))
    assert str(e.value) == ("connections[0]: incompatible units: 'a.tau' [N.m] -> 'b.delta' "
                            "(FMU variable 'steer_deg') [kg] (different dimensions)")


def test_signal_unit_is_converted():
    fmus = fixture_fmus()
    data = {"components": {"tire": {"fmu": str(fmus["tire_rad"]), "parameters": {"c": 2.0, "d": 0.0}}},
            "inputs": [{"to": "tire.delta", "type": "constant", "value": 90.0, "unit": "deg"}],
            "run": {"stop": 0.1, "step": 0.05}}
    r = cosim.run(data)
    assert r.values("tire.delta")[-1] == pytest.approx(math.pi / 2)
    assert r.values("tire.tau")[-1] == pytest.approx(-math.pi)


def contract_dir(tmp_path, monkeypatch):
    (tmp_path / "FixtureTire.yaml").write_text(
        "block: FixtureTire\ninputs:\n"
        "  - {name: delta, unit: rad, required: true}\n"
        "  - {name: delta_dot, unit: rad/s, required: true}\n"
        "  - {name: v, unit: m/s, required: false}\n"
        "outputs:\n  - {name: tau_load, unit: N.m, depends_on: [delta, delta_dot]}\n")
    monkeypatch.setenv("EPS_CONTRACTS_DIR", str(tmp_path))


def test_check_block_api(tmp_path, monkeypatch):
    contract_dir(tmp_path, monkeypatch)
    fmus = fixture_fmus()
    check = cosim.check_block("FixtureTire", fmus["tire_deg"],
                              {"delta": "steer_deg", "delta_dot": "steer_rate", "tau_load": "torque"})
    verdict, rows = check.verdict, check.rows
    assert verdict == "drop-in" and check.notes == [] and check.met == ["complete"]
    assert [(r["port"], r["variable"], r["present"], r["status"]) for r in rows] == [
        ("delta", "steer_deg", True, "ok"), ("delta_dot", "steer_rate", True, "ok"), ("v", "v", False, "ok"),
        ("tau_load", "torque", True, "ok")]
    check = cosim.check_block("FixtureTire", fmus["tire_kg"],
                              {"delta": "steer_deg", "delta_dot": "steer_rate", "tau_load": "torque"})
    verdict, rows = check.verdict, check.rows
    assert verdict == "not"
    assert rows[0]["problem"] == "unit [kg] incompatible with [rad] (different dimensions)"
    check = cosim.check_block("FixtureTire", fmus["tire_rad"])
    verdict, rows = check.verdict, check.rows
    assert verdict == "not"
    assert rows[3]["problem"] == "missing"  # tau_load is called tau there


def test_check_block_cli(tmp_path, monkeypatch):
    contract_dir(tmp_path, monkeypatch)
    fmus = fixture_fmus()
    r = run_cli("check-block", "FixtureTire", fmus["tire_deg"], "--ports",
                "delta=steer_deg,delta_dot=steer_rate,tau_load=torque")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].split() == ["port", "dir", "fmu", "variable", "present", "causality", "type", "unit",
                                "(contract)", "result"]
    assert lines[1].split() == ["delta", "inp", "steer_deg", "yes", "input", "Real", "deg", "(rad)", "ok"]
    assert lines[-1] == "CosimFixtureTireDeg.fmu is a drop-in for block FixtureTire"
    ports = tmp_path / "ports.yaml"
    ports.write_text("delta: steer_deg\ndelta_dot: steer_rate\ntau_load: torque\n")
    r = run_cli("check-block", "FixtureTire", fmus["tire_kg"], "--ports", ports)
    assert r.returncode == 1
    assert "FAIL: unit [kg] incompatible with [rad] (different dimensions)" in r.stdout
    assert r.stdout.splitlines()[-1] == "tire_kg.fmu is NOT a drop-in for block FixtureTire"
