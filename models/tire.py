"""Modified LuGre tire/road torque (spec section 4, paper eqs. (9)-(23)).

Tire state z = [zbar_y, zhat_y, z_z]. Inputs: road-wheel angle delta, its rate delta_dot, vehicle
speed v. With the inputs frozen over a step every state equation is linear in its own state, so
``TireModel.step`` integrates them exactly: unconditionally stable at any step size and speed.
"""
import math
from dataclasses import dataclass

import numpy as np

from .params import param, validate
from .polynomial import taylor_at

KMH = 1.0 / 3.6
RATE_DT = 1e-7  # s, half-width of the central difference of the output derivatives
KAPPA_NU_MODES = ("consistent", "paper")


@dataclass(frozen=True)
class TireParams:
    """Table II of the paper plus the spec's assumptions [A]."""
    r: float = param(0.38, "m", "Wheel radius", "positive")
    mu_kx: float = param(0.75, "1", "Kinetic friction coefficient, x", "positive")
    mu_ky: float = param(0.75, "1", "Kinetic friction coefficient, y", "positive")
    mu_kz: float = param(0.76, "1", "Kinetic friction coefficient, z (sticking)", "positive")
    mu_sx: float = param(1.35, "1", "Static friction coefficient, x", "positive")
    mu_sy: float = param(1.40, "1", "Static friction coefficient, y", "positive")
    mu_sz: float = param(0.91, "1", "Static friction coefficient, z (sticking)", "positive")
    vs: float = param(3.96, "m/s", "Stribeck relative velocity", "positive")
    phidot_s: float = param(74.0, "rad/s", "Stribeck velocity of the sticking model", "positive")
    gamma: float = param(1.0, "1", "Stribeck exponent", "positive")
    sigma0y: float = param(6000.0, "1/m", "Normalized rubber stiffness, y", "positive")
    sigma1y: float = param(0.3568, "s/m", "Normalized rubber damping, y", "nonnegative")
    sigma2y: float = param(0.0001, "s/m", "Normalized viscous relative damping, y", "nonnegative")
    L: float = param(0.15, "m", "Contact patch length", "positive")
    zeta_L: float = param(0.003, "m", "End of the rising edge of the load distribution", "positive")
    zeta_R: float = param(0.1155, "m", "Start of the falling edge of the load distribution", "positive")
    F_max: float = param(1900.0, "N/m", "Maximum of the normal load distribution", "positive")
    sigma0z: float = param(20.0, "1/rad", "Sticking stiffness", "positive")
    sigma1z: float = param(0.0023, "s/rad", "Sticking damping", "nonnegative")
    sigma2z: float = param(0.0001, "s/rad", "Sticking viscous damping", "nonnegative")
    kappa_paper: float = param(11.9, "1/m", "Printed kappa_ss (paper mode only)")
    nu_paper: float = param(-0.8, "1/m", "Printed nu_ss (paper mode only)")
    k_beta: float = param(0.05, "1", "Slip-angle gain of beta = -k_beta (|v|/v_ref) delta [assumption]",
                          "nonnegative", assumption=True)
    v_ref: float = param(30 * KMH, "m/s", "Reference speed of the slip-angle law [assumption]",
                         "positive", assumption=True)
    v_k: float = param(10 * KMH, "m/s", "Speed scale of the sticking weight exp(-|v|/v_k) [assumption]",
                       "positive", assumption=True)
    min_decay_rate: float = param(1.0, "1/s", "Floor on the zhat_y decay rate (guard for paper mode) "
                                  "[assumption]", "positive", assumption=True)
    kappa_nu_mode: str = "consistent"

    def __post_init__(self):
        validate(self)
        if self.kappa_nu_mode not in KAPPA_NU_MODES:
            raise ValueError(f"TireParams.kappa_nu_mode = {self.kappa_nu_mode!r}: must be one of "
                             f"{', '.join(KAPPA_NU_MODES)}")
        if not 0 < self.zeta_L < self.zeta_R < self.L:
            raise ValueError(f"TireParams.zeta_L, zeta_R = {self.zeta_L}, {self.zeta_R}: "
                             f"must satisfy 0 < zeta_L < zeta_R < L = {self.L}")


class LoadDistribution:
    """Trapezoid normal load f_n(zeta) on [0, L] and its moments M_n = int zeta^n f_n."""

    def __init__(self, p: TireParams):
        self.pieces = []  # (a, b, c0, c1): f = c0 + c1 zeta on [a, b]
        rise = p.F_max / p.zeta_L
        fall = p.F_max / (p.L - p.zeta_R)
        self.pieces.append((0.0, p.zeta_L, 0.0, rise))
        self.pieces.append((p.zeta_L, p.zeta_R, p.F_max, 0.0))
        self.pieces.append((p.zeta_R, p.L, fall * p.L, -fall))
        self.moments = [self.moment(n) for n in range(18)]
        self.Fn, self.G, self.H = self.moments[0], self.moments[1], self.moments[2]

    def moment(self, n):
        total = 0.0
        for a, b, c0, c1 in self.pieces:
            total += c0 * (b ** (n + 1) - a ** (n + 1)) / (n + 1) + c1 * (b ** (n + 2) - a ** (n + 2)) / (n + 2)
        return total

    def alpha_beta(self):
        """The paper's alpha1, alpha2 (slopes, N/m^2) and beta2 (N/m) of f_n, derived."""
        rise = self.pieces[0][3]
        return rise, self.pieces[2][3], self.pieces[2][2]

    def weighted(self, Z):
        """(I0, I1, Z*D0, Z*D1) with I_n = int zeta^n f e^(-zeta/Z), D_n = M_n - I_n.

        Closed form on each linear piece when Z is small, a moment series when Z >= 2L (no cancellation).
        """
        L = self.pieces[-1][1]
        if Z >= 2 * L:
            eps = 1.0 / Z
            zd0 = zd1 = 0.0
            term = 1.0  # (-1)^(k+1) eps^(k-1) / k!
            for k in range(1, 16):
                zd0 += term * self.moments[k]
                zd1 += term * self.moments[k + 1]
                term *= -eps / (k + 1)
            return self.Fn - zd0 * eps, self.G - zd1 * eps, zd0, zd1
        I0 = I1 = 0.0
        for a, b, c0, c1 in self.pieces:
            Ea, Eb = math.exp(-a / Z), math.exp(-b / Z)
            F0 = Z * (Ea - Eb)
            F1 = Z * (Ea * (a + Z) - Eb * (b + Z))
            F2 = Z * (Ea * (a * a + 2 * Z * a + 2 * Z * Z) - Eb * (b * b + 2 * Z * b + 2 * Z * Z))
            I0 += c0 * F0 + c1 * F1
            I1 += c0 * F1 + c1 * F2
        return I0, I1, Z * (self.Fn - I0), Z * (self.G - I1)


class TireModel:
    """The lumped LuGre tire with the sticking torque; see module docstring."""

    N_STATES = 3

    def __init__(self, p: TireParams):
        self.p = p
        self.load = LoadDistribution(p)
        self.Fn, self.G = self.load.Fn, self.load.G
        self.GFL = self.G / (self.Fn * p.L)  # G/(Fn L), dimensionless
        self._memo_key, self._memo = None, None

    # --- algebraic pieces -------------------------------------------------------------
    def slip_angle(self, delta, v):
        p = self.p
        return -p.k_beta * (abs(v) / p.v_ref) * delta

    def relative_velocity(self, beta, v):
        """(v_rx, v_ry) for free rolling, omega r = v."""
        return v - v * math.cos(beta), -v * math.sin(beta)

    def g(self, vrx, vry):
        """Stribeck function g(v_r); its limit mu_sy at v_r = 0."""
        p = self.p
        n = math.hypot(vrx, vry)
        if n == 0.0:
            return p.mu_sy
        gk = math.hypot(p.mu_kx ** 2 * vrx, p.mu_ky ** 2 * vry) / math.hypot(p.mu_kx * vrx, p.mu_ky * vry)
        gs = math.hypot(p.mu_sx ** 2 * vrx, p.mu_sy ** 2 * vry) / math.hypot(p.mu_sx * vrx, p.mu_sy * vry)
        return gk + (gs - gk) * math.exp(-(n / p.vs) ** p.gamma)

    def C0y(self, vrx, vry):
        """C0y = lambda sigma0y / mu_ky^2 with lambda = ||Mk^2 v_r|| / g; 0 at v_r = 0."""
        p = self.p
        num = math.hypot(p.mu_kx ** 2 * vrx, p.mu_ky ** 2 * vry)
        if num == 0.0:
            return 0.0
        return num / self.g(vrx, vry) * p.sigma0y / p.mu_ky ** 2

    def kappa_nu(self, C0y, w):
        """(kappa, nu) in 1/m for decay rate C0y and |omega r| = w."""
        p = self.p
        if p.kappa_nu_mode == "paper":
            return p.kappa_paper, p.nu_paper
        if w == 0.0:  # the kappa/nu terms are multiplied by |omega r| = 0
            return self.Fn / self.G, 2 * self.G / self.load.H
        Z = w / C0y if C0y > 0 else math.inf
        if math.isinf(Z):
            return self.Fn / self.G, 2 * self.G / self.load.H
        I0, I1, zd0, zd1 = self.load.weighted(Z)
        return I0 / zd0, I1 / zd1 + zd0 / zd1

    def g_z(self, phidot):
        p = self.p
        return p.mu_kz + (p.mu_sz - p.mu_kz) * math.exp(-(phidot / p.phidot_s) ** 2)

    def coefficients(self, delta, delta_dot, v):
        """Frozen-input linear coefficients: z_i' = a_i - b_i z_i (+ c zbar_y for zhat_y).

        Remembered for the last inputs: a step and the outputs at the same held inputs share them."""
        key = (delta, delta_dot, v)
        if key != self._memo_key:
            self._memo_key, self._memo = key, self._coefficients(delta, delta_dot, v)
        return self._memo

    def _coefficients(self, delta, delta_dot, v):
        p = self.p
        beta = self.slip_angle(delta, v)
        vrx, vry = self.relative_velocity(beta, v)
        w = abs(v)
        C0 = self.C0y(vrx, vry)
        kappa, nu = self.kappa_nu(C0, w)
        b1 = C0 + kappa * w
        b2 = max(C0 + nu * w, p.min_decay_rate)
        a1, a2, c = vry, self.GFL * vry, w / p.L
        a3 = delta_dot
        b3 = p.sigma0z * abs(delta_dot) / self.g_z(delta_dot)
        return beta, vry, (a1, b1), (a2, b2, c), (a3, b3)

    # --- dynamics -------------------------------------------------------------------
    def derivatives(self, z, delta, delta_dot, v, coeffs=None):
        beta, vry, (a1, b1), (a2, b2, c), (a3, b3) = coeffs or self.coefficients(delta, delta_dot, v)
        zb, zh, zz = z
        return np.array([a1 - b1 * zb, a2 - b2 * zh + c * zb, a3 - b3 * zz])

    def step(self, z, delta, delta_dot, v, h, rates=None, derivatives=None):
        """Exact update over h with inputs frozen; returns the new state.

        rates: d/dt of (delta, delta_dot, v) for inputs linear over the step (input derivatives): the step is
        then the same exponential formula with the inputs frozen at the step's midpoint, second order in h.
        derivatives: the inputs' derivatives by order, [d1, d2] or [d1, d2, d3] (each for (delta, delta_dot, v)),
        for inputs polynomial over the step (``models.polynomial``): frozen at the polynomial's midpoint value,
        local error O(h^3) as for the ramp; derivatives = [d1] is rates = d1."""
        if derivatives is not None and len(derivatives) > 1:
            if any(np.any(d) for d in derivatives):
                mid, _ = taylor_at(np.array([delta, delta_dot, v], float), [np.asarray(d, float) for d in derivatives],
                                   0.5 * h)
                return self.step(z, *(float(x) for x in mid), h)
            rates = None
        elif derivatives is not None:
            rates = derivatives[0]
        if rates is not None and any(rates):
            half = 0.5 * h
            return self.step(z, delta + half * rates[0], delta_dot + half * rates[1], v + half * rates[2], h)
        _, _, (a1, b1), (a2, b2, c), (a3, b3) = self.coefficients(delta, delta_dot, v)
        zb0, zh0, zz0 = z
        zb = zb0 * math.exp(-b1 * h) + a1 * h * phi1(b1 * h)
        # zhat forced by zbar(s) = zinf + d exp(-b1 s) (b1 > 0) or by zbar0 + a1 s (b1 = 0)
        if b1 * h > 1e-12:
            zinf = a1 / b1
            d = zb0 - zinf
            zh = (zh0 * math.exp(-b2 * h) + (a2 + c * zinf) * h * phi1(b2 * h)
                  + c * d * exp_diff(b1, b2, h))
        else:
            zmid = zb0 + 0.5 * a1 * h
            zh = zh0 * math.exp(-b2 * h) + (a2 + c * zmid) * h * phi1(b2 * h)
        zz = zz0 * math.exp(-b3 * h) + a3 * h * phi1(b3 * h)
        return np.array([zb, zh, zz])

    def outputs(self, z, delta, delta_dot, v):
        """Port-contract outputs {tau_load, M_sa, M_st, beta} at state z and the current inputs."""
        p = self.p
        coeffs = self.coefficients(delta, delta_dot, v)
        beta, vry = coeffs[0], coeffs[1]
        dzb, dzh, dzz = self.derivatives(z, delta, delta_dot, v, coeffs)
        zb, zh, zz = z
        m_sa = self.Fn * p.L * (p.sigma0y * (0.5 * zb - zh) + p.sigma1y * (0.5 * dzb - dzh)
                                + p.sigma2y * (0.5 - self.GFL) * vry)
        m_st = -p.L * self.Fn * (p.sigma0z * zz + p.sigma1z * dzz + p.sigma2z * delta_dot) \
            * math.exp(-abs(v) / p.v_k)
        return {"tau_load": m_sa + m_st, "M_sa": m_sa, "M_st": m_st, "beta": beta}

    def output_rates(self, z, delta, delta_dot, v, rates):
        """d/dt of every output of ``outputs`` along the trajectory with input rates (d/dt of delta, delta_dot,
        v): central difference over +-RATE_DT of the state (moving with its derivative) and of the inputs."""
        dz = self.derivatives(z, delta, delta_dot, v)
        e = RATE_DT
        plus = self.outputs(z + e * dz, delta + e * rates[0], delta_dot + e * rates[1], v + e * rates[2])
        minus = self.outputs(z - e * dz, delta - e * rates[0], delta_dot - e * rates[1], v - e * rates[2])
        return {name: (plus[name] - minus[name]) / (2 * e) for name in plus}

    def zhat_decay_rate(self, beta, v, guard=True):
        """Decay rate C0y + nu |omega r| of zhat_y at slip angle beta (floored if guard)."""
        vrx, vry = self.relative_velocity(beta, v)
        C0 = self.C0y(vrx, vry)
        rate = C0 + self.kappa_nu(C0, abs(v))[1] * abs(v)
        return max(rate, self.p.min_decay_rate) if guard else rate

    def steady_state(self, delta, v):
        """Steady tire state for constant delta and v (delta_dot = 0)."""
        _, _, (a1, b1), (a2, b2, c), _ = self.coefficients(delta, 0.0, v)
        zb = a1 / b1 if b1 > 0 else 0.0
        return np.array([zb, (a2 + c * zb) / b2, 0.0])


def phi1(x):
    """(1 - exp(-x)) / x, accurate near 0."""
    if abs(x) < 1e-8:
        return 1.0 - 0.5 * x
    return -math.expm1(-x) / x


def exp_diff(b1, b2, h):
    """(exp(-b1 h) - exp(-b2 h)) / (b2 - b1), accurate when b1 ~ b2."""
    return h * math.exp(-b1 * h) * phi1((b2 - b1) * h)
