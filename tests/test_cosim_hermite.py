"""run.input_derivatives: 3, the iterated cubic Hermite coupling (cosim.interpolation, cosim.iteration).

Each interpolated input follows the cubic through its source's values and derivatives at both ends of the
step; the ends of a source stepped after its receiver are solved by Newton's method at every step. Errors are
omega_sw's RMS error / its RMS against ``models.reference`` over the first 2 s, on the run's own grid.
"""
import functools

import numpy as np
import pytest
import yaml

import cosim
import cosim.kernel
from cosim.errors import ScenarioError
from cosim.interpolation import hermite_derivatives, signal_weights
from cosim.apps.report import Report
from models import reference

from test_cosim_input_derivatives import REFERENCE, SCENARIOS, T, plan_of, scenario, slopes

RNG = np.random.default_rng(7)


def taylor(c, s):
    """c[0] + c[1] s + c[2] s^2 / 2 + c[3] s^3 / 6."""
    return c[0] + c[1] * s + c[2] * s ** 2 / 2 + c[3] * s ** 3 / 6


@pytest.mark.parametrize("h", [1e-4, 1e-3, 0.02])
def test_the_hermite_derivatives_reproduce_any_cubic(h):
    for _ in range(20):
        c = RNG.normal(size=4) * np.array([1.0, 1.0 / h, 1.0 / h ** 2, 1.0 / h ** 3])
        d = np.array([c[1], c[2], c[3], 0.0])   # the derivative's Taylor coefficients
        got = hermite_derivatives(taylor(c, 0.0), taylor(d, 0.0), taylor(c, h), taylor(d, h), h)
        scale = np.abs(c[1:]) + np.abs(c[1:]).max() * np.array([1.0, 1.0 / h, 1.0 / h ** 2])
        assert np.all(np.abs(np.array(got) - c[1:]) <= 1e-9 * scale)


def test_the_signal_weights_reproduce_any_cubic():
    h = 1e-3
    left = h * (1 - 1e-9)
    W = signal_weights(h, left)
    for _ in range(20):
        c = RNG.normal(size=4) * np.array([1.0, 1.0 / h, 1.0 / h ** 2, 1.0 / h ** 3])
        samples = taylor(c, np.array([0.0, h / 3, 2 * h / 3, left]))
        assert np.allclose(W @ samples, c[1:], rtol=1e-6)


def test_order_3_makes_every_connection_into_an_interpolating_fmu_cubic_and_iterates_the_loops():
    plan = plan_of(scenario("torque_estimation", input_derivatives=3))
    assert plan.input_derivative_order == 3 and len(plan.derivative_links) == 8
    loops = plan.iterate_loops
    assert loops.sources == [("tire", "tau_load"), ("ecu", "tau_motor")] == loops.rate_sources
    assert loops.members == ["column", "ecu", "tire"]
    assert cosim.kernel.path(plan)[0] == "python"


def test_a_receiver_that_takes_order_1_gets_the_line_between_the_end_values():
    data = scenario("closed_loop_lqr", input_derivatives=3)
    data["components"]["column"]["input_derivative_order"] = 1
    plan = plan_of(data)
    assert plan.iterate_loops.sources == [("ecu", "tau_motor")] and plan.iterate_loops.rate_sources == []


def test_a_python_ecu_without_derivatives_is_held_and_its_command_is_a_line():
    data = scenario("closed_loop_observer", input_derivatives=3)
    data["components"]["ecu"]["backend"] = "python"
    plan = plan_of(data)
    assert not any(l.to[0] == "ecu" for l in plan.derivative_links)
    assert plan.iterate_loops.sources == [("ecu", "tau_motor")] and plan.iterate_loops.rate_sources == []


@pytest.mark.parametrize("run, key, words", [
    ({"input_derivatives": 3, "algorithm": "jacobi"}, "run.input_derivatives", "Gauss-Seidel"),
    ({"input_derivatives": 3, "step_control": {"tolerance": 1e-6}}, "run.input_derivatives", "step_control"),
    ({"input_derivatives": 1, "iterate_loops": {}}, "run.input_derivatives", "3"),
    ({"input_derivatives": 2}, "run.input_derivatives", "0, 1"),
    ({"input_derivatives": True}, "run.input_derivatives", "0, 1"),
])
def test_what_order_3_cannot_do_is_a_scenario_error(run, key, words):
    with pytest.raises(ScenarioError) as e:
        plan_of(scenario("closed_loop_lqr", **run))
    assert key in str(e.value) and words in str(e.value)


@pytest.mark.parametrize("value", [0, 4, "3", True])
def test_a_bad_input_derivative_order_names_the_component(value):
    data = scenario("closed_loop_lqr", input_derivatives=3)
    data["components"]["column"]["input_derivative_order"] = value
    with pytest.raises(ScenarioError) as e:
        plan_of(data)
    assert "components.column.input_derivative_order" in str(e.value)


@functools.lru_cache(maxsize=None)
def tight_reference(name, stop, t_release):
    """models.reference of the scenario `name` solved to rtol 1e-12, computed once for the tests that use it."""
    return reference.simulate(t_end=stop, dt_out=0.002, rtol=1e-12, atol=1e-14, t_release=t_release,
                              **REFERENCE[name])


def errors(name, steps, cap=None, stop=T, t_release=16.0):
    """omega_sw's RMS error / RMS with order 3 at each step, against a reference solved to rtol 1e-12 (the order-3
    errors of the linear loops fall below the default reference's 1e-9 from 1 ms down)."""
    ref = tight_reference(name, stop, t_release)
    out, stats = [], []
    for h in steps:
        data = scenario(name, stop=stop, step=h, output_interval=h, input_derivatives=3)
        for signal in data["inputs"]:
            if signal["type"] == "driver_profile":
                signal["t_release"] = t_release
        if cap:
            for comp in data["components"].values():
                comp["input_derivative_order"] = cap
        r = cosim.run(cosim.from_dict(data, base_dir=SCENARIOS))
        assert r.ok, r.error
        out.append(Report.errors(r, "column.omega_sw", ref, "omega_sw")[0])
        stats.append(r.iteration)
    return np.array(out), stats


def test_lqr_with_lines_between_the_end_values_is_second_order():
    """Order 3 into receivers of order 1: each input the line through its source's end values (measured
    0.00061 / 0.00015 / 0.000038 % at 2 / 1 / 0.5 ms, half the order-1 extrapolation's error)."""
    e, stats = errors("closed_loop_lqr", (0.002, 0.001, 0.0005), cap=1)
    assert np.all(slopes(e) >= 1.9), (e, slopes(e))
    assert e[1] < 1e-5
    assert all(s["most_iterations_in_a_step"] == 1 and s["jacobians"] == 1 for s in stats)


@pytest.mark.parametrize("name, order", [("closed_loop_lqr", 3.5), ("closed_loop_observer", 3.5),
                                         ("torque_estimation", 1.8)])
def test_the_closed_loops_converge_with_order_3_from_4ms(name, order):
    """Measured (omega_sw RMS error / RMS, first 2 s) at 4 / 2 / 1 / 0.5 ms: LQR 2.1e-5, 2.2e-8, 1.3e-9,
    8.6e-11; observer 2.2e-5, 4.2e-6, 3.3e-8, 9.4e-10; torque estimation 3.6e-5, 3.4e-6, 5.5e-7, 1.4e-7. The
    column and the ECU take the cubic exactly and the coupling is then fourth order; the tire freezes its inputs
    at the step's midpoint (local error h^3), so torque estimation is second order. Order 1 diverges at 2 ms in
    both observer loops (test_cosim_input_derivatives)."""
    e, stats = errors(name, (0.004, 0.002, 0.001, 0.0005))
    assert np.all(slopes(e[1:]) >= order), (e, slopes(e))
    assert e[0] < 1e-4 and e[2] <= 1e-6            # 4 ms runs; at 1 ms far below the 0.01 % of issue 11
    for s in stats:
        assert s["worst_residual"] <= s["tolerance"] and s["most_iterations_in_a_step"] <= 5
        assert s["iterations"] <= 2.1 * s["steps"]   # one or two Newton iterations per step


@pytest.mark.parametrize("name, at_1ms, order", [("closed_loop_lqr", 1e-7, 3.5), ("closed_loop_observer", 1e-5, 3.0),
                                                 ("torque_estimation", 1e-5, 1.8)])
def test_the_release_inside_the_run_keeps_the_order(name, at_1ms, order):
    """The driver torque jumps at 1 s. The slopes read after the step that ends there are left limits; the master
    reads them again once the new inputs are set, and the FMUs then give the derivatives at the start of the
    pending step. Measured at 2 / 1 / 0.5 ms: LQR 7.8e-7, 4.9e-8, 3.1e-9; observer 1.6e-4, 1.2e-6, 3.4e-8;
    torque estimation 1.7e-5, 2.5e-6, 3.4e-7 (left limits: 2e-4 after the release at 1 ms, second order)."""
    e, _ = errors(name, (0.002, 0.001, 0.0005), t_release=1.0)
    assert e[1] <= at_1ms and slopes(e)[-1] >= order, (e, slopes(e))


def test_order_3_iterates_a_feedthrough_loop_without_run_iterate_loops():
    """Order 3 iterates every loop, so a direct-feedthrough loop (the driver's arm) needs no run.iterate_loops."""
    with open(SCENARIOS / "driver_arm_loop.yaml") as f:
        data = yaml.safe_load(f)
    del data["run"]["iterate_loops"]
    data["run"].update(input_derivatives=3, stop=0.05)
    r = cosim.run(cosim.from_dict(data, base_dir=SCENARIOS))
    assert r.ok, r.error
    assert r.iteration["unknowns"] == ["driver.tau_driver"] and r.iteration["worst_residual"] <= 1e-9
