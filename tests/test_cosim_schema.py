"""The published JSON Schema: malformed scenarios are rejected with the key path, one line."""
import json
import sys
from pathlib import Path

import jsonschema
import pytest

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
from cosim_testkit import run_cli, write_scenario  # noqa: E402

import cosim  # noqa: E402
from cosim.scenario import SCHEMA_PATH  # noqa: E402

GOOD = """
components:
  a: {fmu: a.fmu, parameters: {k: 1.0, mode: off}, start: {x: 0.5}, ports: {delta: steer_deg}}
  b: {block: LuGreTire, backend: native, fmi_version: 3}
connections:
  - {from: a.y, to: b.delta}
inputs:
  - {to: b.v, type: table, file: v.csv, interpolation: hold, unit: km/h}
events:
  - {time: 1.0, set: a.k, value: 2}
run: {start: 0, stop: 2, step: 0.001, algorithm: jacobi, output_interval: 0.01, outputs: [a.y]}
metrics:
  - {name: e, type: lag, of: a.y, ref: b.tau_load, window: [0, 2], max_lag: 0.1}
design: {function: "fmus.design:lqr", args: {q: [1, 2]}, apply_to: a}
"""


def test_schema_is_valid_json_schema_and_accepts_a_full_scenario():
    schema = json.loads(SCHEMA_PATH.read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    data = cosim.scenario.parse_yaml(GOOD)
    jsonschema.Draft202012Validator(schema).validate(data)
    cosim.scenario.validate_data(data)


@pytest.mark.parametrize("change, message", [
    ("connections:\n  - {from: a.y, to: 5}", "connections[0].to: expected component.variable, got 5"),
    ("connections:\n  - {from: a.y, to: b.u}\n  - {from: a.y, to: bu}",
     "connections[1].to: expected component.variable, got 'bu'"),
    ("connections:\n  - {from: a.y}", "connections[0].to: required key is missing"),
    ("connections:\n  - {from: a.y, to: b.u, gain: 2}", "connections[0].gain: unknown key (allowed: convert, from, to, transformation)"),
    ("inputs:\n  - {to: a.u, type: sine, frequency: 2}",
     "inputs[0].frequency: unknown key (allowed: amplitude, freq, offset, phase, start_time, to, type, unit)"),
    ("inputs:\n  - {to: a.u, type: pulse}",
     "inputs[0].type: 'pulse' is not one of constant, step, ramp, sine, chirp, driver_profile, table"),
    ("inputs:\n  - {to: a.u, type: constant}", "inputs[0].value: required key is missing"),
    ("inputs:\n  - {to: a.u, type: step, height: high}", "inputs[0].height: expected number, got 'high'"),
    ("events:\n  - {time: 1, set: a.k}", "events[0].value: required key is missing"),
    ("metrics:\n  - {name: m, type: rms_error, of: a.y}", "metrics[0].ref: required key is missing"),
    ("metrics:\n  - {name: m, type: rms, of: a.y, window: [1]}", "metrics[0].window: [1] is too short"),
    ("design: {function: nocolon, apply_to: a}",
     "design.function: expected 'package.module:callable', got 'nocolon'"),
])
def test_rejections(tmp_path, change, message):
    base = "components:\n  a: {fmu: a.fmu}\nrun: {stop: 1, step: 0.1}\n"
    path = write_scenario(tmp_path, base + change + "\n")
    with pytest.raises(cosim.ScenarioError) as e:
        cosim.load_scenario(path)
    assert str(e.value) == message


@pytest.mark.parametrize("text, message", [
    ("run: {stop: 1, step: 0.1}\n", "components: required key is missing"),
    ("components: {a: {fmu: a.fmu}}\nrun: {step: -1}\n", "run.step: must be > 0, got -1"),
    ("components: {a: {fmu: a.fmu}}\nrun: {stop: 1, step: 0.1, algorithm: rk4}\n",
     "run.algorithm: 'rk4' is not one of jacobi, gauss_seidel"),
    ("components: {a: {parameters: {k: 1}}}\nrun: {stop: 1, step: 0.1}\n",
     "components.a: a component needs fmu: or block:, got {\"parameters\": {\"k\": 1}}"),
    ("components: {a-b: {fmu: x.fmu}}\nrun: {stop: 1, step: 0.1}\n",
     "components.a-b: component names are identifiers (letters, digits, _), got 'a-b'"),
    ("components: {a: {fmu: x.fmu, backend: 5}}\nrun: {stop: 1, step: 0.1}\n",
     "components.a.backend: expected string, got 5"),
    ("components: {a: {fmu: x.fmu, parameters: {k: {a: 1}}}}\nrun: {stop: 1, step: 0.1}\n",
     "components.a.parameters.k: expected a number, string or boolean, or a list of them (an array's values), got "
     "{\"a\": 1}"),
    ("components: {a: {fmu: x.fmu}}\nrun: {stop: 1, step: 0.1}\ncomponets: {}\n",
     "componets: unknown key (allowed: components, connections, description, design, events, inputs, metrics, "
     "name, run)"),
    ("- just\n- a list\n", "a scenario is a mapping, got [\"just\", \"a list\"]"),
    ("components: {a: {fmu: x.fmu}\n", None),
])
def test_top_level_rejections(tmp_path, text, message):
    path = write_scenario(tmp_path, text)
    with pytest.raises(cosim.ScenarioError) as e:
        cosim.load_scenario(path)
    if message is None:
        assert str(e.value).startswith("scenario.yaml: invalid YAML (line 2, column 1): ")
    else:
        assert str(e.value) == message


def test_cli_schema_error_is_one_line(tmp_path):
    path = write_scenario(tmp_path, "components:\n  a: {fmu: a.fmu}\nrun: {stop: 1, step: 0.1, stpo: 3}\n")
    r = run_cli("run", path)
    assert r.returncode == 2
    assert r.stderr == ("error: run.stpo: unknown key (allowed: abort_above, algorithm, init_iterations, init_tolerance, "
                        "input_derivatives, iterate_loops, kernel, order, output_interval, outputs, real_time, start, step, "
                        "step_control, stop, timeout)\n")
    r = run_cli("run", tmp_path / "missing.yaml")
    assert (r.returncode, r.stderr) == (2, f"error: scenario file not found: {tmp_path / 'missing.yaml'}\n")
