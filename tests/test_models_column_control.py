"""Column and control design against the numbers checked in the spec (sections 1-3)."""
import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from models import column, control
from models.column import ColumnParams
from models.tire import TireParams

P = ColumnParams()


def test_inertia_and_open_loop_eigenvalues():
    assert P.JT == pytest.approx(0.09537, abs=1e-5)
    eig = np.linalg.eigvals(column.state_space(P)[0])
    pair = eig[np.abs(eig.imag) > 0]
    real = eig[eig.imag == 0]
    assert sorted(pair.imag) == pytest.approx([-70.96, 70.96], abs=5e-3)
    assert pair.real == pytest.approx([-1.094, -1.094], abs=1e-3)
    assert real == pytest.approx([-7.304], abs=1e-3)


def test_open_loop_peak_of_alpha_over_tau():
    f = np.arange(5.0, 20.0, 0.001)
    mag = np.abs(control.frequency_response(P, f))
    i = mag.argmax()
    assert f[i] == pytest.approx(11.3, abs=0.02)
    assert 20 * np.log10(mag[i]) == pytest.approx(60.3, abs=0.05)


def test_lqr_gain_and_closed_loop_poles():
    K = control.lqr_gain(P)
    np.testing.assert_allclose(K, [-1.7149, 1.7139, -9.9991], atol=2e-4)
    poles = np.sort(control.closed_loop_poles(P, K).real)
    np.testing.assert_allclose(poles, [-291.57, -15.04, -8.39], atol=0.01)
    assert np.all(np.abs(control.closed_loop_poles(P, K).imag) < 1e-9), "all poles real: no resonance"


def test_closed_loop_removes_peak_and_keeps_high_frequency_gain():
    K = control.lqr_gain(P)
    f = np.logspace(-1, 3, 600)
    mag = np.abs(control.frequency_response(P, f, K))
    open_mag = np.abs(control.frequency_response(P, f))
    assert 20 * np.log10(open_mag.max() * P.Jv) > 25, "open loop: a resonance far above 1/Jv"
    assert 20 * np.log10(mag.max() * P.Jv) < 0.5, "closed loop: within 0.5 dB of the 1/Jv asymptote, no peak"
    assert mag[-1] == pytest.approx(1 / P.Jv, rel=2e-3)


def test_dc_gain_not_unchanged_as_measured():
    """The paper claims an unchanged low-frequency gain; this model gives +8.6 dB."""
    K = control.lqr_gain(P)
    g_open, g_closed = control.dc_gain_omega_v(P), control.dc_gain_omega_v(P, K)
    assert g_open == pytest.approx(1.140, abs=1e-3)
    assert g_closed == pytest.approx(3.078, abs=1e-3)
    assert 20 * np.log10(g_closed / g_open) == pytest.approx(8.6, abs=0.05)


def test_observability_ranks():
    A = column.state_space(P)[0]
    Ae, _ = control.extended_matrices(P)
    assert control.observability_rank(A, control.output_matrix(P, ["omega_s"], 3)) == 3
    assert control.observability_rank(Ae, control.output_matrix(P, ["omega_s"], 5)) == 4
    assert control.observability_rank(Ae, control.output_matrix(P, ["omega_s", "tau_torsion"], 5)) == 5


def test_rank_test_needs_column_scaling():
    """Unscaled, the singular values span ~1e9 and a default tolerance can misjudge the rank."""
    Ae, _ = control.extended_matrices(P)
    C = control.output_matrix(P, ["omega_s", "tau_torsion"], 5)
    O = np.vstack([C @ np.linalg.matrix_power(Ae, i) for i in range(5)])
    sv = np.linalg.svd(O, compute_uv=False)
    assert sv[0] / sv[-1] > 1e8


def test_observer_gains_place_the_poles():
    A, B, G, _ = column.state_space(P)
    L = control.known_input_observer_gain(P)
    eig = np.sort(np.linalg.eigvals(A - L @ control.output_matrix(P, ["omega_s"], 3)).real)
    np.testing.assert_allclose(eig, sorted(control.KNOWN_INPUT_POLES), rtol=1e-6)
    Ae, _ = control.extended_matrices(P)
    Le = control.extended_observer_gain(P)
    Ce = control.output_matrix(P, ["omega_s", "tau_torsion"], 5)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(Ae - Le @ Ce).real), sorted(control.EXTENDED_POLES),
                               rtol=1e-6)


def test_extended_observer_with_omega_s_alone_is_refused():
    with pytest.raises(ValueError, match="rank 4 < 5"):
        control.extended_observer_gain(P, outputs=("omega_s",))


def test_exact_step_matches_tight_solve():
    stepper = column.ColumnStepper(P)
    s0 = np.array([0.1, 0.05, 0.0, 0.2])
    s = s0.copy()
    for _ in range(50):
        s = stepper.step(s, 0.7, -3.0, 0.2, 0.002)
    sol = solve_ivp(lambda t, y: column.rhs(P, y, 0.7, -3.0, 0.2), (0, 0.1), s0, rtol=1e-12, atol=1e-14,
                    method="DOP853")
    np.testing.assert_allclose(s, sol.y[:, -1], rtol=1e-8, atol=1e-11)


def _bad_values(cls):
    for f in dataclasses.fields(cls):
        rule = f.metadata.get("rule")
        if rule is None:
            continue
        bad = [float("nan"), float("inf")]
        bad += {"positive": [0.0, -1.0], "nonnegative": [-1e-3], "any": []}[rule]
        for value in bad:
            yield pytest.param(cls, f.name, value, id=f"{cls.__name__}.{f.name}={value}")


@pytest.mark.parametrize("cls,name,value", list(_bad_values(ColumnParams)) + list(_bad_values(TireParams)))
def test_every_invalid_parameter_raises_naming_the_field(cls, name, value):
    with pytest.raises(ValueError, match=rf"{cls.__name__}\.{name} = .*must be"):
        cls(**{name: value})


def test_invalid_mode_and_patch_geometry_raise():
    with pytest.raises(ValueError, match="kappa_nu_mode = 'fast': must be one of consistent, paper"):
        TireParams(kappa_nu_mode="fast")
    with pytest.raises(ValueError, match="zeta_L, zeta_R"):
        TireParams(zeta_R=0.2)


def test_invalid_lqr_weight_and_poles_raise():
    with pytest.raises(ValueError, match="LQR weight r = 0"):
        control.lqr_gain(P, r=0)
    with pytest.raises(ValueError, match="observer poles"):
        control.known_input_observer_gain(P, poles=(-1.0, 2.0, -3.0))
