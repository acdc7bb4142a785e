"""run.input_derivatives: which inputs get order-1 derivatives, and the closed loops' convergence order with them.

The errors are omega_sw's RMS error / its RMS against ``models.reference`` over the first 2 s (steering, no
release), on the reference's 2 ms grid (a point of every run's grid: no interpolation error). Measured: LQR
0.0011 / 0.00030 / 0.000078 % at 2 / 1 / 0.5 ms (slopes 1.89, 1.95); torque_estimation 0.024 / 0.0044 /
0.00063 % at 1 / 0.5 / 0.25 ms (slopes 2.4, 2.8), 0.22 % at 1 ms with held inputs. The observer loops diverge
at 2 ms with derivatives (docs/cosim.md: the command's extrapolation through the ECU's inner loop), so their
order is measured from 1 ms down.
"""
import functools
from pathlib import Path

import numpy as np
import pytest
import yaml

import cosim
from cosim.errors import ScenarioError
from cosim.apps.report import Report
from models import reference

SCENARIOS = Path(cosim.__file__).parent / "scenarios"
T = 2.0
REFERENCE = {"closed_loop_lqr": {"controller": "state_feedback"},
             "closed_loop_observer": {"controller": "observer_known_inputs"},
             "torque_estimation": {"controller": "extended_observer", "tire": True, "speed": 2.7777777777777777}}


def scenario(name, **run):
    with open(SCENARIOS / f"{name}.yaml") as f:
        data = yaml.safe_load(f)
    data["run"].update(run)
    return data


def plan_of(data):
    return cosim.build_plan(cosim.from_dict(data, base_dir=SCENARIOS))


def driven(plan):
    return sorted(f"{l.to[0]}.{plan.components[l.to[0]].display(l.to[1])}" for l in plan.derivative_links)


def test_order_1_picks_the_inputs_of_interpolating_fmus_and_the_default_holds_them():
    every = ["column.tau_driver", "column.tau_load", "column.tau_motor", "ecu.omega_s_meas",
             "ecu.tau_torsion_meas", "tire.delta", "tire.delta_dot", "tire.v"]
    assert driven(plan_of(scenario("torque_estimation", input_derivatives=1))) == every   # native FMI 2: all
    assert plan_of(scenario("torque_estimation")).derivative_links == []                    # default: held
    assert plan_of(scenario("torque_estimation", input_derivatives=0)).derivative_links == []
    data = scenario("torque_estimation", input_derivatives=1)
    data["components"]["ecu"]["backend"] = "python"   # pythonfmu: no input or output derivatives
    got = driven(plan_of(data))                      # the command gets its slope from its last two values
    assert "column.tau_motor" in got and not any(n.startswith("ecu.") for n in got)
    for comp in data["components"].values():          # FMI 3 has no input derivatives
        comp.update(backend="native", fmi_version=3)
    assert plan_of(data).derivative_links == []


def test_bad_order_is_a_scenario_error():
    with pytest.raises(ScenarioError) as e:
        plan_of(scenario("closed_loop_lqr", input_derivatives=2))
    assert "run.input_derivatives" in str(e.value) and "0" in str(e.value) and "1" in str(e.value)


@functools.lru_cache(maxsize=None)
def reference_of(name, t_release):
    """models.reference of the scenario `name` over T s, computed once for the tests that compare with it."""
    return reference.simulate(t_end=T, dt_out=0.002, t_release=t_release, **REFERENCE[name])


def errors(name, steps, order, backend_ecu=None, t_release=16.0):
    ref = reference_of(name, t_release)
    out = []
    for h in steps:
        data = scenario(name, stop=T, step=h, output_interval=h, input_derivatives=order)
        data["inputs"][0]["t_release"] = t_release
        if backend_ecu:
            data["components"]["ecu"]["backend"] = backend_ecu
        r = cosim.run(cosim.from_dict(data, base_dir=SCENARIOS))
        assert r.ok, r.error
        out.append(Report.errors(r, "column.omega_sw", ref, "omega_sw")[0])
    return np.array(out)


def slopes(e):
    return np.log2(e[:-1] / e[1:])


def test_lqr_converges_second_order_with_derivatives():
    e = errors("closed_loop_lqr", (0.002, 0.001, 0.0005), 1)
    assert np.all(slopes(e) >= 1.8), (e, slopes(e))


def test_a_jump_of_the_driver_torque_keeps_second_order():
    """The release at 1 s falls on a communication point: the signal's slope is its left limit at the step's end,
    so the jump starts the next step (a ramp over the step before it would make the loop first order)."""
    e = errors("closed_loop_lqr", (0.002, 0.001, 0.0005), 1, t_release=1.0)
    assert np.all(slopes(e) >= 1.8), (e, slopes(e))


def test_lqr_second_order_from_last_two_values():
    """The pythonfmu ECU gives no output derivatives: the column's command slope comes from its last two values."""
    e = errors("closed_loop_lqr", (0.002, 0.001, 0.0005), 1, backend_ecu="python")
    assert np.all(slopes(e) >= 1.8), (e, slopes(e))


@pytest.mark.parametrize("name", ["closed_loop_observer", "torque_estimation"])
def test_observer_loops_converge_second_order_from_1ms(name):
    e = errors(name, (0.001, 0.0005, 0.00025), 1)
    assert np.all(slopes(e) >= 1.8), (e, slopes(e))
    held = errors(name, (0.001,), 0)[0]
    assert e[0] < held / 5   # at 1 ms: 0.02 % against 0.18-0.22 % held


def step_map_radius(h, ramp):
    """Spectral radius of one Gauss-Seidel macro step (column, then ECU in mode observer_known_inputs, the
    scenario's design) as the master runs it, built from models/ (the map is linear); eigenvalues 1 (the angle
    integrators, the sample counter) left out."""
    from models import column, control, ecu
    p = column.ColumnParams()
    stepper = ecu.EcuStepper(p, control.design_ecu(p, 3.0, 12.0, 1.0, (-300.0, -330.0, -360.0)))
    col = column.ColumnStepper(p)
    mode = ecu.mode_by_name("observer_known_inputs")
    none = (0.0, 0.0)

    def macro_step(state):
        s, z = state[:4], state[4:]
        u = z[ecu.LAYOUT["u"][0]]
        x = column.paper_state(s)
        if not ramp:
            s1 = col.step(s, 0.0, 0.0, u, h)
            x1 = column.paper_state(s1)
            return np.concatenate([s1, stepper.step(mode, z, np.array([x1[1], p.k * x1[2]]), x1, none, h)])
        s1 = col.step(s, 0.0, 0.0, u, h, slopes=[0.0, 0.0, stepper.output_rates(mode, z, none)["tau_motor"]])
        x1 = column.paper_state(s1)
        y, y1 = np.array([x[1], p.k * x[2]]), np.array([x1[1], p.k * x1[2]])
        return np.concatenate([s1, stepper.step(mode, z, y, x, none, h, rates=((y1 - y) / h, (x1 - x) / h, none))])
    n = 4 + ecu.N_INTERNAL
    base = macro_step(np.zeros(n))
    M = np.column_stack([macro_step(e) - base for e in np.eye(n)])
    ev = np.linalg.eigvals(M)
    return float(np.max(np.abs(ev[np.abs(ev - 1.0) > 1e-9])))


def test_why_the_observer_loop_diverges_at_2ms():
    """The command's ramp makes the step map unstable at 2 ms (radius 3.7), not at 1 ms (0.992, the slowest
    pole); held, it is stable at both (docs/cosim.md)."""
    assert step_map_radius(0.002, ramp=True) > 3.0
    assert step_map_radius(0.001, ramp=True) == pytest.approx(np.exp(-8.39 * 0.001), abs=2e-4)
    assert step_map_radius(0.002, ramp=False) < 1.0
