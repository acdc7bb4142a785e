"""The Model Exchange partition in C (cosim/me_kernel.c) against its Python path (run.kernel: false: fmpy's
CVodeSolver with the right-hand side in Python) on every shipped scenario and fixture that uses it: the same
records to far below the solver tolerance (measured: bit for bit), events landing on the closed form, failures
named as in Python, the C signals equal to cosim/signals.py; and the accuracy-cost table's front."""
import re
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
from cosim_testkit import ball_fixture, types_fixture  # noqa: E402

import cosim  # noqa: E402
from cosim import compiled, kernel, me_kernel  # noqa: E402
from cosim.apps import accuracy  # noqa: E402
from cosim.signals import make_signal  # noqa: E402

SCENARIOS = Path(__file__).resolve().parents[1] / "cosim" / "scenarios"
ME_SCENARIOS = ["torque_estimation_me", "column_me"]   # the shipped scenarios with Model Exchange components


@pytest.fixture(autouse=True)
def needs_library():
    if me_kernel.library() is None:
        pytest.skip("the Model Exchange library is not built (python build.py)")


def shipped(name, **overrides):
    return cosim.load_scenario(SCENARIOS / f"{name}.yaml", overrides or None)


def assert_same_records(a, b, rel=1e-9):
    """Every recorded column within rel of its maximum (solver tolerances here: 1e-8 and above)."""
    assert a.status == b.status == "ok", (a.error, b.error)
    np.testing.assert_array_equal(a.time, b.time)
    for j, name in enumerate(a.columns):
        scale = max(float(np.max(np.abs(b.data[:, j]))), 1e-300)
        assert float(np.max(np.abs(a.data[:, j] - b.data[:, j]))) <= rel * scale, name


def test_the_shipped_me_scenarios_take_the_kernel():
    for name in ME_SCENARIOS:
        loop, reason = kernel.path(cosim.validate(shipped(name)))
        assert loop == "kernel" and "Model Exchange partition" in reason, (name, reason)


@pytest.mark.parametrize("name", ME_SCENARIOS)
def test_shipped_me_scenarios_match_the_python_partition(fmu_dir, name):
    stop = {"run.stop": 2.0} if name == "torque_estimation_me" else {}
    compiled = cosim.run(shipped(name, **stop))
    python = cosim.run(shipped(name, **stop, **{"run.kernel": False}))
    assert_same_records(compiled, python)   # measured: equal bit for bit (torque_estimation_me over 20 s too)


def test_fmi3_and_a_mixed_partition_match_the_python_partition(fmu_dir):
    """FMI 3 instances; and column and tire ME with the ECU CS (held inputs: a restart at every step), in the
    kernel against the Python loop and partition."""
    fmi3 = {f"components.{c}.fmi_version": 3 for c in ("column", "tire", "ecu")}
    assert_same_records(cosim.run(shipped("torque_estimation_me", **{"run.stop": 1.0}, **fmi3)),
                        cosim.run(shipped("torque_estimation_me", **{"run.stop": 1.0, "run.kernel": False}, **fmi3)))
    mixed = {"run.stop": 1.0, "components.ecu.interface": "co_simulation"}
    assert kernel.path(cosim.validate(shipped("torque_estimation_me", **mixed)))[0] == "kernel"
    assert_same_records(cosim.run(shipped("torque_estimation_me", **mixed)),
                        cosim.run(shipped("torque_estimation_me", **mixed, **{"run.kernel": False})))


@pytest.mark.parametrize("version", [2, 3])
def test_bouncing_ball_in_c_matches_python_and_the_closed_form(version):
    """State events (CVODE's root finding in C), time events and the event iteration called back into Python."""
    path = ball_fixture(version)
    if path is None:
        pytest.skip("no C compiler for the ME fixture")
    data = {"components": {"ball": {"fmu": str(path), "interface": "model_exchange",
                                    "solver": {"method": "cvode", "rtol": 1e-12, "atol": 1e-14}}},
            "run": {"stop": 2.0, "step": 0.01}}
    compiled, python = cosim.run(data), cosim.run(dict(data, run=dict(data["run"], kernel=False)))
    assert_same_records(compiled, python)
    g, e = 9.81, 0.7
    t1, v1 = np.sqrt(2 / g), np.sqrt(2 * g)
    exact = [t1 + sum(2 * e ** i * v1 / g for i in range(1, k)) for k in range(1, 5)]
    last = compiled.values("ball.last_bounce")
    seen = sorted(set(last[last > 0]))
    assert len(seen) == 4 and max(abs(a - b) for a, b in zip(seen, exact)) <= 1e-9


@pytest.mark.parametrize("version", [2, 3])
def test_discrete_inputs_with_the_c_solver_match_python(version):
    fmu = types_fixture(version)
    if fmu is None:
        pytest.skip("no C compiler for the fixture")
    data = {"components": {"m": {"fmu": str(fmu), "interface": "model_exchange"}},
            "inputs": [{"to": "m.Float64_discrete_input", "type": "step", "height": 2.0, "start_time": 0.55},
                       {"to": "m.Float64_continuous_input", "type": "sine", "amplitude": 1.0, "freq": 1.0}],
            "run": {"stop": 2.0, "step": 0.1, "outputs": ["m.integral", "m.Float64_discrete_output"]}}
    loop, reason = kernel.path(cosim.validate(cosim.from_dict(data)))
    assert loop == "python" and "discrete input" in reason
    assert_same_records(cosim.run(data), cosim.run(dict(data, run=dict(data["run"], kernel=False))))


def test_an_me_failure_reads_as_in_python(fmu_dir):
    over = {"components.column.parameters.Jv": 1e-300, "run.stop": 0.1}
    compiled, python = cosim.run(shipped("torque_estimation_me", **over)), \
        cosim.run(shipped("torque_estimation_me", **over, **{"run.kernel": False}))
    assert compiled.status == python.status == "failed"
    assert compiled.error == python.error
    assert compiled.error.startswith("column: fmi2SetContinuousStates returned error at t = ")


def test_connections_that_do_not_settle_fail_by_name_in_c(fmu_dir):
    r = cosim.run(shipped("torque_estimation_me", **{"run.stop": 0.1, "components.column.solver.loop_iterations": 1}))
    assert r.status == "failed"
    assert r.error == ("model_exchange at t = 0: the connections among the Model Exchange components column, ecu, "
                       "tire did not settle in 1 sweeps (an algebraic loop)")


SIGNALS = [{"type": "constant", "value": 2.5}, {"type": "step", "height": 2.0, "start_time": 0.3, "offset": -1},
           {"type": "ramp", "height": 3.0, "duration": 0.5, "start_time": 0.2},
           {"type": "ramp", "height": 3.0, "duration": 0.0, "start_time": 0.2},
           {"type": "sine", "amplitude": 2.0, "freq": 3, "phase": 0.4, "start_time": 0.1, "offset": 0.5},
           {"type": "chirp", "amplitude": 1.5, "f0": 0.5, "f1": 20, "duration": 0.8, "start_time": 0.05},
           {"type": "driver_profile", "amplitude": 1.0, "t_release": 0.7}]


@pytest.mark.parametrize("spec", SIGNALS, ids=[s["type"] for s in SIGNALS])
def test_c_signals_equal_the_numpy_ones(spec):
    f = make_signal(spec, "inputs[0]")
    t = np.concatenate([np.linspace(-0.1, 1.1, 1201), [0.2, 0.3, 0.7, 0.85]])
    np.testing.assert_allclose(me_kernel.signal_values(f, t), f(t), rtol=1e-15, atol=1e-14)   # measured: equal


@pytest.mark.parametrize("interpolation", ["linear", "hold"])
def test_c_tables_equal_the_numpy_ones(tmp_path, interpolation):
    (tmp_path / "t.csv").write_text("time,u\n0,1\n0.5,3\n0.5,4\n1,-2\n")
    f = make_signal({"type": "table", "file": "t.csv", "interpolation": interpolation}, "inputs[0]", tmp_path)
    t = np.concatenate([np.linspace(-0.5, 1.5, 401), [0.0, 0.5, 1.0]])
    np.testing.assert_allclose(me_kernel.signal_values(f, t), f(t), rtol=1e-15, atol=1e-14)


def test_the_library_hashes_every_header_it_is_compiled_with():
    """The headers me_kernel.c includes (and they in turn) are the ones ME hashes with it."""
    quoted = set()
    for path in (me_kernel.ME.source, *me_kernel.ME.includes):
        quoted |= set(re.findall(r'^#include "([^"]+)"', path.read_text(), re.M))
    assert quoted == set(me_kernel.INCLUDES) and all(h.is_file() for h in me_kernel.ME.includes)


def test_a_library_built_from_another_me_signals_h_is_not_loaded(tmp_path, monkeypatch):
    """A library compiled with an older me_signals.h (and today's me_kernel.c) carries another hash: it is not
    taken from where a clone's build step puts it, nor loaded from the cache, and the reason names the sources."""
    from cosim.compiled import Library, compiler
    old = tmp_path / "old"
    old.mkdir()
    for path in (me_kernel.ME.source, *me_kernel.ME.includes):
        shutil.copy(path, old)
    (old / "me_signals.h").write_text((old / "me_signals.h").read_text() + "\n/* an older version */\n")
    built_from_old = Library(old / "me_kernel.c", me_kernel.LIBRARY_NAME, me_kernel.ME.macro, me_kernel.ME.function,
                             includes=me_kernel.INCLUDES)
    stale = built_from_old.build(compiler(), old / "build")
    assert me_kernel.ME.stamp(stale) == built_from_old.source_hash() != me_kernel.ME.source_hash()
    monkeypatch.setattr(compiled, "BUILD_DIR", old / "build")
    monkeypatch.setenv("COSIM_CACHE_DIR", str(tmp_path / "cache"))
    cached = me_kernel.ME.path()
    assert cached.parent == tmp_path / "cache" / "libcosim_me" / me_kernel.ME.source_hash()[:16]
    cached.parent.mkdir(parents=True)
    shutil.copy(stale, cached)
    monkeypatch.setattr(me_kernel.ME, "_loaded", None)
    assert me_kernel.library() is None
    assert me_kernel.ME.why_not() == f"{cached}: built from another me_kernel.c or me_signals.h or me_sundials.h"


def test_the_front_names_what_beats_each_option():
    rows = [{"option": "a", "setting": "", "error": 1e-3, "cost": 1.0}, {"option": "b", "setting": "1", "error": 1e-6, "cost": 2.0},
            {"option": "c", "setting": "", "error": 1e-6, "cost": 5.0}, {"option": "d", "setting": "", "error": 2e-3, "cost": 3.0},
            {"option": "e", "setting": "", "error": accuracy.DIVERGED, "cost": 0.1}]
    accuracy.mark_front(rows)
    assert [r["front"] for r in rows] == [True, True, False, False, False]
    assert [r["beaten_by"] for r in rows] == [None, None, "b, 1", "a", None]   # a diverged run is no result


def test_the_accuracy_spec_is_complete(tmp_path):
    spec = accuracy.load_spec(SCENARIOS / "accuracy.yaml")
    labels = [o["label"] for o in spec["options"]]
    for wanted in ("held inputs", "order-1 input derivatives", "order 3 (iterated cubic coupling)", "step control"):
        assert wanted in labels
    assert any(label.startswith("Model Exchange") for label in labels)
    broken = yaml.safe_load((SCENARIOS / "accuracy.yaml").read_text())
    del broken["options"]
    (tmp_path / "spec.yaml").write_text(yaml.safe_dump(broken))
    with pytest.raises(cosim.ScenarioError, match="needs 'options'"):
        accuracy.load_spec(tmp_path / "spec.yaml")


def test_the_docs_table_is_written_by_the_command():
    text = (Path(__file__).resolve().parents[1] / "docs" / "accuracy.md").read_text()
    assert "Written by `python -m cosim bench --accuracy cosim/scenarios/accuracy.yaml --out docs/accuracy.md`" in text
    spec = accuracy.load_spec(SCENARIOS / "accuracy.yaml")
    body = [line for line in text.splitlines() if line.startswith("| ") and not line.startswith("| option")
            and not line.startswith("| case")]
    for option in spec["options"]:
        assert any(line.startswith(f"| {option['label']} |") for line in body), option["label"]
    for line in body[:-len(spec.get("fmpy", []))]:
        assert line.rstrip(" |").endswith("**front**") or "beaten by" in line or "| diverges |" in line, line
