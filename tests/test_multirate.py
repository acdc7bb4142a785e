"""Multi-rate co-simulation (cosim.rates): components.X.step, the steps an FMU declares, the sampled exchange, the
kernel against the Python loop, and the supplier ECUs of tests/vendor that need them."""
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "vendor"))
sys.path.insert(0, str(ROOT / "tests" / "fixtures"))
from kit import ECU_PORTS, OBSERVER_ECU_PORTS, timed_fmus  # noqa: E402
from cosim_testkit import run_cli  # noqa: E402

import cosim  # noqa: E402
from cosim import kernel  # noqa: E402
from cosim.errors import ScenarioError  # noqa: E402
from cosim.ordering import SAMPLING  # noqa: E402
from cosim.results import write_csv  # noqa: E402

SCENARIOS = ROOT / "cosim" / "scenarios"
SHIPPED = SCENARIOS / "torque_estimation_ecu_2ms.yaml"
ECU_PORT_ARG = ",".join(f"{k}={v}" for k, v in ECU_PORTS.items())


def shipped(name, overrides=None, ecu=None, metrics=False):
    """A shipped scenario with `overrides` and, when given, its ECU entry replaced."""
    scenario = cosim.load_scenario(SCENARIOS / f"{name}.yaml")
    data = scenario.data
    if ecu is not None:
        data["components"]["ecu"] = ecu
        data["inputs"] = [s for s in data["inputs"] if not s["to"].startswith("ecu.")]
        data["run"]["outputs"] = [c for c in data["run"]["outputs"] if not c.startswith("ecu.")] + ["ecu.tau_motor"]
    if not metrics:
        data["metrics"] = []
    return cosim.from_dict(data, base_dir=scenario.base_dir, overrides=overrides)


def rel(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def driver_table(tmp_path, step):
    """The driver profile released at 2 s, held over steps of `step` (a table signal): the column's inputs are then
    constant over every ECU step, so two 1 ms column steps equal one 2 ms step."""
    from models.profiles import driver_torque
    t = np.arange(0.0, 4.0 + step / 2, step)
    path = tmp_path / "driver.csv"
    np.savetxt(path, np.column_stack([t, driver_torque(t, 1.0, 2.0)]), delimiter=",", header="t,tau",
               comments="", fmt="%.17g")
    return {"inputs[0]": {"to": "column.tau_driver", "type": "table", "file": str(path), "interpolation": "hold"}}


# --- the vendor ECU with a fixed 2 ms step --------------------------------------------------------------------

@pytest.mark.parametrize("use_kernel", [True, False])
def test_a_vendor_ecu_with_a_fixed_2ms_step_equals_the_loop_at_2ms(fmu_dir, tmp_path, use_kernel):
    """closed_loop_lqr with ACME's ECU, whose task runs every 2 ms (canHandleVariableCommunicationStepSize false):
    the column steps at 1 ms and the ECU at its own step, with no key in the scenario. Under Gauss-Seidel the ECU
    steps late, after the column has reached the end of its step, and its command is held over two column steps,
    so at the common times the run equals the whole loop at 2 ms (measured 6e-12 of each column's maximum)."""
    ecu = {"fmu": str(timed_fmus()["ecu_fixed_2ms"]), "block": "EpsEcu", "ports": ECU_PORTS}
    table = driver_table(tmp_path, 0.002)
    multirate = shipped("closed_loop_lqr", {**table, "run.stop": 4.0, "run.kernel": use_kernel}, ecu)
    plan = cosim.validate(multirate)
    assert plan.step == 0.001 and plan.schedule.spans == {"column": 1, "ecu": 2} and plan.schedule.late == ["ecu"]
    assert {n: plan.step * k for n, k in plan.schedule.spans.items()} == {"column": 0.001, "ecu": 0.002}
    a = cosim.run(multirate)
    whole = cosim.run(shipped("closed_loop_lqr", {**table, "run.stop": 4.0, "run.step": 0.002,
                                                  "run.output_interval": 0.002}, ecu))
    assert a.ok and whole.ok, (a.error, whole.error)
    assert len(a.time) == 4001 and len(whole.time) == 2001
    for column in whole.columns:
        assert rel(a.values(column)[::2], whole.values(column)) <= 1e-9, column
    tau = a.values("ecu.tau_motor")
    assert np.all(tau[1:-1:2] == tau[0:-2:2])     # the command is held between the ECU's steps


def test_a_fixed_step_fmu_refuses_another_step_by_name(fmu_dir):
    ecu = {"fmu": str(timed_fmus()["ecu_fixed_2ms"]), "block": "EpsEcu", "ports": ECU_PORTS}
    with pytest.raises(ScenarioError) as e:
        cosim.validate(shipped("closed_loop_lqr", ecu=dict(ecu, step=0.001)))
    assert str(e.value) == ("components.ecu.step: 0.001 s, but acme_ecu_fixed_2ms.fmu declares "
                            "canHandleVariableCommunicationStepSize false, DefaultExperiment stepSize 0.002 s: it "
                            "takes that step only")
    with pytest.raises(ScenarioError) as e:
        cosim.validate(shipped("closed_loop_lqr", {"run.step": 0.0015, "run.output_interval": 0.003}, ecu))
    assert str(e.value) == ("components.ecu: acme_ecu_fixed_2ms.fmu declares canHandleVariableCommunicationStepSize "
                            "false, DefaultExperiment stepSize 0.002 s: its step 0.002 s is neither a whole multiple "
                            "nor a whole divisor of run.step (0.0015 s)")


def test_check_block_reports_a_fixed_step_and_suggests_the_sampled_exchange(fmu_dir):
    r = run_cli("check-block", "EpsEcu", timed_fmus()["ecu_fixed_2ms"], "--ports", ECU_PORT_ARG)
    assert r.returncode == 0, r.stdout
    lines = r.stdout.splitlines()
    assert ("step: cannot change its communication step (canHandleVariableCommunicationStepSize false), "
            "DefaultExperiment stepSize 0.002 s") in lines
    assert any(line.startswith("step: its fixed step 0.002 s is not the contract's step (0.001 s)") for line in lines)
    assert any(line.startswith("suggestion: its step is fixed and no output depends directly on an input") and
               "components.<name>.exchange: sampled" in line for line in lines)
    # what fmpy validate says: pythonfmu lists no InitialUnknowns
    assert any(line.startswith("fmpy validate: 1 problem(s): ModelStructure/InitialUnknowns") for line in lines)
    assert lines[-1] == "acme_ecu_fixed_2ms.fmu is a drop-in for block EpsEcu, profile assist_controller"


# --- the vendor ECU that needs steps of at most 0.5 ms ---------------------------------------------------------

def test_a_vendor_ecu_that_needs_half_millisecond_steps_runs_at_its_step(fmu_dir):
    """At the scenario's 1 ms it fails at t = 0 with its own log; check-block and validate name its step; with
    components.ecu.step: 0.0005 it runs with the column at 1 ms, within 0.1 % of our ECU's run (omega_sw)."""
    ecu = {"fmu": str(timed_fmus()["ecu_fast"]), "block": "EpsEcu", "ports": ECU_PORTS}
    r = cosim.run(shipped("closed_loop_lqr", {"run.stop": 1.0}, ecu))
    assert r.status == "failed" and r.error.startswith("ecu: fmi2DoStep returned discard at t = 0")
    assert "the task takes steps of at most 0.0005 s; doStep of 0.001 s refused" in r.error
    check = cosim.check_block("EpsEcu", timed_fmus()["ecu_fast"], ECU_PORTS)
    assert check.steps == [
        "step: can change its communication step (canHandleVariableCommunicationStepSize true), DefaultExperiment "
        "stepSize 0.0005 s",
        "step: its DefaultExperiment stepSize 0.0005 s is shorter than the contract's step (0.001 s): if it needs "
        "steps of at most that, give components.<name>.step: 0.0005"]
    scenario = shipped("closed_loop_lqr", {"run.stop": 4.0, "inputs[0].t_release": 2.0}, dict(ecu, step=0.0005))
    plan = cosim.validate(scenario)
    assert plan.step == 0.0005 and plan.schedule.spans == {"column": 2, "ecu": 1}
    fast = cosim.run(scenario)
    assert fast.ok, fast.error
    ours = cosim.run(shipped("closed_loop_lqr", {"run.stop": 4.0, "inputs[0].t_release": 2.0}))
    assert len(fast.time) == len(ours.time) == 4001   # recorded on run.output_interval
    a, b = fast.values("column.omega_sw"), ours.values("column.omega_sw")
    assert np.sqrt(np.mean((a - b) ** 2)) <= 1e-3 * np.sqrt(np.mean(b ** 2))


def test_validate_prints_each_components_step_and_what_fmpy_says(fmu_dir, tmp_path):
    path = tmp_path / "fast.yaml"
    ecu = {"fmu": str(timed_fmus()["ecu_fast"]), "block": "EpsEcu", "ports": ECU_PORTS}
    import yaml
    data = shipped("closed_loop_lqr", ecu=ecu).data
    path.write_text(yaml.safe_dump(data))
    r = run_cli("validate", path)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert ("components.ecu: note: its DefaultExperiment stepSize 0.0005 s is shorter than its step here (0.001 s): "
            "if it needs steps of at most that, give components.ecu.step: 0.0005") in lines
    assert "components.column: SteeringColumn.fmu: fmpy validate: no problems" in lines
    assert "stepping loop: kernel (fixed-step loop with held inputs in C)" in lines
    r = run_cli("validate", path, "--set", "components.ecu.step=0.0005")
    lines = r.stdout.splitlines()
    assert " 40000 ticks of 0.0005 s" in lines[0] and (
        "stepping loop: kernel (multi-rate schedule in C (column 0.001 s, ecu 0.0005 s))") in lines
    assert any(line.startswith("components.ecu: steps of 0.0005 s; acme_ecu_fast.fmu can change") for line in lines)


# --- the rules and refusals ----------------------------------------------------------------------------------

def test_a_step_must_be_a_whole_multiple_or_divisor_of_run_step(fmu_dir):
    for value in (0.0015, 0.0007, 0.0):
        with pytest.raises(ScenarioError) as e:
            cosim.validate(shipped("torque_estimation", {"components.ecu.step": value}))
        if value:
            assert str(e.value) == (f"components.ecu.step: {value:g} s is neither a whole multiple nor a whole "
                                    f"divisor of run.step (0.001 s)")
        else:
            assert str(e.value).startswith("components.ecu.step: ")
    plan = cosim.validate(shipped("torque_estimation", {"components.ecu.step": 0.0005,
                                                        "components.tire.step": 1 / 3000}))
    assert plan.step == pytest.approx(1 / 6000) and plan.schedule.spans == {"column": 6, "ecu": 3, "tire": 2}


@pytest.mark.parametrize("override,message", [
    ({"run.stop": 19.999}, "run.stop: the run is 19.999 s long, not a whole number of components.ecu's step (0.002 s)"),
    ({"run.input_derivatives": 1}, "run.input_derivatives: does not combine with multi-rate steps (yet): the inputs "
                                   "are held"),
    ({"run.step_control": {"tolerance": 1e-6}}, "run.step_control: does not combine with multi-rate steps (yet)"),
    ({"components.column.interface": "model_exchange"},
     "components.column.interface: model_exchange does not combine with multi-rate steps (yet)"),
])
def test_what_multirate_does_not_combine_with_is_one_line(fmu_dir, override, message):
    with pytest.raises(ScenarioError) as e:
        cosim.validate(cosim.load_scenario(SHIPPED, override))
    assert str(e.value) == message


def test_results_are_recorded_on_the_output_interval_and_slower_outputs_are_held(fmu_dir):
    r = cosim.run(cosim.load_scenario(SHIPPED, {"run.stop": 2.0}))
    assert r.ok and len(r.time) == 2001 and r.steps == 2000
    tau = r.values("ecu.tau_motor")
    assert np.all(tau[1::2] == tau[0:-1:2]) and not np.all(tau[2::2] == tau[1::2])   # new at every 2 ms
    coarse = cosim.run(cosim.load_scenario(SHIPPED, {"run.stop": 2.0, "run.output_interval": 0.01}))
    assert coarse.time.tolist() == r.time[::10].tolist()
    for column in r.columns:
        assert coarse.values(column).tolist() == r.values(column)[::10].tolist(), column


@pytest.mark.parametrize("overrides", [
    {},
    {"run.algorithm": "jacobi"},
    {"components.ecu.exchange": "sampled"},
    {"components.ecu.step": 0.0005, "components.tire.step": 0.002, "run.output_interval": 0.002},
    {"components.ecu.step": 0.003, "run.algorithm": "jacobi", "run.stop": 5.994},
    {"components.tire.step": 0.004, "run.stop": 5.996, "run.output_interval": 0.004,
     "events": [{"time": 3.0, "set": "tire.v", "value": 0.0}]},
])
def test_the_kernel_and_the_python_loop_write_the_same_results_csv(fmu_dir, tmp_path, overrides):
    bytes_ = []
    for use_kernel in (True, False):
        scenario = cosim.load_scenario(SHIPPED, {"run.stop": 6.0, **overrides, "run.kernel": use_kernel})
        plan = cosim.validate(scenario)
        assert plan.schedule is not None
        assert kernel.path(plan)[0] == ("kernel" if use_kernel else "python")
        result = cosim.run(scenario)
        assert result.ok, result.error
        write_csv(result, tmp_path / "results.csv")
        bytes_.append((tmp_path / "results.csv").read_bytes())
    assert bytes_[0] == bytes_[1]


def test_a_failure_in_a_late_step_names_the_component_and_keeps_the_rows(fmu_dir):
    """abort_above in the middle of a multi-rate run stops both loops at the same row."""
    errors = []
    for use_kernel in (True, False):
        r = cosim.run(cosim.load_scenario(SHIPPED, {"run.abort_above": 0.05, "run.kernel": use_kernel}))
        errors.append((r.status, r.error, len(r.time)))
    assert errors[0] == errors[1] and errors[0][0] == "failed" and "run.abort_above = 0.05" in errors[0][1]


def test_bench_times_the_multirate_kernel_against_every_component_at_every_tick(fmu_dir):
    b = cosim.bench(cosim.load_scenario(SHIPPED), steps=500)
    assert b["loop"] == "kernel" and b["steps_per_tick"] == {"column": 1.0, "ecu": 0.5, "tire": 1.0}
    assert b["single_rate_us"] > 0 and b["master_us"] > 0
    from cosim.apps.benchmark import format_bench
    assert "multi-rate: " in format_bench(b) and "with every component stepped every tick (kernel): ratio" in \
        format_bench(b)


# --- the sampled exchange ---------------------------------------------------------------------------------------

def observer_entry(**extra):
    return {"fmu": str(timed_fmus()["observer_ecu"]), "block": "EpsEcu", "ports": OBSERVER_ECU_PORTS, **extra}


def observer_loop(overrides=None, **extra):
    scenario = shipped("closed_loop_observer", overrides, observer_entry(**extra))
    scenario.data["run"]["outputs"] += ["ecu.tau_driver_hat", "ecu.omega_sw_hat"]
    return scenario


@pytest.mark.parametrize("use_kernel", [True, False])
def test_a_supplier_observer_ecu_marked_sampled_equals_the_all_jacobi_loop(fmu_dir, use_kernel):
    """ACME's 7-state Kalman observer ECU (2 ms task, inputs taken as the samples at the start of its step) with
    our column at 1 ms: marked sampled inside Gauss-Seidel it gets the values at the start of its step and its
    outputs reach the column from the end of it, exactly as under Jacobi. Its driver-torque estimate is 0.23 % of
    RMS off while steering (0.5-15.9 s); without the mark Gauss-Seidel gives it the column's end-of-step values as
    its samples and the loop diverges."""
    sampled = cosim.run(observer_loop({"run.kernel": use_kernel}, exchange="sampled"))
    jacobi = cosim.run(observer_loop({"run.kernel": use_kernel, "run.algorithm": "jacobi"}))
    assert sampled.ok and jacobi.ok, (sampled.error, jacobi.error)
    for column in jacobi.columns:
        assert rel(sampled.values(column), jacobi.values(column)) <= 1e-9, column
    t = sampled.time
    steering = (t > 0.5) & (t < 15.9)
    tau = sampled.values("column.tau_driver")[steering]
    error = sampled.values("ecu.tau_driver_hat")[steering] - tau
    assert np.sqrt(np.mean(error ** 2)) <= 0.01 * np.sqrt(np.mean(tau ** 2))
    late = cosim.run(observer_loop({"run.kernel": use_kernel}))
    assert late.status == "failed" and "the run diverged" in late.error


def test_marked_sampled_our_ecu_reads_its_inputs_at_the_start_of_its_step(fmu_dir):
    plan = cosim.validate(shipped("closed_loop_observer", {"components.ecu.exchange": "sampled"}))
    ecu = plan.components["ecu"]
    items = ecu.info.enumeration_items("sampling")
    assert ecu.parameters["sampling"] == items[SAMPLING[0]] and plan.sampling == {"ecu": "sampling"}
    assert plan.schedule.sampled == ["ecu"]
    plain = cosim.validate(shipped("closed_loop_observer"))
    assert plain.components["ecu"].parameters["sampling"] == items[SAMPLING[1]] and plain.schedule is None
    sampled, jacobi = (cosim.run(shipped("closed_loop_observer", o)) for o in (
        {"components.ecu.exchange": "sampled"}, {"run.algorithm": "jacobi"}))
    for column in jacobi.columns:
        assert rel(sampled.values(column), jacobi.values(column)) <= 1e-9, column


def test_the_sampling_parameter_of_a_component_is_checked(fmu_dir):
    with pytest.raises(ScenarioError) as e:
        cosim.validate(shipped("closed_loop_observer", {"components.ecu.sampling_parameter": "mode"}))
    assert str(e.value) == ("components.ecu.sampling_parameter: 'mode' is not an Enumeration parameter with the items "
                            "start_of_step and end_of_step in EpsEcu.fmu")


def test_an_fmi3_fixed_internal_step_size_takes_whole_multiples(tmp_path):
    """FMI 3 fixedInternalStepSize: communication steps are whole multiples of it. run.step 1 ms on a 0.5 ms internal
    step is one; 0.25 ms gives the component 0.5 ms (multi-rate); 0.75 ms for it is refused by name."""
    import shutil
    from cosim_testkit import fmi3_fixture
    source = fmi3_fixture()
    if source is None:
        pytest.skip("no C compiler")
    path = tmp_path / "fixed_internal.fmu"
    shutil.copy(source, path)
    with zipfile.ZipFile(source) as src, zipfile.ZipFile(path, "w") as dst:
        for item in src.namelist():
            data = src.read(item)
            if item == "modelDescription.xml":
                data = data.replace(b'canHandleVariableCommunicationStepSize="true"',
                                    b'canHandleVariableCommunicationStepSize="true" fixedInternalStepSize="0.0005"')
            dst.writestr(item, data)

    def plan(step, own=None):
        spec = {"fmu": str(path), **({"step": own} if own else {})}
        return cosim.validate(cosim.from_dict({"components": {"lag": spec}, "run": {"stop": 0.1, "step": step}}))
    assert plan(0.001).schedule is None
    coarse = plan(0.00025)
    assert coarse.schedule.spans == {"lag": 2} and coarse.components["lag"].step == 0.0005
    with pytest.raises(ScenarioError) as e:
        plan(0.00025, own=0.00075)
    assert str(e.value) == ("components.lag.step: 0.00075 s, but fixed_internal.fmu declares FMI 3 "
                            "fixedInternalStepSize 0.0005 s: it takes whole multiples of it only")
    check = [line for line in (cosim.check_block("SteeringColumn", path).steps)]
    assert check[0] == ("step: can change its communication step (canHandleVariableCommunicationStepSize true), FMI 3 "
                        "fixedInternalStepSize 0.0005 s (steps are whole multiples of it), no DefaultExperiment "
                        "stepSize")


def test_run_order_is_used_as_given_and_checked(fmu_dir):
    plan = cosim.validate(shipped("torque_estimation", {"run.order": ["column", "tire", "ecu"]}))
    assert plan.order == ["column", "tire", "ecu"]
    for order, message in ((["column", "ecu"], "run.order: lists 2 components but not tire: give every co-simulation "
                                               "component once"),
                           (["column", "ecu", "tyre"], "run.order[2]: unknown component 'tyre' (did you mean 'tire'?)")):
        with pytest.raises(ScenarioError) as e:
            cosim.validate(shipped("torque_estimation", {"run.order": order}))
        assert str(e.value) == message
