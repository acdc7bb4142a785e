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
from models import column  # noqa: E402

INPUTS = ("tau_driver", "tau_load", "tau_motor")
W0 = {"tau_driver": 0.8, "tau_load": -1.5, "tau_motor": 0.05}
RATE = {"tau_driver": 3.0, "tau_load": -20.0, "tau_motor": 1.5}
STATE = ("theta_sw", "theta_s", "omega_sw", "omega_s")


def column_fmu(version=2):
    f = ns.Fmu(ns.native_fmus()["SteeringColumn", version])
    f.init(theta_sw_0=0.01, omega_sw_0=-0.3, omega_s_0=0.2)
    return f


def set_rates(f, rates):
    names = list(rates)
    f.fmu.setRealInputDerivatives([f.vr(n) for n in names], [1] * len(names), [rates[n] for n in names])


def test_declared_capabilities():
    md2 = read_model_description(str(ns.native_fmus()["SteeringColumn", 2]))
    md3 = read_model_description(str(ns.native_fmus()["SteeringColumn", 3]))
    assert md2.coSimulation.canInterpolateInputs and md2.coSimulation.maxOutputDerivativeOrder == 1
    assert md3.coSimulation.maxOutputDerivativeOrder == 1
    md = read_model_description(str(ns.native_fmus()["EpsEcu", 2]))
    assert md.coSimulation.canInterpolateInputs and md.coSimulation.maxOutputDerivativeOrder == 1


def test_ramp_step_is_exact_and_matches_python():
    h = 0.05  # a long step: the ramp matters
    f = column_fmu()
    s0 = f.get(STATE)
    f.set(**W0)
    set_rates(f, RATE)
    f.step(0.0, h)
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
    f = column_fmu()
    s = f.get(STATE)
    f.set(**W0)
    set_rates(f, RATE)
    f.step(0.0, h)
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
    vrs = [f.vr(n) for n in outs]
    got = np.array(f.fmu.getRealOutputDerivatives(vrs, [1] * len(vrs)) if version == 2
                   else f.fmu.getOutputDerivatives(vrs, [1] * len(vrs)))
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
        f.fmu.setRealInputDerivatives([f.vr("tau_driver")], [2], [1.0])
    assert any("derivative order 2: only order 1" in m for m in f.messages)
    g = column_fmu()
    with pytest.raises(Exception):
        g.fmu.setRealInputDerivatives([g.vr("omega_sw")], [1], [1.0])
    assert any("omega_sw (value reference" in m and "is not a Real input" in m for m in g.messages)
    t = ns.Fmu(ns.native_fmus()["LuGreTire", 2])
    t.init()
    with pytest.raises(Exception):
        t.fmu.setRealInputDerivatives([t.vr("delta")], [1], [1.0])
    assert any("canInterpolateInputs=false" in m for m in t.messages)
