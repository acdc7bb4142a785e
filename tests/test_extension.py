"""Extending the master from outside cosim/: an algorithm, an observer and a manipulator defined in this file, added
through the public hooks only (cosim.algorithms.register; Plan.observers and Plan.manipulators, or
cosim.run(..., observers=, manipulators=)), run on a shipped scenario. Nothing in cosim/ names them."""
from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim import algorithms, kernel
from cosim.apps import cli
from cosim.algorithms import FixedSequence
from cosim.manipulators import Manipulator
from cosim.observers import Observer

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "cosim" / "scenarios" / "torque_estimation.yaml"
SHORT = {"run.stop": 2.0}   # 2000 steps of 1 ms


class JacobiStepsReversed(FixedSequence):
    """Jacobi with the doSteps in reverse plan order. Every slave has set its inputs from the previous communication
    point before any of them steps, so the order of the doSteps cannot change a number: it must equal Jacobi."""
    name = "jacobi_steps_reversed"
    reads_previous_point = True
    iterable = False
    kernel_code = None       # the compiled kernel does not implement it
    step_order = None        # the doStep order of the last instance built (slave names)

    @staticmethod
    def sequence(slaves, get):
        JacobiStepsReversed.step_order = [s.name for s in reversed(slaves)]
        return (tuple((s.set, s.name, s.set_name) for s in slaves)
                + tuple((s.step, s.name, s.step_name) for s in reversed(slaves))
                + tuple(get(s) for s in slaves))


class StepLog(Observer):
    """Keeps the tick, the time and one variable's value after every communication step."""

    def __init__(self, component, variable):
        self.component, self.variable = component, variable
        self.ticks, self.times, self.values = [], [], []
        self.started_with = self.ended_at = None

    def started(self, values, plan):
        self.read, self.plan = values, plan
        self.started_with = values.value(self.component, self.variable)

    def stepped(self, n, t):
        self.ticks.append(n)
        self.times.append(t)
        self.values.append(self.read.value(self.component, self.variable))

    def ended(self, n):
        self.ended_at = n


@pytest.fixture
def reversed_jacobi():
    algorithms.register(JacobiStepsReversed)
    yield JacobiStepsReversed
    del algorithms.ALGORITHMS[JacobiStepsReversed.name]   # the registry is the process's: leave it as found


def _run(fmu_dir, observers=(), **overrides):
    return cosim.run(SCENARIO, overrides=dict(SHORT, **overrides), observers=observers)


def test_an_algorithm_from_outside_runs_and_equals_the_builtin_it_must_equal(fmu_dir, reversed_jacobi):
    new = _run(fmu_dir, **{"run.algorithm": "jacobi_steps_reversed"})
    jacobi = _run(fmu_dir, **{"run.algorithm": "jacobi"})                 # the compiled kernel runs this one
    seidel = _run(fmu_dir)
    assert (new.status, jacobi.status, seidel.status) == ("ok", "ok", "ok")
    assert new.algorithm == "jacobi_steps_reversed" and new.steps == 2000
    order = cosim.validate(cosim.load_scenario(SCENARIO, {"run.algorithm": "jacobi_steps_reversed"})).order
    assert reversed_jacobi.step_order == order[::-1] and len(order) == 3
    # the same FMU calls with the same inputs: the same doubles, not merely close ones
    np.testing.assert_array_equal(new.data, jacobi.data)
    np.testing.assert_array_equal(new.time, jacobi.time)
    # and it is not Gauss-Seidel (which a kernel that ignored the algorithm would have run): Jacobi delays every
    # connection by a step, which moves the estimate by far more than rounding
    gap = np.max(np.abs(new.values("ecu.tau_driver_hat") - seidel.values("ecu.tau_driver_hat")))
    assert gap > 1e-6


def test_the_kernel_refuses_an_algorithm_it_does_not_implement_by_name(fmu_dir, reversed_jacobi, capsys):
    scenario = cosim.load_scenario(SCENARIO, {"run.algorithm": "jacobi_steps_reversed"})
    plan = cosim.validate(scenario)
    why = "the kernel does not implement run.algorithm jacobi_steps_reversed (JacobiStepsReversed); it steps in Python"
    assert kernel.path(plan) == ("python", why)
    assert kernel.path(cosim.validate(cosim.load_scenario(SCENARIO)))[0] == "kernel"
    assert cli.main(["validate", str(SCENARIO), "--set", "run.algorithm=jacobi_steps_reversed"]) == 0
    assert f"stepping loop: python ({why})" in capsys.readouterr().out.splitlines()


def test_a_registered_algorithm_is_a_valid_run_algorithm_and_others_are_still_refused(fmu_dir, reversed_jacobi):
    with pytest.raises(cosim.ScenarioError) as refused:
        cosim.validate(cosim.load_scenario(SCENARIO, {"run.algorithm": "sideways"}))
    assert str(refused.value) == "run.algorithm: 'sideways' is not one of jacobi, gauss_seidel, jacobi_steps_reversed"
    with pytest.raises(ValueError, match="is JacobiStepsReversed already"):
        class Impostor(FixedSequence):
            name = "jacobi_steps_reversed"
        algorithms.register(Impostor)


def test_an_algorithm_that_is_not_iterable_is_refused_where_loops_are_iterated(fmu_dir, reversed_jacobi):
    with pytest.raises(cosim.ScenarioError) as refused:
        cosim.validate(cosim.load_scenario(SCENARIO, {"run.algorithm": "jacobi_steps_reversed",
                                                      "run.input_derivatives": 3}))
    assert str(refused.value) == ("run.input_derivatives: = 3 iterates Gauss-Seidel steps; run.algorithm is "
                                  "jacobi_steps_reversed")


def test_an_observer_from_outside_sees_every_step_and_changes_nothing(fmu_dir):
    log = StepLog("ecu", "tau_motor")
    watched = _run(fmu_dir, observers=[log])
    plain = _run(fmu_dir)
    assert watched.status == plain.status == "ok"
    np.testing.assert_array_equal(watched.data, plain.data)   # watching does not change a number
    plan = log.plan
    assert log.ticks == list(range(1, plan.steps + 1)) and log.ended_at == plan.steps == 2000
    np.testing.assert_allclose(log.times, plan.start + np.arange(1, plan.steps + 1) * plan.step, rtol=0, atol=1e-12)
    # every step is recorded here (output_interval = step): what it saw is what the run recorded after each step
    scale, offset = plan.boundary("ecu", "tau_motor")
    recorded = watched.values("ecu.tau_motor")
    assert log.started_with * scale + offset == pytest.approx(recorded[0], rel=1e-12, abs=1e-15)
    np.testing.assert_allclose(np.array(log.values) * scale + offset, recorded[1:], rtol=1e-12, atol=1e-15)
    assert np.ptp(recorded) > 0.1   # the motor torque moves: the comparison is not of constants


def test_an_observer_takes_the_python_loop_and_validate_says_why(fmu_dir):
    plan = cosim.validate(cosim.load_scenario(SCENARIO, SHORT))
    assert kernel.path(plan)[0] == "kernel"
    plan.observers.append(StepLog("column", "omega_sw"))
    assert kernel.path(plan) == ("python", "observers (StepLog) are called between steps from Python")


def test_an_observer_sees_the_steps_step_control_takes(fmu_dir):
    log = StepLog("column", "omega_sw")
    result = cosim.run(SCENARIO.with_name("closed_loop_lqr_step_control.yaml"), overrides=SHORT, observers=[log])
    assert result.status == "ok"
    taken = result.step_control["steps_taken"]
    assert len(log.ticks) == taken < log.plan.steps   # steps of more than one tick were taken
    assert log.ticks[-1] == log.ended_at == log.plan.steps
    assert all(b > a for a, b in zip(log.ticks, log.ticks[1:]))
    np.testing.assert_allclose(log.times, log.plan.start + np.array(log.ticks) * log.plan.step, rtol=0, atol=1e-12)


# --- a manipulator ----------------------------------------------------------------------------------------------

LQR = ROOT / "cosim" / "scenarios" / "closed_loop_lqr.yaml"


class LetGo(Manipulator):
    """The driver lets go of the wheel at tick `at`: column.tau_driver is 0 from then on (it was a signal)."""
    inputs = ("column.tau_driver",)

    def __init__(self, at):
        self.at, self.seen = at, []

    def started(self, inputs, plan):
        self.inputs_ = inputs

    def before_step(self, n, t):
        self.seen.append(n)
        if n == self.at:
            self.inputs_.set("column", "tau_driver", 0.0)


def test_a_manipulator_from_outside_cosim_equals_the_input_event_it_stands_for(fmu_dir):
    let_go = LetGo(at=1500)
    manipulated = cosim.run(LQR, overrides={"run.stop": 3.0}, manipulators=[let_go])
    with_event = cosim.run(LQR, overrides={"run.stop": 3.0, "run.kernel": False,
                                           "events": [{"time": 1.5, "set": "column.tau_driver", "value": 0.0}]})
    assert manipulated.ok and with_event.ok
    assert manipulated.data.tobytes() == with_event.data.tobytes()      # the same mechanism: bit for bit
    tau = manipulated.values("column.tau_driver")
    assert tau[manipulated.time < 1.5].max() > 0.5 and not tau[manipulated.time >= 1.5].any()
    assert let_go.seen == list(range(3000))            # every tick stepped from, not the last one
    plan = cosim.validate(cosim.load_scenario(LQR))
    plan.manipulators.append(LetGo(at=0))
    assert kernel.path(plan) == ("python", "manipulators (LetGo) change inputs between steps from Python")


@pytest.mark.parametrize("target, message", [
    ("column.omega_sw", "'column.omega_sw': its causality is output, not input"),
    ("column.no_such", "'column.no_such': no such variable"),
    ("wheel.tau_driver", "'wheel.tau_driver': no component 'wheel'")])
def test_a_manipulator_declaring_what_it_cannot_set_is_refused_before_the_run(fmu_dir, target, message):
    bad = LetGo(at=0)
    bad.inputs = (target,)
    with pytest.raises(cosim.ScenarioError) as e:
        cosim.run(LQR, overrides={"run.stop": 0.1}, manipulators=[bad])
    assert str(e.value).startswith(f"manipulators[0] (LetGo).inputs: {message}")


def test_a_manipulator_setting_an_undeclared_input_ends_the_run_with_the_reason(fmu_dir):
    class Stray(LetGo):
        def before_step(self, n, t):
            self.inputs_.set("ecu", "omega_sw_meas", 1.0)
    with pytest.raises(KeyError, match="ecu.omega_sw_meas is not among the manipulator's declared inputs "
                                       r"\(column.tau_driver\)"):
        cosim.run(LQR, overrides={"run.stop": 0.1}, manipulators=[Stray(at=0)])


def test_a_manipulator_of_a_model_exchange_input_is_refused_with_the_reason(fmu_dir):
    me = ROOT / "cosim" / "scenarios" / "torque_estimation_me.yaml"
    with pytest.raises(cosim.ScenarioError, match=r"^manipulators\[0\] \(LetGo\).inputs: 'column.tau_driver': column "
                                                  r"is a Model Exchange component; its partition does not see a jump"):
        cosim.run(me, overrides={"run.stop": 0.1}, manipulators=[LetGo(at=0)])
