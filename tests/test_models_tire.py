"""LuGre tire against the spec's checked numbers (section 4)."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from models.tire import KMH, TireModel, TireParams

TIRE = TireModel(TireParams())


def test_load_distribution_is_derived_not_misprinted():
    assert TIRE.Fn == pytest.approx(249.375, abs=1e-9)
    assert TIRE.G == pytest.approx(16.833, abs=1e-3)
    alpha1, alpha2, beta2 = TIRE.load.alpha_beta()
    assert alpha1 == pytest.approx(633333.33, rel=1e-6)  # the printed 63000 lost a digit
    assert alpha2 == pytest.approx(-55072.5, rel=1e-5)   # printed -55000
    assert beta2 == pytest.approx(8260.87, rel=1e-5)     # printed 8260


def test_consistent_kappa_nu_small_slip_limits():
    C0 = 1e-9
    kappa, nu = TIRE.kappa_nu(C0, 5.0)
    assert kappa == pytest.approx(TIRE.Fn / TIRE.G, rel=1e-6)
    assert nu == pytest.approx(2 * TIRE.G / TIRE.load.H, rel=1e-6)


def test_weighted_integrals_agree_across_the_two_formulas():
    from scipy.integrate import quad
    p = TIRE.p
    f = lambda z: np.interp(z, [0, p.zeta_L, p.zeta_R, p.L], [0, p.F_max, p.F_max, 0])
    for Z in (1e-3, 0.05, 2 * p.L * 0.999, 2 * p.L * 1.001, 3.0):
        I0, I1, _, _ = TIRE.load.weighted(Z)
        q0 = quad(lambda z: f(z) * math.exp(-z / Z), 0, p.L, points=[p.zeta_L, p.zeta_R], epsabs=1e-13)[0]
        q1 = quad(lambda z: z * f(z) * math.exp(-z / Z), 0, p.L, points=[p.zeta_L, p.zeta_R], epsabs=1e-13)[0]
        assert I0 == pytest.approx(q0, rel=1e-9)
        assert I1 == pytest.approx(q1, rel=1e-9)


def _sticking_plateau(v, tire=TIRE):
    """|M_st| after slowly turning the wheel at speed v (past breakaway, phi_dot << phi_dot_s)."""
    z = np.zeros(3)
    for _ in range(3000):
        z = tire.step(z, 0.0, 0.2, v, 1e-3)  # 0.2 rad/s for 3 s, well past breakaway
    return abs(tire.outputs(z, 0.0, 0.2, v)["M_st"])


def test_sticking_saturates_at_L_Fn_mu_sz_at_standstill():
    assert _sticking_plateau(0.0) == pytest.approx(34.0, abs=0.1)


def test_sticking_falls_with_speed_as_in_the_spec():
    expected = {0.5: 32.0, 5: 21.0, 10: 12.5, 15: 7.6, 20: 4.6, 25: 2.8, 30: 1.7}
    measured = [_sticking_plateau(kmh * KMH) for kmh in expected]
    for m, e in zip(measured, expected.values()):
        assert m == pytest.approx(e, rel=0.05)
    assert all(a > b for a, b in zip(measured, measured[1:]))


def test_breakaway_about_36_degrees_at_the_steering_wheel():
    """At standstill, |M_st| reaches 1 - 1/e of its saturation after about 36 deg at the steering wheel."""
    from models.column import ColumnParams
    rate, h = 0.02, 1e-3  # road-wheel rad/s, slow: g_z stays at mu_sz
    z, angle, saturation = np.zeros(3), 0.0, TIRE.p.L * TIRE.Fn * TIRE.p.mu_sz
    while abs(TIRE.outputs(z, angle, rate, 0.0)["M_st"]) < (1 - math.exp(-1)) * saturation:
        z = TIRE.step(z, angle, rate, 0.0, h)
        angle += rate * h
    assert math.degrees(angle * ColumnParams().N1) == pytest.approx(36, abs=1.0)


def _steady_m_sa(beta_deg, v, tire=TIRE):
    p = tire.p
    delta = -math.radians(beta_deg) / (p.k_beta * v / p.v_ref)
    return tire.outputs(tire.steady_state(delta, v), delta, 0.0, v)["M_sa"]


def test_consistent_mode_aligning_torque_peaks_near_0p17_degrees():
    betas = np.arange(0.01, 1.0, 0.002)
    m = np.array([_steady_m_sa(b, 30 * KMH) for b in betas])
    i = int(np.argmax(m))
    assert 0 < i < len(betas) - 1, "an interior peak"
    assert m[i] == pytest.approx(1.6, abs=0.05)
    assert betas[i] == pytest.approx(0.17, abs=0.02)


def test_aligning_torque_restores_the_wheel():
    """delta > 0 must give tau_load < 0 (beta = -k_beta (|v|/v_ref) delta)."""
    delta, v = 0.01, 20 * KMH
    z = TIRE.steady_state(delta, v)
    assert TIRE.outputs(z, delta, 0.0, v)["M_sa"] < 0


def test_paper_mode_zhat_unstable_below_0p0107_degrees_without_guard():
    paper = TireModel(TireParams(kappa_nu_mode="paper"))
    for v in (1.0, 5.0, 8.0):
        assert paper.zhat_decay_rate(math.radians(0.0100), v, guard=False) < 0
        assert paper.zhat_decay_rate(math.radians(0.0115), v, guard=False) > 0
        assert paper.zhat_decay_rate(math.radians(0.0), v, guard=True) == paper.p.min_decay_rate
    # the consistent mode never goes unstable
    assert TIRE.zhat_decay_rate(0.0, 5.0, guard=False) > 0


def _smooth_inputs(t):
    delta = 0.03 * math.sin(2 * math.pi * 0.5 * t)
    return delta, 0.03 * 2 * math.pi * 0.5 * math.cos(2 * math.pi * 0.5 * t)


def _tire_run(h, v, t_end=2.0, tire=TIRE):
    n = int(round(t_end / h))
    z = np.zeros(3)
    out = []
    for i in range(n):
        d, dd = _smooth_inputs(i * h)
        z = tire.step(z, d, dd, v, h)
        d1, dd1 = _smooth_inputs((i + 1) * h)
        out.append(tire.outputs(z, d1, dd1, v)["tau_load"])
    return np.array(out)


def _tire_reference(h, v, t_end=2.0, tire=TIRE):
    def rhs(t, z):
        return tire.derivatives(z, *_smooth_inputs(t), v)
    t = np.arange(1, int(round(t_end / h)) + 1) * h
    sol = solve_ivp(rhs, (0, t_end), np.zeros(3), method="Radau", rtol=1e-10, atol=1e-13, t_eval=t)
    return np.array([tire.outputs(sol.y[:, i], *_smooth_inputs(t[i]), v)["tau_load"] for i in range(len(t))])


@pytest.mark.parametrize("h", [1e-3, 1e-2])
@pytest.mark.parametrize("kmh", [0.0, 5.0, 30.0])
def test_tire_step_stable_and_accurate(h, kmh):
    v = kmh * KMH
    got = _tire_run(h, v)
    ref = _tire_reference(h, v)
    assert np.all(np.isfinite(got))
    rel_rms = np.sqrt(np.mean((got - ref) ** 2)) / np.sqrt(np.mean(ref ** 2))
    # held inputs make the error first order in h: 1 ms within 0.3 %, 10 ms within 3 %
    assert rel_rms < 3 * h, f"relative RMS error {rel_rms:.2e} at h={h}, {kmh} km/h"


def test_standstill_has_only_sticking_and_no_nan():
    z = TIRE.step(np.zeros(3), 0.2, 0.5, 0.0, 1e-3)
    out = TIRE.outputs(z, 0.2, 0.5, 0.0)
    assert out["M_sa"] == 0.0 and out["beta"] == 0.0
    assert math.isfinite(out["M_st"]) and out["M_st"] < 0
