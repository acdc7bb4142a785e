"""Steering column, paper eqs. (1)-(2) (spec section 1).

Simulation state s = [theta_v, theta_s, omega_v, omega_s] (absolute angles kept);
paper state x = [omega_v, omega_s, theta_v - theta_s]. Inputs w_all = [tau_v, tau_a, u].
"""
from dataclasses import dataclass

import numpy as np

from .params import param, validate
from .polynomial import POLY_DEGREE


@dataclass(frozen=True)
class ColumnParams:
    """Table I of the paper (units corrected as in the spec)."""
    Jv: float = param(0.025, "kg.m2", "Steering-wheel inertia", "positive")
    Jm: float = param(0.00033, "kg.m2", "Motor inertia", "positive")
    Jc: float = param(0.0, "kg.m2", "Steering-column inertia (neglected in the paper)", "nonnegative")
    Jw: float = param(0.0, "kg.m2", "Aggregated wheel and rack inertia (neglected in the paper)", "nonnegative")
    k: float = param(100.0, "N.m/rad", "Torsion-bar stiffness", "positive")
    N1: float = param(13.67, "1", "Steering ratio, road wheel to column", "positive")
    N2: float = param(17.0, "1", "Motor-to-column gear ratio", "positive")
    Bv: float = param(0.01, "N.m.s/rad", "Steering-wheel damping", "nonnegative")
    Bm: float = param(0.003, "N.m.s/rad", "Motor-axis damping", "nonnegative")

    def __post_init__(self):
        validate(self)

    @property
    def JT(self):
        """Total inertia seen on the column side, Jc + N2^2 Jm + Jw/N1^2."""
        return self.Jc + self.N2 ** 2 * self.Jm + self.Jw / self.N1 ** 2


def state_space(p: ColumnParams):
    """Paper matrices (A, B, G, T): x' = A x + B u + G [tau_v, tau_a], alpha_v = T x + tau_v/Jv."""
    JT = p.JT
    A = np.array([[-p.Bv / p.Jv, 0.0, -p.k / p.Jv],
                  [0.0, -p.N2 ** 2 * p.Bm / JT, p.k / JT],
                  [1.0, -1.0, 0.0]])
    B = np.array([[0.0], [p.N2 / JT], [0.0]])
    G = np.array([[1.0 / p.Jv, 0.0], [0.0, 1.0 / (p.N1 * JT)], [0.0, 0.0]])
    T = A[0:1, :].copy()
    return A, B, G, T


def absolute_matrices(p: ColumnParams):
    """(Ac, Bc): s' = Ac s + Bc [tau_v, tau_a, u] for s = [theta_v, theta_s, omega_v, omega_s]."""
    JT = p.JT
    Ac = np.array([[0.0, 0.0, 1.0, 0.0],
                   [0.0, 0.0, 0.0, 1.0],
                   [-p.k / p.Jv, p.k / p.Jv, -p.Bv / p.Jv, 0.0],
                   [p.k / JT, -p.k / JT, 0.0, -p.N2 ** 2 * p.Bm / JT]])
    Bc = np.array([[0.0, 0.0, 0.0],
                   [0.0, 0.0, 0.0],
                   [1.0 / p.Jv, 0.0, 0.0],
                   [0.0, 1.0 / (p.N1 * JT), p.N2 / JT]])
    return Ac, Bc


def rhs(p: ColumnParams, s, tau_v, tau_a, u):
    """Time derivative of s = [theta_v, theta_s, omega_v, omega_s]."""
    theta_v, theta_s, omega_v, omega_s = s
    twist = theta_v - theta_s
    alpha_v = (tau_v - p.k * twist - p.Bv * omega_v) / p.Jv
    alpha_s = (p.k * twist - p.N2 ** 2 * p.Bm * omega_s + tau_a / p.N1 + p.N2 * u) / p.JT
    return np.array([omega_v, omega_s, alpha_v, alpha_s])


def paper_state(s):
    """x = [omega_v, omega_s, theta_v - theta_s] from s (works on arrays of shape (4, ...))."""
    s = np.asarray(s)
    return np.array([s[2], s[3], s[0] - s[1]])


def zoh_discretize(A, B, h):
    """Exact discretization (Phi, Gamma) of x' = A x + B w with w held over [0, h]."""
    from scipy.linalg import expm   # here, not at the top: scipy.linalg takes ~0.2 s to import
    n, m = A.shape[0], B.shape[1]
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = expm(M * h)
    return E[:n, :n].copy(), E[:n, n:].copy()


def foh_discretize(A, B0, B1, h):
    """Exact step (Phi, Gamma0, Gamma1) of x' = A x + B0 v + B1 (v1 + s tau) over tau in [0, h]:
    x(h) = Phi x(0) + Gamma0 v + Gamma1 s, for v held and a ramp of slope s on the B1 inputs
    (v must contain v1: B0 includes B1's columns at the start value)."""
    from scipy.linalg import expm
    n, m, q = A.shape[0], B0.shape[1], B1.shape[1]
    M = np.zeros((n + m + 2 * q, n + m + 2 * q))
    M[:n, :n] = A
    M[:n, n:n + m] = B0
    M[:n, n + m:n + m + q] = B1
    M[n + m:n + m + q, n + m + q:] = np.eye(q)
    E = expm(M * h)
    return E[:n, :n].copy(), E[:n, n:n + m].copy(), E[:n, n + m + q:].copy()


def poly_discretize(A, B, h, degree):
    """Exact step (Phi, [Gamma_0, ..., Gamma_degree]) of x' = A x + B w(t) for the polynomial input
    w(t) = sum_k c_k t^k / k!, t in [0, h]: x(h) = Phi x(0) + sum_k Gamma_k c_k (c_k: the k-th derivative of w
    at t = 0). The matrix exponential of x augmented with a chain of degree + 1 integrators per input."""
    from scipy.linalg import expm
    n, m = B.shape
    N = n + (degree + 1) * m
    M = np.zeros((N, N))
    M[:n, :n] = A
    M[:n, n:n + m] = B
    for k in range(degree):
        M[n + k * m:n + (k + 1) * m, n + (k + 1) * m:n + (k + 2) * m] = np.eye(m)
    E = expm(M * h)
    return E[:n, :n].copy(), [E[:n, n + k * m:n + (k + 1) * m].copy() for k in range(degree + 1)]


class ColumnStepper:
    """Exact (matrix-exponential) column step for inputs held, linear or polynomial over the step; caches per h."""

    def __init__(self, p: ColumnParams):
        self.p = p
        self.Ac, self.Bc = absolute_matrices(p)
        self._h = self._h_ramp = self._h_poly = None

    def step(self, s, tau_v, tau_a, u, h, slopes=None, derivatives=None):
        """s after h with the inputs w = [tau_v, tau_a, u] held at their values at the step's start, or:

        - slopes (d/dt of each input), not all zero: each input w_i + slopes_i t for t in [0, h] (exact
          first-order-hold step);
        - derivatives: the inputs' derivatives by order, [d1, d2] or [d1, d2, d3] (each of length 3): each input
          the polynomial w_i + sum_k d_k,i t^k / k!, stepped exactly (``poly_discretize`` of degree
          ``POLY_DEGREE``); derivatives = [d1] is slopes = d1."""
        w = np.array([tau_v, tau_a, u])
        if derivatives is not None and len(derivatives) > 1:
            if h != self._h_poly:
                self._poly = poly_discretize(self.Ac, self.Bc, h, POLY_DEGREE)
                self._h_poly = h
            Phi, Gammas = self._poly
            s1 = Phi @ s + Gammas[0] @ w
            for Gamma, d in zip(Gammas[1:], derivatives):
                s1 = s1 + Gamma @ np.asarray(d, float)
            return s1
        if derivatives is not None:
            slopes = derivatives[0]
        if slopes is None or not np.any(slopes):
            if h != self._h:
                self._Phi, self._Gamma = zoh_discretize(self.Ac, self.Bc, h)
                self._h = h
            return self._Phi @ s + self._Gamma @ w
        if h != self._h_ramp:
            self._ramp = foh_discretize(self.Ac, self.Bc, self.Bc, h)
            self._h_ramp = h
        Phi, Gamma0, Gamma1 = self._ramp
        return Phi @ s + Gamma0 @ w + Gamma1 @ np.asarray(slopes, float)

    def outputs(self, s, tau_v):
        return outputs(self.p, s, tau_v)


def outputs(p: ColumnParams, s, tau_v):
    """Every column output of the port contract as a dict, from the state s and the present tau_v."""
    theta_v, theta_s, omega_v, omega_s = s
    twist = theta_v - theta_s
    return {
        "theta_sw": theta_v, "omega_sw": omega_v,
        "alpha_sw": (tau_v - p.k * twist - p.Bv * omega_v) / p.Jv,
        "theta_s": theta_s, "omega_s": omega_s, "torsion": twist,
        "tau_torsion": p.k * twist, "delta": theta_s / p.N1, "delta_dot": omega_s / p.N1,
    }


def output_derivatives(p: ColumnParams, s, tau_v, tau_a, u, tau_v_rate=0.0):
    """d/dt of every column output (same keys as ``outputs``) at state s with the present inputs; the
    feedthrough of tau_v into alpha_sw takes tau_v_rate, the driver torque's derivative. The outputs are
    linear in (s, tau_v), so their derivatives are the outputs of (ds/dt, tau_v_rate)."""
    return outputs(p, rhs(p, s, tau_v, tau_a, u), tau_v_rate)
