"""Every pre-run check raises ScenarioError naming the key path and the offending value."""
import copy
import sys
import zipfile
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
from cosim_testkit import fixture_fmus, write_scenario, run_cli  # noqa: E402

import cosim  # noqa: E402


def base():
    f = fixture_fmus()
    return {
        "components": {
            "p": {"fmu": str(f["lag"]), "parameters": {"a": 2.0}},
            "g": {"fmu": str(f["gain"])},
            "t": {"fmu": str(f["tire_deg"])},
        },
        "connections": [{"from": "p.y", "to": "g.u"}, {"from": "g.y", "to": "p.u"}],
        "run": {"stop": 1.0, "step": 0.01},
    }


def error_of(data, base_dir=None):
    with pytest.raises(cosim.ScenarioError) as e:
        cosim.validate(cosim.from_dict(data, base_dir=base_dir))
    return str(e.value)


def with_(change):
    data = base()
    change(data)
    return data


def test_base_is_valid():
    plan = cosim.validate(cosim.from_dict(base()))
    assert plan.order == ["p", "g", "t"]
    assert plan.steps == 100


def test_unknown_fmu_file(tmp_path):
    data = with_(lambda d: d["components"]["p"].update(fmu="missing/lag.fmu"))
    assert error_of(data, tmp_path) == f"components.p.fmu: FMU file not found: {tmp_path / 'missing' / 'lag.fmu'}"


def test_not_an_fmu(tmp_path):
    (tmp_path / "bad.fmu").write_text("not a zip")
    data = with_(lambda d: d["components"]["p"].update(fmu="bad.fmu"))
    assert error_of(data, tmp_path) == "components.p.fmu: bad.fmu is not an FMU (an FMU is a zip archive)"
    # fmpy alone would read a bare modelDescription.xml as if it were an FMU
    with zipfile.ZipFile(fixture_fmus()["gain"]) as z:
        (tmp_path / "modelDescription.xml").write_bytes(z.read("modelDescription.xml"))
    data = with_(lambda d: d["components"]["p"].update(fmu="modelDescription.xml"))
    assert error_of(data, tmp_path) == ("components.p.fmu: modelDescription.xml is not an FMU "
                                        "(an FMU is a zip archive)")


def test_unknown_component():
    data = with_(lambda d: d["connections"].append({"from": "p.y", "to": "tt.steer_deg"}))
    assert error_of(data) == "connections[2].to: unknown component 'tt' (did you mean 't'?)"
    data = with_(lambda d: d["connections"].append({"from": "zzz.y", "to": "t.steer_deg"}))
    assert error_of(data) == "connections[2].from: unknown component 'zzz' (components: p, g, t)"


def test_unknown_variable_suggests_close_names():
    data = with_(lambda d: d["connections"].append({"from": "p.y", "to": "t.steer_dg"}))
    assert error_of(data) == "connections[2].to: unknown variable 'steer_dg' in component 't' (did you mean 'steer_deg' or 'steer_rate'?)"


def test_output_to_output_and_input_to_input():
    data = with_(lambda d: d["connections"].append({"from": "p.y", "to": "t.torque"}))
    assert error_of(data) == "connections[2].to: cannot connect to 't.torque': it is an output, not an input"
    data = with_(lambda d: d["connections"].append({"from": "g.u", "to": "t.steer_deg"}))
    assert error_of(data) == "connections[2].from: cannot connect from 'g.u': it is an input, not an output"
    data = with_(lambda d: d["connections"].append({"from": "p.a", "to": "t.steer_deg"}))
    assert error_of(data) == "connections[2].from: cannot connect from 'p.a': it is a parameter, not an output"


def test_type_mismatch():
    data = with_(lambda d: d["connections"].append({"from": "g.count", "to": "t.steer_deg"}))
    assert error_of(data) == ("connections[2]: type mismatch: 'g.count' is Integer, 't.steer_deg' is Real; add "
                              "convert: true to the connection to convert to the input's type (rounded; a value "
                              "outside its range stops the run)")


def test_incompatible_units():
    data = with_(lambda d: d["connections"].append({"from": "t.torque", "to": "t.steer_deg"}))
    assert error_of(data) == ("connections[2]: incompatible units: 't.torque' [N.m] -> 't.steer_deg' [deg] "
                              "(different dimensions)")


def test_two_drivers_connection_connection():
    data = with_(lambda d: d["connections"].append({"from": "g.y", "to": "p.u"}))
    assert error_of(data) == "connections[2].to: input 'p.u' is already driven by connections[1]"


def test_two_drivers_connection_and_signal():
    data = with_(lambda d: d.update(inputs=[{"to": "g.u", "type": "constant", "value": 1.0}]))
    assert error_of(data) == "inputs[0].to: input 'g.u' is already driven by connections[0]"


def contracts(tmp_path, monkeypatch):
    folder = tmp_path / "contracts"
    folder.mkdir()
    (folder / "FixtureTire.yaml").write_text(
        "block: FixtureTire\n"
        "description: tire-like test block\n"
        "inputs:\n"
        "  - {name: delta, unit: rad, required: true, description: angle}\n"
        "  - {name: delta_dot, unit: rad/s, required: false, description: speed}\n"
        "outputs:\n"
        "  - {name: tau_load, unit: N.m, depends_on: [delta, delta_dot], description: torque}\n")
    monkeypatch.setenv("EPS_CONTRACTS_DIR", str(folder))


def test_required_contract_input_through_port_map(tmp_path, monkeypatch):
    contracts(tmp_path, monkeypatch)
    ports = {"delta": "steer_deg", "delta_dot": "steer_rate", "tau_load": "torque"}
    data = with_(lambda d: d["components"]["t"].update(block="FixtureTire", ports=ports))
    assert error_of(data) == ("components.t: required input 'delta' (FMU variable 'steer_deg') of block "
                              "FixtureTire is not connected and has no input signal")
    data["inputs"] = [{"to": "t.delta", "type": "constant", "value": 0.1}]
    cosim.validate(cosim.from_dict(data))  # driven now


def test_contract_unit_checked_through_port_map(tmp_path, monkeypatch):
    contracts(tmp_path, monkeypatch)
    ports = {"delta": "steer_deg", "tau_load": "steer_rate"}
    data = with_(lambda d: d["components"]["t"].update(block="FixtureTire", ports=ports))
    assert error_of(data) == ("components.t.ports.tau_load: port 'tau_load' of block FixtureTire has unit [N.m] "
                              "but FMU variable 'steer_rate' has [deg/s] (different dimensions)")


def test_unknown_block(tmp_path, monkeypatch):
    contracts(tmp_path, monkeypatch)
    data = with_(lambda d: d["components"].update(x={"block": "NoSuchBlock"}))
    assert error_of(data) == (f"components.x.block: unknown block 'NoSuchBlock' (blocks with a contract in "
                              f"{tmp_path / 'contracts'}: FixtureTire)")


def test_built_block_resolution(tmp_path, monkeypatch):
    contracts(tmp_path, monkeypatch)
    monkeypatch.setenv("EPS_FMU_DIR", str(tmp_path / "fmus"))
    data = with_(lambda d: d["components"].update(x={"block": "FixtureTire"}))
    expected = tmp_path / "fmus" / "native" / "fmi2" / "FixtureTire.fmu"  # the default backend
    assert error_of(data) == f"components.x: built block FixtureTire not found at {expected}; run `python build.py`"
    data["components"]["x"].update(backend="native", fmi_version=3)
    expected = tmp_path / "fmus" / "native" / "fmi3" / "FixtureTire.fmu"
    assert error_of(data) == f"components.x: built block FixtureTire not found at {expected}; run `python build.py`"
    data["components"]["x"].update(backend="python")
    assert error_of(data) == ("components.x.fmi_version: FMI 3 builds exist for backend native only, "
                              "got backend python")
    # a built FMU found under EPS_FMU_DIR is used, with the contract applied
    expected = tmp_path / "fmus" / "python" / "FixtureTire.fmu"
    expected.parent.mkdir(parents=True)
    import shutil
    shutil.copy(fixture_fmus()["tire_rad"], expected)
    data["components"]["x"] = {"block": "FixtureTire", "backend": "python", "ports": {"tau_load": "tau"}}
    data["inputs"] = [{"to": "x.delta", "type": "constant", "value": 0.1}]
    plan = cosim.validate(cosim.from_dict(data))
    assert plan.components["x"].path == expected
    assert ("x.tau_load", "x", "tau") in plan.outputs


def test_bad_numbers():
    data = with_(lambda d: d["run"].update(step=0))
    assert error_of(data) == "run.step: must be > 0, got 0"
    data = with_(lambda d: d["run"].update(step=-0.01))
    assert error_of(data) == "run.step: must be > 0, got -0.01"
    data = with_(lambda d: d["run"].update(start=1.0, stop=1.0))
    assert error_of(data) == "run.stop: must be > run.start (1.0), got 1.0"
    data = with_(lambda d: d["run"].update(step=0.001, output_interval=0.0015))
    assert error_of(data) == "run.output_interval: must be an integer multiple of run.step (0.001), got 0.0015"
    data = with_(lambda d: d["run"].update(step=0.001, output_interval=0.0005))
    assert error_of(data) == "run.output_interval: must be an integer multiple of run.step (0.001), got 0.0005"
    data = with_(lambda d: d["run"].update(step=0.3))   # 1 s in steps of 0.3 s: three steps, then one of 0.1 s
    plan = cosim.validate(cosim.from_dict(data))
    assert (plan.steps, plan.stop, plan.last_step) == (4, 1.0, pytest.approx(0.1, rel=1e-12))


def test_interval_multiples_are_tolerance_aware():
    for step, interval in ((0.0005, 0.001), (0.0001, 0.0003), (0.001, 0.007), (0.1, 0.3)):
        data = with_(lambda d: d["run"].update(step=step, output_interval=interval, stop=2.1))
        plan = cosim.validate(cosim.from_dict(data))
        assert plan.every == round(interval / step)


def test_nan_values():
    data = with_(lambda d: d["components"]["p"]["parameters"].update(a=float("nan")))
    assert error_of(data) == "components.p.parameters.a: nan is not a finite number"
    data = with_(lambda d: d.update(inputs=[{"to": "t.steer_deg", "type": "step", "height": float("inf")}]))
    assert error_of(data) == "inputs[0].height: inf is not a finite number"


def test_nan_in_yaml_file(tmp_path):
    text = "components:\n  p: {fmu: x.fmu, parameters: {a: .nan}}\nrun: {stop: 1, step: 0.1}\n"
    path = write_scenario(tmp_path, text)
    with pytest.raises(cosim.ScenarioError, match=r"^components\.p\.parameters\.a: nan is not a finite number$"):
        cosim.load_scenario(path)


def test_parameter_checks():
    data = with_(lambda d: d["components"]["p"]["parameters"].update(aa=1.0))
    assert error_of(data) == "components.p.parameters.aa: unknown variable 'aa' in component 'p' (did you mean 'a'?)"
    data = with_(lambda d: d["components"]["p"]["parameters"].update(u=1.0))
    assert error_of(data) == ("components.p.parameters.u: 'u' is not a parameter (causality input); "
                              "use start: for start values")
    data = with_(lambda d: d["components"]["p"]["parameters"].update(a="fast"))
    assert error_of(data) == "components.p.parameters.a: expected a number for Real variable 'a', got 'fast'"
    data = with_(lambda d: d["components"]["g"].update(parameters={"mode": "quadruple"}))
    assert error_of(data) == ("components.g.parameters.mode: 'quadruple' is not an item of enumeration GainMode "
                              "(single, double, triple)")
    data = with_(lambda d: d["components"]["p"].update(start={"y": 1.0}))
    assert error_of(data) == ("components.p.start.y: cannot set a start value for 'y' (causality output, "
                              "initial calculated)")


def test_event_checks():
    data = with_(lambda d: d.update(events=[{"time": 0.5, "set": "p.x0", "value": 1.0}]))
    assert error_of(data) == ("events[0].set: cannot set 'p.x0' after initialization: it is a fixed parameter "
                              "(only tunable parameters and inputs change during a run)")
    data = with_(lambda d: d.update(events=[{"time": 0.5, "set": "p.y", "value": 1.0}]))
    assert error_of(data) == ("events[0].set: cannot set 'p.y': it is an output "
                              "(only tunable parameters and inputs change during a run)")
    data = with_(lambda d: d.update(events=[{"time": 5.0, "set": "p.a", "value": 1.0}]))
    assert error_of(data) == "events[0].time: 5.0 is outside the run (0 .. 1)"


def test_validate_cli_prints_one_line_and_exits_2(tmp_path):
    f = fixture_fmus()
    text = (f"components:\n  p: {{fmu: {f['lag']}}}\n  g: {{fmu: {f['gain']}}}\n"
            "connections:\n  - {from: p.y, to: g.uu}\nrun: {stop: 1, step: 0.1}\n")
    path = write_scenario(tmp_path, text)
    r = run_cli("validate", path)
    assert r.returncode == 2
    assert r.stderr == "error: connections[0].to: unknown variable 'uu' in component 'g' (did you mean 'u'?)\n"
    assert r.stdout == ""
    good = write_scenario(tmp_path, text.replace("g.uu", "g.u"))
    r = run_cli("validate", good)
    assert r.returncode == 0
    assert r.stdout.startswith(f"{good}: ok (2 components, 1 drivers, 10 steps of 0.1 s, gauss_seidel order p -> g)")
