"""Model Exchange of the native FMUs: fmpy's CVode against the exact Co-Simulation steps, and the
derivatives against the Python model functions.

Tolerances: the derivatives equal models/ to 1e-12 (relative to their magnitude). CVode runs at
relative tolerance 1e-10 (absolute: 1e-10 x nominal); its results agree with the exact Co-Simulation
(inputs constant, so the CS steps are exact) to 1e-6 of each signal's peak; measured 5e-10 (ECU) to 1.2e-7
(column ringing over 1 s); the ECU's observer modes against their closed form: 4e-9 and 6e-8.
"""
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu
from scipy.linalg import expm

sys.path.insert(0, str(Path(__file__).parent / "native"))
import native_support as ns  # noqa: E402
from models import column, control, ecu  # noqa: E402
from models.column import ColumnParams  # noqa: E402
from models.tire import TireModel, TireParams  # noqa: E402

END_OF_STEP = ecu.SAMPLING.index("end_of_step") + 1   # the ECU's sampling item these tests drive it in

CVODE_RTOL = 1e-10
RTOL = 1e-6
H = 1e-3


def me_run(path, stop, outputs, start_values):
    r = simulate_fmu(str(path), fmi_type="ModelExchange", solver="CVode", relative_tolerance=CVODE_RTOL,
                     stop_time=stop, output_interval=H, start_values=start_values, output=outputs)
    return np.array([r[n] for n in outputs]).T


def cs_run(path, stop, outputs, params, inputs):
    return ns.run_cs(path, lambda t: inputs, outputs, n=int(round(stop / H)), h=H, params=params)


@pytest.mark.parametrize("version", ns.VERSIONS)
def test_column_free_ringing_me_equals_cs(version):
    """Release from a twisted torsion bar, no inputs: the ~11 Hz ringing of the spec, section 1."""
    path = ns.native_fmus()["SteeringColumn", version]
    outs = ["theta_sw", "omega_sw", "alpha_sw", "omega_s", "tau_torsion"]
    params = {"theta_sw_0": 0.05}
    me = me_run(path, 1.0, outs, params)
    cs = cs_run(path, 1.0, outs, params, {})
    assert me.shape == cs.shape
    assert np.max(np.abs(cs[:, 1])) > 0.5  # it rings
    err = ns.rel_err(me, cs)
    assert err.max() < RTOL, err
    # zero crossings of omega_sw: about 11.1 Hz
    s = np.sign(cs[:, 1])
    crossings = np.count_nonzero(s[1:] != s[:-1])
    assert 20 <= crossings <= 24


@pytest.mark.parametrize("version", ns.VERSIONS)
@pytest.mark.parametrize("delta_dot", [0.0, 0.02])
@pytest.mark.parametrize("speed", [5 / 3.6, 30 / 3.6])
def test_tire_constant_inputs_me_equals_cs(version, delta_dot, speed):
    path = ns.native_fmus()["LuGreTire", version]
    outs = ns.outputs_of("LuGreTire")
    inputs = {"delta": 0.01, "delta_dot": delta_dot, "v": speed}
    me = me_run(path, 0.3, outs, inputs)
    cs = cs_run(path, 0.3, outs, {}, inputs)
    assert np.max(np.abs(cs[:, 1])) > 0.1  # an aligning torque builds up
    assert ns.rel_err(me, cs).max() < RTOL


ECU_INPUTS = {"omega_s_meas": 0.3, "tau_torsion_meas": 0.8, "omega_sw_meas": 0.35, "torsion_meas": 0.008,
              "tau_driver_known": 0.8, "tau_load_known": -1.5}


@pytest.mark.parametrize("version", ns.VERSIONS)
@pytest.mark.parametrize("mode", [1, 2], ids=["off", "state_feedback"])
def test_ecu_me_equals_cs_when_the_command_is_constant(version, mode):
    """With constant sensors and a command that does not depend on the estimate, the CS step (command held,
    sensors interpolated) is exact, so ME and CS must agree."""
    path = ns.native_fmus()["EpsEcu", version]
    outs = ns.outputs_of("EpsEcu")
    me = me_run(path, 0.2, outs, {**ECU_INPUTS, "mode": mode})
    cs = cs_run(path, 0.2, outs, {**ECU_INPUTS, "mode": mode, "sampling": END_OF_STEP}, ECU_INPUTS)
    assert np.max(np.abs(cs[:, 4])) > 0.5  # the extended observer estimates the driver torque
    assert ns.rel_err(me, cs).max() < RTOL


def _ecu_exact(mode, t):
    """Closed form of the continuous observers with u = -K x_hat and constant inputs (modes 3 and 4)."""
    p = ColumnParams()
    d = control.design_ecu(p)
    A, B, G, _ = column.state_space(p)
    Ae, Be = control.extended_matrices(p)
    C1 = control.output_matrix(p, ["omega_s"], 3)
    Ce = control.output_matrix(p, list(control.EXTENDED_OUTPUTS), 5)
    K = d.K[None, :]
    i = ECU_INPUTS
    w, y1, y = np.array([i["tau_driver_known"], i["tau_load_known"]]), i["omega_s_meas"], \
        np.array([i["omega_s_meas"], i["tau_torsion_meas"]])
    M = np.zeros((9, 9))  # z = [x3, xe, 1]
    c = np.zeros(9)
    M[:3, :3] = A - d.L @ C1
    M[3:8, 3:8] = Ae - d.Le @ Ce
    c[:3] = G @ w + d.L[:, 0] * y1
    c[3:8] = d.Le @ y
    rows = slice(0, 3) if mode == 3 else slice(3, 6)  # the estimate the command uses
    M[:3, rows] -= B @ K
    M[3:8, rows] -= np.vstack([B, np.zeros((2, 1))]) @ K
    M[:8, 8] = c[:8]
    z = np.array([expm(M * tk)[:, 8] for tk in t])
    xhat = z[:, rows]
    u = -xhat @ d.K
    tau = np.column_stack([np.full_like(t, w[0]), np.full_like(t, w[1])]) if mode == 3 else z[:, 6:8]
    return np.column_stack([u, xhat, tau])


@pytest.mark.parametrize("version", ns.VERSIONS)
@pytest.mark.parametrize("mode", [3, 4], ids=["observer_known_inputs", "extended_observer"])
def test_ecu_me_equals_the_continuous_closed_form(version, mode):
    path = ns.native_fmus()["EpsEcu", version]
    outs = ns.outputs_of("EpsEcu")
    me = me_run(path, 0.2, outs, {**ECU_INPUTS, "mode": mode})
    exact = _ecu_exact(mode, np.arange(me.shape[0]) * H)
    assert np.max(np.abs(exact[:, 0])) > 0.1
    assert ns.rel_err(me, exact).max() < RTOL


def _me_instance(block, version):
    f = ns.Fmu(ns.native_fmus()[block, version], interface="ModelExchange")
    f.init()
    if version == 2:
        f.fmu.newDiscreteStates()
    else:
        f.fmu.updateDiscreteStates()
    f.fmu.enterContinuousTimeMode()
    return f


def _derivatives(f, x, n):
    from ctypes import c_double
    xs = (c_double * n)(*x)
    dx = (c_double * n)()
    f.fmu.setContinuousStates(xs, n)
    (f.fmu.getDerivatives if f.version == 2 else f.fmu.getContinuousStateDerivatives)(dx, n)
    return np.array(dx)


@pytest.mark.parametrize("version", ns.VERSIONS)
def test_column_derivatives_equal_models(version):
    rng = np.random.default_rng(1)
    p = ColumnParams()
    f = _me_instance("SteeringColumn", version)
    for _ in range(20):
        s = rng.normal(size=4)
        tv, ta, u = rng.normal(size=3) * 2
        f.set(tau_driver=tv, tau_load=ta, tau_motor=u)
        ref = column.rhs(p, s, tv, ta, u)
        assert np.allclose(_derivatives(f, s, 4), ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref)))
    f.free()


@pytest.mark.parametrize("version", ns.VERSIONS)
@pytest.mark.parametrize("mode", [1, 2], ids=["consistent", "paper"])
def test_tire_derivatives_equal_models(version, mode):
    rng = np.random.default_rng(2)
    model = TireModel(TireParams(kappa_nu_mode=("consistent", "paper")[mode - 1]))
    f = ns.Fmu(ns.native_fmus()["LuGreTire", version], interface="ModelExchange")
    f.init(kappa_nu_mode=mode)
    (f.fmu.newDiscreteStates if version == 2 else f.fmu.updateDiscreteStates)()
    f.fmu.enterContinuousTimeMode()
    for _ in range(30):
        z = rng.normal(size=3) * np.array([1e-4, 1e-4, 1e-2])
        delta, delta_dot, v = rng.normal() * 0.05, rng.normal() * 0.1, abs(rng.normal()) * 8
        f.set(delta=delta, delta_dot=delta_dot, v=v)
        ref = model.derivatives(z, delta, delta_dot, v)
        got = _derivatives(f, z, 3)
        assert np.allclose(got, ref, rtol=1e-12, atol=1e-15), (got, ref)
        assert np.allclose(f.get(["tau_load", "M_sa", "M_st", "beta"]),
                           list(model.outputs(z, delta, delta_dot, v).values()), rtol=1e-12, atol=1e-12)
    f.free()


@pytest.mark.parametrize("version", ns.VERSIONS)
def test_me_state_variables_and_nominals(version):
    f = _me_instance("LuGreTire", version)
    from ctypes import c_double
    nom = (c_double * 3)()
    f.fmu.getNominalsOfContinuousStates(nom, 3)
    assert list(nom) == [1e-5, 1e-5, 1e-2]
    _derivatives(f, [1e-5, 2e-5, 3e-3], 3)
    assert list(f.get(["zbar_y", "zhat_y", "z_z"])) == [1e-5, 2e-5, 3e-3]
    f.free()


def test_fmi3_cs_event_mode_gives_the_same_result():
    path = ns.native_fmus()["SteeringColumn", 3]
    kw = dict(stop_time=0.5, output_interval=H, start_values={"theta_sw_0": 0.05}, output=["omega_sw"])
    a = simulate_fmu(str(path), fmi_type="CoSimulation", **kw)
    b = simulate_fmu(str(path), fmi_type="CoSimulation", use_event_mode=True, **kw)
    assert np.max(np.abs(a["omega_sw"])) > 0.5 and np.array_equal(a["omega_sw"], b["omega_sw"])
