"""What the FMU declares is used: start, stop, step and tolerance from the DefaultExperiment when the scenario
omits them (a one-FMU scenario may be just `components:`); a stop that is not a whole number of steps ends with
one shorter step; the Model Exchange absolute tolerance is per state, scaled by its nominal, as in fmpy."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
from cosim_testkit import robertson_fixture, run_cli, types_fixture, write_scenario  # noqa: E402

import cosim  # noqa: E402
from cosim.kernel import library, path  # noqa: E402


@pytest.fixture(scope="module")
def types3():
    fmu = types_fixture(3)
    if fmu is None:
        pytest.skip("no C compiler for the fixture")
    return fmu


def test_a_one_fmu_scenario_may_be_just_components(types3, tmp_path):
    plan = cosim.validate(cosim.from_dict({"components": {"m": {"fmu": str(types3)}}}))
    assert (plan.start, plan.stop, plan.step, plan.steps) == (0.0, 2.0, 0.1, 20)   # DefaultExperiment 0, 2, 0.1
    assert plan.defaults == {"start": "DefaultExperiment startTime of m", "stop": "DefaultExperiment stopTime of m",
                             "step": "smallest DefaultExperiment stepSize (m: 0.1)"}
    scenario = write_scenario(tmp_path, f"components:\n  m: {{fmu: {types3}}}\n")
    done = run_cli("validate", scenario)
    assert done.returncode == 0, done.stderr
    assert "run.stop = 2 from the FMUs: DefaultExperiment stopTime of m" in done.stdout
    assert "run.step = 0.1 from the FMUs: smallest DefaultExperiment stepSize (m: 0.1)" in done.stdout


def test_the_scenario_wins_and_without_a_step_fmpy_default_is_taken(types3):
    plan = cosim.validate(cosim.from_dict({"components": {"m": {"fmu": str(types3)}}, "run": {"stop": 5.0}}))
    assert plan.stop == 5.0 and plan.step == 0.1 and "stop" not in plan.defaults
    robertson = robertson_fixture()   # DefaultExperiment stop 40 and tolerance 1e-4, no stepSize
    plan = cosim.validate(cosim.from_dict({"components": {"m": {"fmu": str(robertson), "interface": "model_exchange"}}}))
    assert plan.step == 0.1   # fmpy's Model Exchange default for 40 s (its Co-Simulation one would be 0.05)
    assert plan.defaults["step"] == "no FMU declares a DefaultExperiment stepSize: fmpy's default for the run's length"
    assert plan.model_exchange["rtol"] == 1e-4   # the DefaultExperiment tolerance


def test_fmus_that_disagree_on_the_stop_need_run_stop(types3):
    data = {"components": {"a": {"fmu": str(types3)}, "b": {"fmu": str(robertson_fixture()),
                                                            "interface": "model_exchange"}}}
    with pytest.raises(cosim.ScenarioError) as e:
        cosim.validate(cosim.from_dict(data))
    assert str(e.value) == ("run.stop: not given, and the FMUs' DefaultExperiment stopTime differ (a: 2, b: 40); "
                            "give run.stop")


def test_no_stop_anywhere_is_an_error():
    from cosim_testkit import fixture_fmus
    with pytest.raises(cosim.ScenarioError) as e:
        cosim.validate(cosim.from_dict({"components": {"p": {"fmu": str(fixture_fmus()["lag"])}}}))
    assert str(e.value) == "run.stop: not given, and no FMU declares a DefaultExperiment stopTime"


@pytest.mark.parametrize("interface", ["co_simulation", "model_exchange"])
def test_a_stop_off_the_step_grid_ends_with_one_shorter_step(types3, interface):
    data = {"components": {"m": {"fmu": str(types3), "interface": interface}},
            "inputs": [{"to": "m.Float64_continuous_input", "type": "constant", "value": 3.0}],
            "run": {"stop": 0.09999, "step": 0.001, "outputs": ["m.integral"]}}
    plan = cosim.validate(cosim.from_dict(data))
    assert plan.steps == 100 and plan.last_step == pytest.approx(0.00099, rel=1e-9)
    r = cosim.run(data)
    assert r.status == "ok", r.error
    assert len(r.time) == 101 and r.time[-1] == 0.09999 and r.time[-2] == pytest.approx(0.099, abs=1e-15)
    assert r.values("m.integral")[-1] == pytest.approx(3.0 * 0.09999, rel=1e-12)
    assert r.simulated_time == pytest.approx(0.09999, rel=1e-15)


def test_the_shorter_last_step_is_bit_identical_in_kernel_and_python_loop(types3, tmp_path):
    if library() is None:
        pytest.skip("kernel not built")
    data = {"components": {"m": {"fmu": str(types3)}},
            "inputs": [{"to": "m.Float64_continuous_input", "type": "sine", "freq": 3.0}],
            "run": {"stop": 0.2503, "step": 0.001, "output_interval": 0.01,
                    "outputs": ["m.integral", "m.Float64_continuous_output", "m.Float64_continuous_input"]}}
    kernel = cosim.from_dict(data)
    assert path(cosim.validate(kernel))[0] == "kernel"
    python = cosim.from_dict(data, overrides={"run.kernel": False})
    for name, s in (("k", kernel), ("p", python)):
        cosim.write_results(cosim.run(s), tmp_path / name, plots=False)
    a, b = ((tmp_path / n / "results.csv").read_bytes() for n in "kp")
    assert a == b and a.decode().splitlines()[-1].startswith("0.2503,")


def test_model_exchange_absolute_tolerance_is_rtol_times_each_nominal_as_fmpy():
    import fmpy
    robertson = robertson_fixture()
    if robertson is None:
        pytest.skip("no C compiler for the fixture")
    ref = fmpy.simulate_fmu(str(robertson))   # rtol 1e-4 (DefaultExperiment), abstol rtol x nominal, max step 0.8

    def run(**solver):
        r = cosim.run({"components": {"m": {"fmu": str(robertson), "interface": "model_exchange",
                                            "solver": dict({"max_step": 0.8}, **solver)}}, "run": {"step": 0.1}})
        assert r.status == "ok", r.error
        return max(float(np.max(np.abs(r.values(f"m.{y}") - ref[y]))) for y in ("y1", "y3"))

    scaled, fixed = run(), run(atol=1e-10)
    # measured: 2.5e-6 apart with the nominals, 3.2e-5 with one absolute tolerance for every state (y2 ~ 1e-5)
    assert scaled < 1e-5 and fixed > 3 * scaled
    from cosim.master import Instance, start   # the tolerances the partition hands the solver
    from cosim.model_exchange import Partition
    plan = cosim.validate(cosim.from_dict({"components": {"m": {"fmu": str(robertson),
                                                                "interface": "model_exchange"}}}))
    inst = Instance(plan.components["m"])
    try:
        layout, _, _ = start(plan, [inst])
        partition = Partition(plan, [inst], layout)
        assert list(partition.absolute_tolerances(0.0)) == [1e-4, 1e-9, 1e-4]
    finally:
        inst.close()
