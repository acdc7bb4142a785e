"""The compiled stepping kernel (cosim/kernel.c) against the Python loop: the same results, bit for bit, with both
algorithms; the same failures, partial results, events and progress; and the plans it leaves to Python."""
import sys
from pathlib import Path

import pytest
import yaml

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
from cosim_testkit import fixture_fmus, fmi3_fixture, run_cli  # noqa: E402

import cosim  # noqa: E402
from cosim import kernel  # noqa: E402
from cosim.master import simulate  # noqa: E402
from cosim.results import write_csv  # noqa: E402
from cosim.stopping import StopRequest  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "cosim" / "scenarios"
SHIPPED = sorted(p.stem for p in SCENARIOS.glob("*.yaml") if p.stem not in ("report", "accuracy"))   # specs
ALGORITHMS = ("gauss_seidel", "jacobi")


@pytest.fixture(scope="module", autouse=True)
def kernel_built(fmu_dir):
    """The kernel library, rebuilt when it is missing or older than kernel.c."""
    lib = kernel.KERNEL.path()
    if not lib.exists() or lib.stat().st_mtime < kernel.SOURCE.stat().st_mtime:
        from fmus.native.build_native import compiler
        kernel.KERNEL.build(compiler())
        kernel.KERNEL.forget()
    assert kernel.library() is not None


def both(data, base_dir=SCENARIOS):
    """(kernel result, Python result) of one scenario dict, each with .calls, its progress calls; the first must
    have taken the kernel."""
    results = []
    for use_kernel in (True, False):
        d = dict(data, run=dict(data["run"], kernel=use_kernel))
        plan = cosim.validate(cosim.from_dict(d, base_dir=base_dir))
        assert kernel.path(plan)[0] == ("kernel" if use_kernel else "python"), kernel.path(plan)
        calls = []
        result = simulate(plan, progress=lambda fraction, t: calls.append((fraction, t)))
        result.calls = calls
        results.append(result)
    return results


def assert_identical(a, b, tmp_path=None):
    assert (a.status, a.error, a.steps, a.columns) == (b.status, b.error, b.steps, b.columns)
    assert a.time.tobytes() == b.time.tobytes()
    assert a.data.shape == b.data.shape and a.data.tobytes() == b.data.tobytes()
    if tmp_path is not None:
        write_csv(a, tmp_path / "kernel.csv")
        write_csv(b, tmp_path / "python.csv")
        assert (tmp_path / "kernel.csv").read_bytes() == (tmp_path / "python.csv").read_bytes()


def scenario_data(name, **run):
    """A shipped scenario with `run` set (None values are left out: the scenario's default)."""
    data = cosim.scenario.parse_yaml((SCENARIOS / f"{name}.yaml").read_text())
    data["run"].update({k: v for k, v in run.items() if v is not None})
    return data


def _fixed_step_cs(name):
    """A shipped scenario the kernel runs: no Model Exchange partition, step control or iterated loops."""
    run = yaml.safe_load((SCENARIOS / f"{name}.yaml").read_text())["run"]
    return not name.endswith("_me") and "step_control" not in run and "iterate_loops" not in run


def _multirate(name):
    """A shipped scenario with a component of its own step (cosim.rates): its inputs are held (no derivatives)."""
    components = yaml.safe_load((SCENARIOS / f"{name}.yaml").read_text())["components"]
    return any("step" in spec for spec in components.values())


# the default (held inputs) and order-1 input derivatives, which multi-rate plans do not take
@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize("name,derivatives", [(n, d) for n in SHIPPED if _fixed_step_cs(n) for d in (None, 1)
                                              if d is None or not _multirate(n)])
def test_shipped_scenario_results_csv_is_bit_identical(fmu_dir, tmp_path, name, algorithm, derivatives):
    data = scenario_data(name, algorithm=algorithm, input_derivatives=derivatives)
    a, b = both(data)
    assert a.steps > 0
    assert_identical(a, b, tmp_path)


@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize("odd", [{"backend": "python"}, {"backend": "native", "fmi_version": 3}])
def test_every_slope_kind_is_bit_identical(fmu_dir, algorithm, odd):
    """input_derivatives 1 with the tire as a pythonfmu FMU (no output derivatives: the last two values) or an
    FMI 3 FMU (fmi3GetOutputDerivatives) feeding FMI 2 receivers."""
    data = scenario_data("torque_estimation", algorithm=algorithm, stop=1.0, abort_above=1e6, input_derivatives=1)
    data["components"]["tire"].update(odd)
    plan = cosim.validate(cosim.from_dict(data, base_dir=SCENARIOS))
    assert kernel.path(plan) == ("kernel", "fixed-step loop with order-1 input derivatives in C")
    a, b = both(data)
    assert a.steps > 10
    assert_identical(a, b)


@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize("backend, version", [("python", 2), ("native", 3)])
def test_pythonfmu_and_fmi3_blocks_are_bit_identical(fmu_dir, algorithm, backend, version):
    data = scenario_data("torque_estimation", algorithm=algorithm, stop=1.0, abort_above=1e6)
    for comp in data["components"].values():
        comp["backend"] = backend
        if backend == "native":
            comp["fmi_version"] = version
    a, b = both(data)
    assert a.steps > 0
    assert_identical(a, b)


@pytest.mark.parametrize("derivatives", [None, 1])
def test_events_and_progress_are_those_of_the_python_loop(fmu_dir, derivatives):
    data = scenario_data("torque_estimation", stop=2.0, output_interval=0.01, input_derivatives=derivatives)
    data["events"] = [{"time": 0.5, "set": "ecu.mode", "value": "off"},
                      {"time": 1.2345, "set": "tire.v", "value": 0.0},
                      {"time": 1.5, "set": "ecu.mode", "value": "extended_observer"}]
    data["run"]["outputs"] = data["run"]["outputs"] + ["tire.v"]
    a, b = both(data)
    assert a.status == "ok"
    assert_identical(a, b)
    assert a.calls == b.calls and len(a.calls) == 200   # every 10 steps from 10 to 1990, and the end
    assert a.calls[:2] == [(0.005, 0.01), (0.01, 0.02)] and a.calls[-1] == (1.0, 2.0)
    v = a.values("tire.v")
    assert v[a.time < 1.2345].min() > 2.7 and v[a.time >= 1.24].max() == 0.0   # the override took effect


class Observer(cosim.observers.Observer):
    """Asks the run to stop after the step that reaches tick `at`."""

    def __init__(self, stop, at):
        self.stop, self.at = stop, at

    def stepped(self, n, t):
        if n == self.at:
            self.stop.request("interrupted")


@pytest.mark.parametrize("name, use_kernel", [("closed_loop_lqr", True), ("closed_loop_lqr", False),
                                              ("closed_loop_lqr_step_control", False),
                                              ("torque_estimation_me", True)])
def test_a_stop_keeps_the_row_of_the_tick_it_is_seen_at(fmu_dir, name, use_kernel):
    """A stop request (Ctrl-C, timeout) seen between two calls of the loop's ticks ends the run after the row of
    that tick, a communication point, on every path; here it is asked at the second progress report."""
    plan = cosim.validate(cosim.from_dict(scenario_data(name, stop=2.0, kernel=use_kernel), base_dir=SCENARIOS))
    assert kernel.path(plan)[0] == ("kernel" if use_kernel else "python")
    stop, calls = StopRequest(), []

    def progress(fraction, t):
        calls.append(t)
        if len(calls) == 2:
            stop.request("interrupted")
    r = simulate(plan, progress=progress, stop=stop)
    t_stop = calls[1]
    assert r.status == "interrupted" and r.error.startswith(f"interrupted (Ctrl-C) at t = {t_stop:.6g};")
    assert len(calls) == 2 and r.time[-1] == t_stop > 0      # the row at the stop is kept, none after it
    every = plan.every
    assert len(r.time) == round(t_stop / plan.step) // every + 1


def test_a_stop_seen_at_the_last_tick_ends_the_run_as_finished(fmu_dir):
    plan = cosim.validate(cosim.from_dict(scenario_data("closed_loop_lqr", stop=0.05), base_dir=SCENARIOS))
    stop = StopRequest()
    plan.observers.append(Observer(stop, plan.steps))
    r = simulate(plan, stop=stop)
    assert r.status == "ok" and r.time[-1] == 0.05 and len(r.time) == plan.steps + 1


def fail_data(how):
    fmus = fixture_fmus()
    return {"components": {"p": {"fmu": str(fmus["lag"]), "parameters": {"a": 1.0, "x0": 1.0}},
                           "f": {"fmu": str(fmus["fail"]), "parameters": {"how": how, "fail_time": 0.5}}},
            "connections": [{"from": "p.y", "to": "f.u"}],
            "run": {"stop": 1.0, "step": 0.01, "output_interval": 0.01}}


@pytest.mark.parametrize("how, status", [(0, "discard"), (1, "fatal")])
def test_fmu_failure_keeps_the_same_partial_results(how, status):
    a, b = both(fail_data(how))
    assert a.status == "failed" and a.error.startswith(f"f: fmi2DoStep returned {status} at t = 0.49")
    assert len(a.time) == 50
    assert_identical(a, b)


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_abort_above_stops_at_the_same_row(fmu_dir, algorithm):
    data = scenario_data("torque_estimation", algorithm="gauss_seidel", stop=3.0, abort_above=0.5, input_derivatives=1)
    data["run"]["algorithm"] = algorithm
    a, b = both(data)
    assert a.status == "failed" and "magnitude above run.abort_above = 0.5" in a.error
    assert 0 < a.steps < 3000
    assert_identical(a, b)


def test_fmi3_fixture_bit_identical_and_its_int32_output_left_to_python(fmu_dir):
    lag = fmi3_fixture()
    if lag is None:
        pytest.skip("no C compiler")
    data = {"components": {"lag": {"fmu": str(lag), "parameters": {"a": 2.0}},
                           "rate": {"fmu": str(fixture_fmus()["gain_rate"]), "parameters": {"k": 3.0}}},
            "connections": [{"from": "lag.y", "to": "rate.u"}],
            "inputs": [{"to": "lag.u", "type": "sine", "amplitude": 30.0, "freq": 2.0, "unit": "deg"}],
            "run": {"stop": 1.0, "step": 0.01, "output_interval": 0.02, "outputs": ["lag.u", "lag.y", "rate.y"]}}
    for algorithm in ALGORITHMS:
        data["run"]["algorithm"] = algorithm
        a, b = both(data)
        assert a.status == "ok" and a.values("rate.y").std() > 0
        assert_identical(a, b)
    del data["run"]["outputs"]
    assert kernel.path(cosim.validate(cosim.from_dict(data))) == \
        ("python", "'lag.count' is exchanged as Int32; the kernel exchanges Real/Float64 only")


def test_non_real_exchange_falls_back_naming_the_variable():
    fmus = fixture_fmus()
    data = {"components": {"p": {"fmu": str(fmus["lag"])}, "g": {"fmu": str(fmus["gain"])}},
            "connections": [{"from": "p.y", "to": "g.u"}],
            "inputs": [{"to": "g.enable", "type": "constant", "value": 1.0}],
            "run": {"stop": 1.0, "step": 0.1}}
    plan = cosim.validate(cosim.from_dict(data))
    assert kernel.path(plan) == ("python", "'g.enable' is exchanged as Boolean; the kernel exchanges "
                                           "Real/Float64 only")
    assert cosim.run(data).status == "ok"


def test_plans_left_to_python_say_why(fmu_dir, monkeypatch):
    def reason(name, **run):
        return kernel.path(cosim.validate(cosim.from_dict(scenario_data(name, **run), base_dir=SCENARIOS)))
    assert reason("torque_estimation") == ("kernel", "fixed-step loop with held inputs in C")
    assert reason("torque_estimation", input_derivatives=1) == ("kernel", "fixed-step loop with order-1 input derivatives in C")
    assert reason("torque_estimation", kernel=False) == ("python", "run.kernel is false")
    assert reason("torque_estimation", real_time=1.0) == ("python", "run.real_time paces every step from Python")
    assert reason("torque_estimation_me") == \
        ("kernel", "fixed-step loop with the Model Exchange partition (column, ecu, tire) in C")
    me = cosim.from_dict(scenario_data("torque_estimation_me"), base_dir=SCENARIOS)
    me.data["components"]["column"]["solver"]["method"] = "bdf"
    assert kernel.path(cosim.validate(me)) == ("python", "the Model Exchange partition (column, ecu, tire) steps "
                                                         "from Python: solver bdf is scipy's, called from Python")
    monkeypatch.setenv("COSIM_KERNEL", str(ROOT / "build" / "no-such-kernel.so"))
    monkeypatch.setattr(kernel.KERNEL, "_loaded", None)
    loop, text = reason("torque_estimation")
    assert loop == "python" and text.startswith("the compiled kernel is not available") and "no-such-kernel" in text
    assert "no-such-kernel.so: not built)" in text
    r = cosim.run(cosim.from_dict(scenario_data("closed_loop_observer", stop=0.5), base_dir=SCENARIOS))
    assert r.status == "ok"   # the Python loop ran


def test_validate_names_the_stepping_loop(fmu_dir):
    def loop_line(*options):
        r = run_cli("validate", SCENARIOS / "torque_estimation.yaml", *options, cwd=ROOT)
        assert r.returncode == 0, r.stderr
        return next(line for line in r.stdout.splitlines() if line.startswith("stepping loop: "))
    assert loop_line() == "stepping loop: kernel (fixed-step loop with held inputs in C)"
    assert loop_line("--set", "run.input_derivatives=1") == (
        "stepping loop: kernel (fixed-step loop with order-1 input derivatives in C)")
    assert loop_line("--set", "run.kernel=false") == "stepping loop: python (run.kernel is false)"
    r = run_cli("validate", SCENARIOS / "torque_estimation.yaml", "--set", "run.kernel=3", cwd=ROOT)
    assert r.returncode == 2 and r.stderr.startswith("error: run.kernel: ")


def test_bench_prints_kernel_python_and_c_floor(fmu_dir):
    r = run_cli("bench", SCENARIOS / "closed_loop_observer.yaml", "--steps", "2000", cwd=ROOT)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert [line.split(":")[0] for line in lines] == ["kernel", "python", "C floor", "doStep", "ratios"]
    assert "timed in C" in lines[3] and "kernel / C floor" in lines[4]


def test_bench_vs_applies_its_overrides_to_an_ssp_too(fmu_dir, tmp_path):
    ssp = tmp_path / "lqr.ssp"
    assert run_cli("export-ssp", SCENARIOS / "closed_loop_lqr.yaml", "--out", ssp, cwd=ROOT).returncode == 0
    r = run_cli("bench", ssp, "--steps", "300", "--vs", "run.kernel=false", cwd=ROOT)
    assert r.returncode == 0, r.stderr
    first, second = r.stdout.split("with run.kernel=false:")
    assert first.startswith("kernel:  ") and "not used" not in first.splitlines()[0]
    assert second.splitlines()[1] == "kernel:  not used (run.kernel is false)"


def test_a_library_built_from_another_kernel_c_is_not_loaded(fmu_dir, tmp_path, monkeypatch):
    from cosim.compiled import Library, compiler
    other = tmp_path / "kernel.c"
    other.write_text(kernel.SOURCE.read_text() + "\n/* another version */\n")
    built = Library(other, kernel.LIBRARY_NAME, kernel.KERNEL.macro, kernel.KERNEL.function).build(compiler(), tmp_path)
    monkeypatch.setenv("COSIM_KERNEL", str(built))
    monkeypatch.setattr(kernel.KERNEL, "_loaded", None)
    assert kernel.library() is None
    loop, text = kernel.path(cosim.validate(cosim.from_dict(scenario_data("torque_estimation"), base_dir=SCENARIOS)))
    assert loop == "python" and "built from another kernel.c" in text
