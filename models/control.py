"""LQR oscillation damping and observers (spec sections 2-3)."""
import warnings
from dataclasses import dataclass

import numpy as np

from .column import ColumnParams, state_space

PAPER_WEIGHTS = (3.0, 12.0, 1.0)  # q1, q2, r
# Observer poles [A]: the paper only asks for poles faster than the controller's.
KNOWN_INPUT_POLES = (-300.0, -330.0, -360.0)       # faster than every LQR pole (-291.6, -15.0, -8.4)
EXTENDED_POLES = (-200.0, -220.0, -240.0, -260.0, -280.0)  # the spec's example gain
EXTENDED_OUTPUTS = ("omega_s", "tau_torsion")
# Decoupled observer: wheel side (torsion, omega_v, tau_v, tau_v') on the torsion sensor, motor side
# (omega_s, tau_a, tau_a') on omega_s. Slower than the LQR's fastest pole (-291.6), a noise trade-off:
# 2.5 times faster wheel poles halve the driver-torque error but raise its torsion-noise gain 9 times.
DECOUPLED_WHEEL_POLES = (-120.0, -132.0, -144.0, -156.0)
DECOUPLED_MOTOR_POLES = (-150.0, -165.0, -180.0)


def lqr_weights(q1, q2):
    """Q of the paper's cost q1 (x1 - x2)^2 + q2 x3^2."""
    return np.array([[q1, -q1, 0.0], [-q1, q1, 0.0], [0.0, 0.0, q2]])


def lqr(A, B, Q, R):
    """Continuous-time LQR gain K (u = -K x) from scipy's CARE solver."""
    from scipy.linalg import solve_continuous_are   # here, not at the top: scipy.linalg takes ~0.2 s to import
    R = np.atleast_2d(R)
    P = solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ P)


def lqr_gain(p: ColumnParams, q1=PAPER_WEIGHTS[0], q2=PAPER_WEIGHTS[1], r=PAPER_WEIGHTS[2]):
    """The paper's LQR gain K (shape (3,)) for weights q1, q2, r."""
    for name, value in (("q1", q1), ("q2", q2), ("r", r)):
        if not np.isfinite(value) or value < 0 or (name == "r" and value == 0):
            raise ValueError(f"LQR weight {name} = {value!r}: must be finite and "
                             f"{'> 0' if name == 'r' else '>= 0'}")
    A, B, _, _ = state_space(p)
    return lqr(A, B, lqr_weights(q1, q2), r).ravel()


def observability_rank(A, C, scaled=True):
    """Numerical rank of the observability matrix; columns scaled to unit norm first."""
    n = A.shape[0]
    blocks, M = [], np.atleast_2d(C)
    for _ in range(n):
        blocks.append(M)
        M = M @ A
    O = np.vstack(blocks)
    if scaled:
        norms = np.linalg.norm(O, axis=0)
        O = O / np.where(norms > 0, norms, 1.0)
    sv = np.linalg.svd(O, compute_uv=False)
    return int(np.sum(sv > sv[0] * max(O.shape) * np.finfo(float).eps * 1e3))


def output_matrix(p: ColumnParams, outputs, n_states):
    """Rows of C for named outputs: omega_v, omega_s, torsion, tau_torsion (padded to n_states)."""
    rows = {"omega_v": [1, 0, 0], "omega_s": [0, 1, 0], "torsion": [0, 0, 1], "tau_torsion": [0, 0, p.k]}
    unknown = [o for o in outputs if o not in rows]
    if unknown:
        raise ValueError(f"observer output {unknown[0]!r}: must be one of {', '.join(rows)}")
    C = np.zeros((len(outputs), n_states))
    for i, o in enumerate(outputs):
        C[i, :3] = rows[o]
    return C


def extended_matrices(p: ColumnParams):
    """(Ae, Be) of the extended state [omega_v, omega_s, torsion, tau_v, tau_a] with constant torques."""
    A, B, G, _ = state_space(p)
    Ae = np.zeros((5, 5))
    Ae[:3, :3] = A
    Ae[:3, 3:] = G
    Be = np.vstack([B, np.zeros((2, 1))])
    return Ae, Be


def place_observer(A, C, poles):
    """Observer gain L with eig(A - L C) = poles; ValueError if (A, C) is not observable."""
    rank = observability_rank(A, C)
    if rank < A.shape[0]:
        raise ValueError(f"observer outputs give observability rank {rank} < {A.shape[0]}: "
                         "the state is not observable, no gain places all poles")
    poles = np.asarray(poles, dtype=float)
    if poles.shape != (A.shape[0],) or not np.all(np.isfinite(poles)) or np.any(poles >= 0):
        raise ValueError(f"observer poles {poles.tolist()}: need {A.shape[0]} finite values < 0")
    from scipy.signal import place_poles   # here, not at the top: importing scipy.signal takes about 0.7 s
    with warnings.catch_warnings():  # YT's robustness iteration may stop early; placement is checked below
        warnings.simplefilter("ignore", UserWarning)
        L = place_poles(A.T, C.T, poles).gain_matrix.T
    placed = np.sort(np.linalg.eigvals(A - L @ C).real)
    if not np.allclose(placed, np.sort(poles), rtol=1e-6):
        raise ValueError(f"observer poles {poles.tolist()}: placement failed (got {placed.tolist()})")
    return L


def known_input_observer_gain(p: ColumnParams, poles=KNOWN_INPUT_POLES):
    """L (3x1) of x_hat' = A x_hat + B u + G w + L (y - C x_hat) with y = omega_s."""
    A, _, _, _ = state_space(p)
    return place_observer(A, output_matrix(p, ["omega_s"], 3), poles)


def extended_observer_gain(p: ColumnParams, poles=EXTENDED_POLES, outputs=EXTENDED_OUTPUTS):
    """Le (5 x len(outputs)) of the extended observer; rank 4 with omega_s alone raises."""
    Ae, _ = extended_matrices(p)
    return place_observer(Ae, output_matrix(p, list(outputs), 5), poles)


def decoupled_matrices(p: ColumnParams):
    """(Ad, Bd) of the ramp-model state [omega_v, omega_s, torsion, tau_v, tau_v', tau_a, tau_a']."""
    Ae, Be = extended_matrices(p)
    Ad = np.zeros((7, 7))
    Ad[:3, :3] = Ae[:3, :3]
    Ad[:3, 3] = Ae[:3, 3]
    Ad[:3, 5] = Ae[:3, 4]
    Ad[3, 4] = Ad[5, 6] = 1.0
    return Ad, np.vstack([Be[:3], np.zeros((4, 1))])


def decoupled_observer_gain(p: ColumnParams, wheel_poles=DECOUPLED_WHEEL_POLES, motor_poles=DECOUPLED_MOTOR_POLES):
    """Ld (7 x 2, outputs omega_s and tau_torsion) with block-decoupled error dynamics.

    Two fixed entries cancel the coupling (the torsion row takes omega_s from its sensor, the omega_s row
    the torsion torque from its sensor); the wheel chain is then placed on tau_torsion alone and the
    motor chain on omega_s alone, so each torque estimate sees one sensor's residual."""
    Ad, _ = decoupled_matrices(p)
    C = output_matrix(p, list(EXTENDED_OUTPUTS), 7)
    Ld = np.zeros((7, 2))
    Ld[2, 0] = -1.0
    Ld[1, 1] = 1.0 / p.JT
    for rows, channel, poles in (([2, 0, 3, 4], 1, wheel_poles), ([1, 5, 6], 0, motor_poles)):
        Asub = (Ad - Ld @ C)[np.ix_(rows, rows)]
        Ld[rows, channel] += place_observer(Asub, C[channel:channel + 1, rows], poles)[:, 0]
    return Ld


def feedforward_gain(p: ColumnParams, K):
    """k_ff of u = -K x - k_ff tau_v that gives omega_v/tau_v the open loop's DC gain."""
    A, B, G, _ = state_space(p)
    Acl = A - B @ np.atleast_2d(K)
    from_torque = -np.linalg.solve(Acl, G[:, :1])[0, 0]
    per_kff = np.linalg.solve(Acl, B)[0, 0]
    return float((dc_gain_omega_v(p) - from_torque) / per_kff)


@dataclass
class EcuDesign:
    """The ECU calibration (continuous time): LQR gain, observer gains, driver-torque feedforward."""
    K: np.ndarray
    L: np.ndarray
    Le: np.ndarray
    Ld: np.ndarray = None
    k_ff: float = 0.0


def design_ecu(p: ColumnParams = None, q1=PAPER_WEIGHTS[0], q2=PAPER_WEIGHTS[1], r=PAPER_WEIGHTS[2],
               observer_poles=KNOWN_INPUT_POLES, extended_poles=EXTENDED_POLES,
               wheel_poles=DECOUPLED_WHEEL_POLES, motor_poles=DECOUPLED_MOTOR_POLES):
    """Every gain for the given weights and poles (paper design by default)."""
    p = p or ColumnParams()
    K = lqr_gain(p, q1, q2, r)
    return EcuDesign(K=K, L=known_input_observer_gain(p, observer_poles),
                     Le=extended_observer_gain(p, extended_poles),
                     Ld=decoupled_observer_gain(p, wheel_poles, motor_poles), k_ff=feedforward_gain(p, K))


def frequency_response(p: ColumnParams, freqs_hz, K=None, k_ff=0.0):
    """Complex theta_v''/tau_v at freqs_hz: T (sI - (A - B K))^-1 (G1 - B k_ff) + 1/Jv (K=None: open loop;
    k_ff: the driver-torque feedforward u = -K x - k_ff tau_v, with the torque known)."""
    A, B, G, T = state_space(p)
    Acl = A - B @ np.atleast_2d(K) if K is not None else A
    out = np.empty(len(freqs_hz), dtype=complex)
    for i, f in enumerate(np.asarray(freqs_hz, dtype=float)):
        s = 2j * np.pi * f
        out[i] = (T @ np.linalg.solve(s * np.eye(3) - Acl, G[:, :1] - B * k_ff))[0, 0] + 1.0 / p.Jv
    return out


def dc_gain_omega_v(p: ColumnParams, K=None):
    """DC gain of omega_v/tau_v, open (K=None) or closed loop."""
    A, B, G, _ = state_space(p)
    Acl = A - B @ np.atleast_2d(K) if K is not None else A
    return float(-np.linalg.solve(Acl, G[:, :1])[0, 0])


def closed_loop_poles(p: ColumnParams, K):
    A, B, _, _ = state_space(p)
    return np.linalg.eigvals(A - B @ np.atleast_2d(K))


def alpha_over_tau(freqs_hz, closed_loop=False, q1=PAPER_WEIGHTS[0], q2=PAPER_WEIGHTS[1], r=PAPER_WEIGHTS[2],
                   feedforward=False):
    """The Fig. 3 curve theta_v''/tau_v (complex, with the 1/Jv direct term), open loop or with the LQR
    (feedforward: plus the assist-preserving feedforward, the torque known), default parameters."""
    p = ColumnParams()
    K = lqr_gain(p, q1, q2, r) if closed_loop else None
    return frequency_response(p, freqs_hz, K, feedforward_gain(p, K) if feedforward else 0.0)
