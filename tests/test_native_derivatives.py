"""Order-1 input and output derivatives of the native SteeringColumn (FMI 2 in, FMI 2 and 3 out).

The column's step with input derivatives is the exact first-order-hold step of ``models.column`` (C against
Python to 1e-9 of each state's magnitude, and the step against scipy's solve_ivp of the ramp to 1e-9). The
derivatives apply to the next step only. The output derivatives are those of ``models.column.output_derivatives``.
"""
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from scipy.integrate import solve_ivp

sys.path.insert(0, str(Path(__file__).parent / "native"))
import native_support as ns  # noqa: E402
from models import column, control, ecu, tire  # noqa: E402

END_OF_STEP = ecu.SAMPLING.index("end_of_step") + 1   # the ECU's sampling item these tests drive it in

INPUTS = ("tau_driver", "tau_load", "tau_motor")
W0 = {"tau_driver": 0.8, "tau_load": -1.5, "tau_motor": 0.05}
RATE = {"tau_driver": 3.0, "tau_load": -20.0, "tau_motor": 1.5}
STATE = ("theta_sw", "theta_s", "omega_sw", "omega_s")


def column_fmu(version=2):
    f = ns.Fmu(ns.native_fmus()["SteeringColumn", version])
    f.init(theta_sw_0=0.01, omega_sw_0=-0.3, omega_s_0=0.2)
    return f


def set_rates(f, rates):
    f.set_input_derivatives(list(rates), [list(rates.values())])


def column_after_ramp_step(h):
    """The column FMU after its first step, of length h, with inputs W0 and slopes RATE; and its start state."""
    f = column_fmu()
    s0 = f.get(STATE)
    f.set(**W0)
    set_rates(f, RATE)
    f.step(0.0, h)
    return f, s0


def test_declared_capabilities():
    md2 = read_model_description(str(ns.native_fmus()["SteeringColumn", 2]))
    md3 = read_model_description(str(ns.native_fmus()["SteeringColumn", 3]))
    assert md2.coSimulation.canInterpolateInputs and md2.coSimulation.maxOutputDerivativeOrder == 1
    assert md3.coSimulation.maxOutputDerivativeOrder == 1
    md = read_model_description(str(ns.native_fmus()["EpsEcu", 2]))
    assert md.coSimulation.canInterpolateInputs and md.coSimulation.maxOutputDerivativeOrder == 1


def test_ramp_step_is_exact_and_matches_python():
    h = 0.05  # a long step: the ramp matters
    f, s0 = column_after_ramp_step(h)
    s_c = f.get(STATE)
    p = column.ColumnParams()
    s_py = column.ColumnStepper(p).step(s0, *[W0[n] for n in INPUTS], h, slopes=[RATE[n] for n in INPUTS])
    assert np.max(np.abs(s_c - s_py)) <= 1e-9 * np.max(np.abs(s_py))

    def rhs(t, s):
        return column.rhs(p, s, *[W0[n] + RATE[n] * t for n in INPUTS])
    exact = solve_ivp(rhs, (0.0, h), s0, method="DOP853", rtol=1e-13, atol=1e-15).y[:, -1]
    assert np.max(np.abs(s_c - exact)) <= 1e-9 * np.max(np.abs(exact))
    held = column.ColumnStepper(p).step(s0, *[W0[n] for n in INPUTS], h)
    assert np.max(np.abs(held - exact)) > 1e-4 * np.max(np.abs(exact))  # the ramp made a difference
    # the step ends with each input at its extrapolated value: alpha_sw sees tau_driver + h d(tau_driver)/dt
    alpha = f.get(["alpha_sw"])[0]
    end = column.outputs(p, s_py, W0["tau_driver"] + h * RATE["tau_driver"])["alpha_sw"]
    assert alpha == pytest.approx(end, rel=1e-9)
    f.free()


def test_derivatives_apply_to_the_next_step_only():
    h = 0.01
    p = column.ColumnParams()
    f, s = column_after_ramp_step(h)
    stepper = column.ColumnStepper(p)
    s = stepper.step(s, *[W0[n] for n in INPUTS], h, slopes=[RATE[n] for n in INPUTS])
    w1 = [W0[n] + h * RATE[n] for n in INPUTS]
    f.set(**dict(zip(INPUTS, w1)))
    f.step(h, h)  # no derivatives set again: inputs held
    s = stepper.step(s, *w1, h)
    assert np.max(np.abs(f.get(STATE) - s)) <= 1e-9 * np.max(np.abs(s))
    f.free()


@pytest.mark.parametrize("version", [2, 3])
def test_output_derivatives_match_models(version):
    p = column.ColumnParams()
    f = column_fmu(version)
    f.set(**W0)
    f.step(0.0, 0.01)
    outs = ns.outputs_of("SteeringColumn")
    got = f.output_derivatives(outs)
    want = column.output_derivatives(p, f.get(STATE), *[W0[n] for n in INPUTS])
    want = np.array([want[n] for n in outs])
    assert np.max(np.abs(got - want)) <= 1e-12 * np.max(np.abs(want))
    # and they are the time derivatives: central difference of the outputs along a short held-input run
    d = 1e-6
    g = column_fmu(version)
    g.set(**W0)
    g.step(0.0, 0.01 - d)
    before = g.get(outs)
    g.step(0.01 - d, 2 * d)
    fd = (g.get(outs) - before) / (2 * d)
    assert np.max(np.abs(fd - got)) <= 1e-6 * np.max(np.abs(got))
    f.free()
    g.free()


def test_bad_derivative_calls_are_refused():
    f = column_fmu()
    with pytest.raises(Exception):
        f.fmu.setRealInputDerivatives([f.vr("tau_driver")], [4], [1.0])
    assert any("tau_driver: derivative order 4: orders 1 to 3 are accepted" in m for m in f.messages)
    g = column_fmu()
    with pytest.raises(Exception):
        g.fmu.setRealInputDerivatives([g.vr("omega_sw")], [1], [1.0])
    assert any("omega_sw (value reference" in m and "is not a Real input" in m for m in g.messages)
    t = ns.Fmu(ns.native_fmus()["LuGreTire", 2])
    t.init()
    with pytest.raises(Exception):
        t.fmu.setRealInputDerivatives([t.vr("delta")], [1], [float("nan")])
    assert any("d/dt delta = nan: must be finite" in m for m in t.messages)


TIRE_IN = ("delta", "delta_dot", "v")
TIRE_OUT = ("tau_load", "M_sa", "M_st", "beta")


def test_tire_ramp_step_and_output_derivatives_match_python():
    """C against models.tire over 200 steps with input derivatives: states via outputs, output derivatives."""
    h = 1e-3
    f = ns.Fmu(ns.native_fmus()["LuGreTire", 2])
    f.init()
    model = tire.TireModel(tire.TireParams())
    z = np.zeros(3)
    worst = 0.0
    for i in range(200):
        t = i * h
        u = (0.03 * np.sin(2 * t), 0.06 * np.cos(2 * t), 2.0 + t)
        r = (0.06 * np.cos(2 * t), -0.12 * np.sin(2 * t), 1.0)
        f.set(**dict(zip(TIRE_IN, u)))
        f.set_input_derivatives(TIRE_IN, [r])
        f.step(t, h)
        z = model.step(z, *u, h, rates=r)
        end = [a + h * b for a, b in zip(u, r)]
        want = model.outputs(z, *end)
        want_rate = model.output_rates(z, *end, r)
        got = f.get(TIRE_OUT)
        got_rate = f.output_derivatives(TIRE_OUT)
        for name, g, gr in zip(TIRE_OUT, got, got_rate):
            worst = max(worst, abs(g - want[name]) / (abs(want[name]) + 1e-12),
                        abs(gr - want_rate[name]) / (abs(want_rate[name]) + 1e-9))
    assert worst <= 1e-9
    f.free()


def test_tire_ramp_step_is_second_order():
    """One step with linear inputs against solve_ivp: the local error falls by >= 6 per halving (h^3: 8)."""
    model = tire.TireModel(tire.TireParams())
    z0 = np.array([1e-4, 5e-5, 1e-3])
    u0, r = np.array([0.02, 0.3, 2.0]), np.array([0.3, -40.0, 5.0])

    def rhs(t, z):
        return model.derivatives(z, *(u0 + r * t))
    errors = []
    for h in (2e-3, 1e-3, 5e-4):
        exact = solve_ivp(rhs, (0.0, h), z0, method="DOP853", rtol=1e-13, atol=1e-18).y[:, -1]
        errors.append(np.max(np.abs(model.step(z0, *u0, h, rates=r) - exact) / np.abs(exact)))
    assert errors[0] / errors[1] >= 6 and errors[1] / errors[2] >= 6, errors


ECU_IN = ("omega_sw_meas", "omega_s_meas", "torsion_meas", "tau_torsion_meas", "tau_driver_known", "tau_load_known")
ECU_OUT = ("tau_motor", "omega_sw_hat", "omega_s_hat", "torsion_hat", "tau_driver_hat", "tau_load_hat")
# as test_native_agreement: the decoupled observer's badly scaled exponential, 25 steps of the unstable replay
ECU_RTOL = {"decoupled_observer": 1e-6}


@pytest.mark.parametrize("mode", ecu.MODE_NAMES)
def test_ecu_ramp_step_and_output_derivatives_match_python(mode):
    h = 1e-3
    p = column.ColumnParams()
    d = control.design_ecu(p)
    m = ecu.mode_by_name(mode)
    start = dict(zip(ECU_IN, [0.2, 0.1, 0.005, 0.5, 0.3, 0.2]))
    f = ns.Fmu(ns.native_fmus()["EpsEcu", 2])
    f.set(**start)
    f.init(mode=ecu.MODE_NAMES.index(mode) + 1, sampling=END_OF_STEP)
    stepper = ecu.EcuStepper(p, d)
    z = stepper.initial(m, np.array([start["omega_s_meas"], start["tau_torsion_meas"]]),
                        np.array([start["omega_sw_meas"], start["omega_s_meas"], start["torsion_meas"]]),
                        (start["tau_driver_known"], start["tau_load_known"]))
    worst = 0.0
    for k in range(25):
        t = k * h
        v = {n: start[n] + 0.1 * np.sin(3 * t + i) for i, n in enumerate(ECU_IN)}
        r = {n: 0.3 * np.cos(3 * t + i) for i, n in enumerate(ECU_IN)}
        f.set(**v)
        f.set_input_derivatives(ECU_IN, [[r[n] for n in ECU_IN]])
        f.step(t, h)
        rates = ([r["omega_s_meas"], r["tau_torsion_meas"]],
                 [r["omega_sw_meas"], r["omega_s_meas"], r["torsion_meas"]], [r["tau_driver_known"], r["tau_load_known"]])
        z = stepper.step(m, z, np.array([v["omega_s_meas"], v["tau_torsion_meas"]]),
                         np.array([v["omega_sw_meas"], v["omega_s_meas"], v["torsion_meas"]]),
                         (v["tau_driver_known"], v["tau_load_known"]), h, rates=rates)
        known_end = (v["tau_driver_known"] + h * r["tau_driver_known"], v["tau_load_known"] + h * r["tau_load_known"])
        want, want_rate = stepper.outputs(m, z, known_end), stepper.output_rates(m, z, known_end)
        got = f.get(ECU_OUT)
        got_rate = f.output_derivatives(ECU_OUT)
        a = np.array([want[n] for n in ECU_OUT])
        b = np.array([want_rate[n] for n in ECU_OUT])
        worst = max(worst, np.max(np.abs(got - a)) / np.max(np.abs(a)), np.max(np.abs(got_rate - b)) / np.max(np.abs(b)))
    assert worst <= ECU_RTOL.get(mode, 1e-9)
    f.free()


def test_output_derivatives_before_a_step_are_those_at_its_start():
    """Asked for between setting input derivatives and doStep, the output derivatives use the pending inputs'
    start slopes (what a master needs where an input jumps); after the step, the end-of-step rates again."""
    h = 1e-3
    f, _ = column_after_ramp_step(h)       # each input ends at its ramp's end value, tau_driver's rate 3.0
    end = {n: W0[n] + RATE[n] * h for n in INPUTS}
    p = column.ColumnParams()

    def expected(tau_v, rate):
        return column.output_derivatives(p, f.get(STATE), tau_v, end["tau_load"], end["tau_motor"],
                                         tau_v_rate=rate)["alpha_sw"]
    assert f.output_derivatives(["alpha_sw"])[0] == pytest.approx(expected(end["tau_driver"], 3.0), rel=1e-9)
    f.set(tau_driver=0.0)                   # a jump of the driver torque, then its new slope
    set_rates(f, {"tau_driver": -2.0})
    assert f.output_derivatives(["alpha_sw"])[0] == pytest.approx(expected(0.0, -2.0), rel=1e-9)
    f.step(h, h)
    assert f.output_derivatives(["alpha_sw"])[0] == pytest.approx(expected(-2.0 * h, -2.0), rel=1e-9)
