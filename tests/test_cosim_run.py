"""Runs: failures with partial results, events, --set overrides, design hook, metrics, non-Real types, bench."""
import json
import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
from cosim_testkit import fixture_fmus, run_cli, write_scenario  # noqa: E402

import cosim  # noqa: E402


def fail_yaml(fmus, how):
    return (f"components:\n"
            f"  p: {{fmu: {fmus['lag']}, parameters: {{a: 1.0, x0: 1.0}}}}\n"
            f"  f: {{fmu: {fmus['fail']}, parameters: {{how: {how}, fail_time: 0.5}}}}\n"
            f"connections:\n  - {{from: p.y, to: f.u}}\n"
            f"run: {{stop: 1.0, step: 0.01, output_interval: 0.01}}\n")


@pytest.mark.parametrize("how, status, log", [(0, "discard", "fixture gave up at t=0.500"),
                                              (1, "fatal", "RuntimeError('fixture exploded at t=0.500')")])
def test_failure_keeps_partial_results_cli(tmp_path, how, status, log):
    fmus = fixture_fmus()
    path = write_scenario(tmp_path, fail_yaml(fmus, how))
    out = tmp_path / "out"
    r = run_cli("run", path, "--out", out, "--quiet")
    assert r.returncode == 1
    assert r.stderr.startswith(f"error: f: fmi2DoStep returned {status} at t = 0.49; FMU log: ")
    assert log in r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    table = np.loadtxt(out / "results.csv", delimiter=",", skiprows=1)
    assert (out / "results.csv").read_text().splitlines()[0] == "time,p.y,f.u,f.y"
    assert table[-1, 0] == pytest.approx(0.49)
    assert len(table) == 50
    np.testing.assert_allclose(table[1:, 3], table[1:, 0])  # f.y = t until the failure
    summary = json.loads((out / "metrics.json").read_text())
    assert summary["status"] == "failed"
    assert summary["steps"] == 49
    assert summary["error"] == r.stderr[len("error: "):].strip()


def test_failure_api_result():
    fmus = fixture_fmus()
    data = cosim.scenario.parse_yaml(fail_yaml(fmus, 0))
    r = cosim.run(data)
    assert r.status == "failed"
    assert r.error == "f: fmi2DoStep returned discard at t = 0.49; FMU log: fixture gave up at t=0.500"
    assert r.time[-1] == pytest.approx(0.49)
    # the same FMUs run again fine in the same process (instances were freed)
    data["components"]["f"]["parameters"]["fail_time"] = 5.0
    assert cosim.run(data).status == "ok"


def lag_alone(fmus, **run):
    return {"components": {"p": {"fmu": str(fmus["lag"]), "parameters": {"a": 1.0, "b": 1.0}}},
            "inputs": [{"to": "p.u", "type": "constant", "value": 1.0}],
            "run": dict({"stop": 2.0, "step": 0.01, "output_interval": 0.1}, **run)}


def test_events_tunable_parameter_and_input_override():
    fmus = fixture_fmus()
    data = lag_alone(fmus)
    data["events"] = [{"time": 1.0, "set": "p.b", "value": 3.0}, {"time": 1.5, "set": "p.u", "value": -1.0}]
    r = cosim.run(data)
    t, y = r.time, r.values("p.y")
    y1 = 1 - math.exp(-1.0)
    assert y[10] == pytest.approx(y1)
    # b = 3 from t = 1: y -> 3 with time constant 1
    y15 = 3 + (y1 - 3) * math.exp(-0.5)
    assert y[15] == pytest.approx(y15)
    # u = -1 from t = 1.5 (b still 3): y -> -3
    assert y[20] == pytest.approx(-3 + (y15 + 3) * math.exp(-0.5))
    assert r.values("p.u")[14] == 1.0 and r.values("p.u")[15] == -1.0


def test_event_on_a_connected_input_overrides_the_connection():
    fmus = fixture_fmus()
    data = {"components": {"p": {"fmu": str(fmus["lag"]), "parameters": {"x0": 2.0}},
                           "g": {"fmu": str(fmus["gain"]), "parameters": {"k": 1.0}}},
            "connections": [{"from": "p.y", "to": "g.u"}],
            "events": [{"time": 0.5, "set": "g.u", "value": 7.0}],
            "run": {"stop": 1.0, "step": 0.1}}
    r = cosim.run(data)
    assert r.values("g.u")[4] == pytest.approx(2.0 * math.exp(-0.4))
    assert list(r.values("g.u")[5:]) == [7.0] * 6
    assert r.values("g.y")[-1] == 7.0


def test_set_overrides_api_and_cli(tmp_path):
    fmus = fixture_fmus()
    text = (f"components:\n  p: {{fmu: {fmus['lag']}, parameters: {{a: 1.0}}}}\n"
            f"inputs:\n  - {{to: p.u, type: constant, value: 1.0}}\n"
            f"run: {{stop: 1.0, step: 0.01, output_interval: 0.5}}\n")
    path = write_scenario(tmp_path, text)
    s = cosim.load_scenario(path, ["components.p.parameters.a=2", "inputs[0].value=4", "run.step=0.005"])
    assert s.data["components"]["p"]["parameters"]["a"] == 2
    r = cosim.run(s)
    assert r.steps == 200
    assert r.values("p.y")[-1] == pytest.approx(2 * (1 - math.exp(-2.0)))
    out = tmp_path / "o"
    c = run_cli("run", path, "--out", out, "--quiet", "--no-plots", "--set", "components.p.parameters.b=0.5",
                "--set", "run.output_interval=0.25")
    assert c.returncode == 0, c.stderr
    table = np.loadtxt(out / "results.csv", delimiter=",", skiprows=1)
    assert list(table[:, 0]) == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert table[-1, 2] == pytest.approx(0.5 * (1 - math.exp(-1.0)))
    c = run_cli("validate", path, "--set", "run.step=-1")
    assert (c.returncode, c.stderr) == (2, "error: run.step: must be > 0, got -1\n")
    c = run_cli("validate", path, "--set", "run.algorithm=sideways")
    assert (c.returncode, c.stderr) == (2, "error: run.algorithm: 'sideways' is not one of jacobi, gauss_seidel\n")


def test_yaml_off_stays_a_string_for_enumerations():
    assert cosim.scenario.parse_override("components.ecu.parameters.mode=off") == \
        ("components.ecu.parameters.mode", "off")
    assert cosim.scenario.parse_yaml("a: off\nb: 1e-3\nc: true") == {"a": "off", "b": 0.001, "c": True}


def test_enumeration_integer_boolean_string(tmp_path):
    fmus = fixture_fmus()
    data = {"components": {
        "p": {"fmu": str(fmus["lag"]), "parameters": {"x0": 1.0, "a": 0.0}},
        "g": {"fmu": str(fmus["gain"]), "parameters": {"mode": "triple", "k": 2.0, "label": "x"},
              "start": {"enable": True}},
        "h": {"fmu": str(fmus["gain"]), "parameters": {"mode": 2}}},
        "connections": [{"from": "p.y", "to": "g.u"}, {"from": "g.y", "to": "h.u"}],
        "inputs": [{"to": "h.enable", "type": "step", "height": -1.0, "offset": 1.0, "start_time": 0.5}],
        "run": {"stop": 1.0, "step": 0.1}}
    plan = cosim.validate(cosim.from_dict(data))
    assert plan.components["g"].parameters["mode"] == 3
    r = cosim.run(data)
    assert r.values("g.y")[-1] == pytest.approx(6.0)        # k * mode * u
    assert r.values("g.count")[-1] == 10                       # Integer output
    assert list(r.values("h.enable")[4:7]) == [1.0, 0.0, 0.0]  # Boolean input from a signal
    assert r.values("h.y")[3] == pytest.approx(12.0)
    assert r.values("h.y")[-1] == 0.0                          # disabled


def test_parameter_is_not_a_connection_target():
    fmus = fixture_fmus()
    data = {"components": {"g": {"fmu": str(fmus["gain"])}, "f": {"fmu": str(fmus["fail"])}},
            "connections": [{"from": "g.count", "to": "f.how"}],
            "run": {"stop": 0.1, "step": 0.1}}
    with pytest.raises(cosim.ScenarioError, match=r"^connections\[0\]\.to: cannot connect to 'f\.how': "
                                                  r"it is a parameter, not an input$"):
        cosim.validate(cosim.from_dict(data))


def test_design_hook(tmp_path):
    fmus = fixture_fmus()
    data = {"components": {"g": {"fmu": str(fmus["gain"])}},
            "inputs": [{"to": "g.u", "type": "constant", "value": 2.0}],
            "design": {"function": "tests.fixtures.cosim_fixture_design:gains",
                       "args": {"target": 1.5, "scale": 2.0}, "apply_to": "g"},
            "run": {"stop": 0.1, "step": 0.1}}
    plan = cosim.validate(cosim.from_dict(data))
    assert plan.components["g"].parameters == {"k": 3.0, "offset": 0.25}
    r = cosim.run(data)
    assert r.values("g.y")[-1] == pytest.approx(3.0 * 2.0 + 0.25)
    # an explicit parameter wins over the hook's value for it; the hook's other values stay
    explicit = cosim.from_dict(data, overrides={"components.g.parameters.k": 1.0})
    assert cosim.validate(explicit).components["g"].parameters == {"k": 1.0, "offset": 0.25}
    assert cosim.run(explicit).values("g.y")[-1] == pytest.approx(1.0 * 2.0 + 0.25)
    bad = dict(data, design={"function": "tests.fixtures.cosim_fixture_design:broken", "apply_to": "g"})
    with pytest.raises(cosim.ScenarioError) as e:
        cosim.validate(cosim.from_dict(bad))
    assert str(e.value) == ("design.function: tests.fixtures.cosim_fixture_design:broken raised ValueError: "
                            "weights must be positive")
    bad["design"] = {"function": "tests.fixtures.cosim_fixture_design:not_a_dict", "apply_to": "g"}
    with pytest.raises(cosim.ScenarioError, match=r"^design\.function: .*:not_a_dict returned list, "
                                                  r"expected a dict \{parameter: value\}$"):
        cosim.validate(cosim.from_dict(bad))
    bad["design"] = [{"function": "no_such_module_xyz:f", "apply_to": "g"}]
    with pytest.raises(cosim.ScenarioError, match=r"^design\[0\]\.function: cannot import 'no_such_module_xyz': "):
        cosim.validate(cosim.from_dict(bad))
    bad["design"] = {"function": "tests.fixtures.cosim_fixture_design:gains", "args": {"target": 1}, "apply_to": "gg"}
    with pytest.raises(cosim.ScenarioError, match=r"^design\.apply_to: unknown component 'gg' \(did you mean 'g'\?\)$"):
        cosim.validate(cosim.from_dict(bad))


def test_metrics():
    fmus = fixture_fmus()
    data = {"components": {"a": {"fmu": str(fmus["gain"]), "parameters": {"k": 1.0}},
                           "b": {"fmu": str(fmus["gain"]), "parameters": {"k": 1.0}}},
            "inputs": [{"to": "a.u", "type": "sine", "amplitude": 2.0, "freq": 1.0},
                       {"to": "b.u", "type": "sine", "amplitude": 2.0, "freq": 1.0, "phase": -math.pi / 4}],
            "run": {"stop": 4.0, "step": 0.001, "output_interval": 0.001, "outputs": ["a.u"]},
            "metrics": [{"name": "rms", "type": "rms", "of": "a.y", "window": [1.0, 3.0]},
                        {"name": "max", "type": "max_abs", "of": "a.y"},
                        {"name": "mean", "type": "mean", "of": "a.y", "window": [0.0, 0.25]},
                        {"name": "final", "type": "final", "of": "a.y", "window": [0.0, 0.25]},
                        {"name": "err", "type": "rms_error", "of": "b.y", "ref": "a.y", "window": [1.0, 3.0]},
                        {"name": "maxerr", "type": "max_error", "of": "b.y", "ref": "a.y"},
                        {"name": "lag", "type": "lag", "of": "b.y", "ref": "a.y", "window": [0.5, 3.5],
                         "max_lag": 0.5}]}
    r = cosim.run(data)
    assert r.columns == ["a.u", "a.y", "b.y"]  # metric variables are recorded too
    m = r.metrics
    # outputs at t are computed from inputs applied over the step before: y(t) = u(t - h)
    assert m["rms"] == pytest.approx(math.sqrt(2.0), rel=1e-3)
    assert m["max"] == pytest.approx(2.0, rel=1e-5)
    assert m["mean"] == pytest.approx(np.mean(2 * np.sin(2 * np.pi * (np.arange(251) * 0.001 - 0.001)).clip(-9)), rel=1e-2)
    assert m["final"] == pytest.approx(2 * math.sin(2 * math.pi * 0.249), rel=1e-9)
    assert m["err"] == pytest.approx(2 * 2 * math.sin(math.pi / 8) / math.sqrt(2), rel=1e-3)
    assert m["maxerr"] == pytest.approx(2 * 2 * math.sin(math.pi / 8), rel=1e-3)
    assert m["lag"] == pytest.approx(0.125, abs=2e-4)   # 45 degrees at 1 Hz


def test_run_cli_writes_csv_metrics_and_plots(tmp_path):
    fmus = fixture_fmus()
    text = (f"name: demo\ncomponents:\n  p: {{fmu: {fmus['lag']}}}\n  g: {{fmu: {fmus['gain']}}}\n"
            f"connections:\n  - {{from: p.y, to: g.u}}\n"
            f"inputs:\n  - {{to: p.u, type: ramp, height: 1.0, duration: 1.0}}\n"
            f"run: {{stop: 1.0, step: 0.01, output_interval: 0.05}}\n"
            f"metrics:\n  - {{name: gy, type: final, of: g.y}}\n")
    path = write_scenario(tmp_path, text)
    r = run_cli("run", path, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    out = tmp_path / "results" / "scenario"
    header = (out / "results.csv").read_text().splitlines()[0]
    assert header == "time,p.u,p.y,g.u,g.y,g.count"
    summary = json.loads((out / "metrics.json").read_text())
    assert summary["status"] == "ok" and summary["steps"] == 100 and summary["scenario"] == "demo"
    assert summary["real_time_factor"] > 0 and summary["run_time_s"] > 0
    assert summary["metrics"]["gy"] == pytest.approx(cosim.run(cosim.load_scenario(path)).values("g.y")[-1])
    assert sorted(p.name for p in out.glob("*.png")) == ["g.png", "p.png"]
    assert r.stdout.startswith("ok: 100 steps, 1 s simulated in ")
    assert r.stderr == ""  # no progress bar when stderr is not a terminal


def test_bench_prints_the_python_loop_and_the_bare_dosteps(tmp_path):
    fmus = fixture_fmus()
    text = (f"components:\n  p: {{fmu: {fmus['lag']}}}\n  g: {{fmu: {fmus['gain']}}}\n"
            f"connections:\n  - {{from: p.y, to: g.u}}\n  - {{from: g.y, to: p.u}}\n"
            f"run: {{stop: 10.0, step: 0.001}}\n")
    path = write_scenario(tmp_path, text)
    r = run_cli("bench", path, "--steps", "300")
    assert r.returncode == 0, r.stderr
    number = r"([0-9]+\.[0-9]+)"
    m = re.search(r"^kernel:  not used \('g\.count' is exchanged as Integer; the kernel exchanges Real/Float64 "
                  r"only\)\n"
                  rf"python:  {number} us per macro step, real-time factor {number} \(300 steps\)\n"
                  rf"doStep:  {number} us per step, bare, timed in C, sum over FMUs \(p {number}, g {number}\)\n"
                  rf"ratios:  python / bare doStep {number}$", r.stdout.strip(), re.M)
    assert m, r.stdout
    master, rtf, bare, p, g, ratio = map(float, m.groups())
    assert rtf == pytest.approx(1e-3 / (master * 1e-6), rel=0.01)
    assert bare == pytest.approx(p + g, abs=0.02)
    assert ratio == pytest.approx(master / bare, rel=0.02)
