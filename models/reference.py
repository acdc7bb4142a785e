"""Monolithic reference simulator: the oracle every co-simulation is measured against.

All blocks (column, optional tire, optional controller/observer) form one ODE solved by scipy's
``solve_ivp`` with tight tolerances (default LSODA, rtol 1e-9, atol 1e-11). The integration is split
at every discontinuity of the driver torque (its release) so the solver never steps across one.
Continuous-time control: the ECU modes of ``models.ecu`` (u = -K x, u = -K x_hat, with or without the
driver-torque feedforward), the observer a mode uses integrated with its continuous-time gain.
"""
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from . import column, control, ecu, profiles
from .column import ColumnParams
from .tire import TireModel, TireParams

CONTROLLERS = (None,) + tuple(m for m in ecu.MODE_NAMES if m != "off")


@dataclass
class ReferenceResult:
    """Time series of every state and torque: ``signals[name]`` is an array over ``t``."""
    t: np.ndarray
    signals: dict = field(default_factory=dict)
    n_rhs: int = 0

    def __getitem__(self, name):
        return self.signals[name]


def simulate(t_end=20.0, dt_out=1e-3, column_params=None, tire=False, tire_params=None, speed=0.0,
             controller=None, design=None, driver=None, t_release=16.0, amplitude=1.0,
             x0=None, rtol=1e-9, atol=1e-11, method="LSODA", breakpoints=()):
    """Simulate the closed or open loop from t = 0 to t_end; sample every dt_out.

    column_params / tire_params: parameter sets (defaults: the paper's).
    tire: include the LuGre tire at constant vehicle speed ``speed`` [m/s] (or a callable of t).
    controller: None or an ECU mode of ``models.ecu`` other than 'off'.
    design: control.EcuDesign (default: the paper design).
    driver: callable tau_v(t); default: the spec's profile with ``amplitude`` and ``t_release``.
    breakpoints: times where a given ``driver`` jumps; the solver restarts there.
    x0: initial column state [theta_v, theta_s, omega_v, omega_s] (default zeros).
    """
    if controller not in CONTROLLERS:
        raise ValueError(f"controller = {controller!r}: must be one of {CONTROLLERS}")
    cp = column_params or ColumnParams()
    tm = TireModel(tire_params or TireParams()) if tire else None
    d = design or control.design_ecu(cp)
    if driver is None:
        def driver(t):
            return float(profiles.driver_torque(t, amplitude, t_release))
        breakpoints = [t_release]
    breaks = [b for b in breakpoints if 0 < b < t_end]
    v_of_t = speed if callable(speed) else (lambda t: speed)
    Ac, Bc = column.absolute_matrices(cp)
    mode = ecu.mode_by_name(controller) if controller else None
    stepper = ecu.EcuStepper(cp, d)
    observer = mode.estimate if mode and mode.estimate != "measured" else None
    first_obs, n_obs = ecu.LAYOUT[ecu.OBSERVER_STATE[observer]] if observer else (0, 0)
    n_tire = 3 if tm else 0
    i_tire, i_obs = 4, 4 + n_tire
    n = 4 + n_tire + n_obs

    segment_end = [t_end]

    def parts(t, y):
        s = y[:4]
        x = column.paper_state(s)
        tau_v = driver(min(t, segment_end[0] - 1e-12))  # left limit at a discontinuity
        v = v_of_t(t)
        if tm:
            z = y[i_tire:i_obs]
            delta, delta_dot = s[1] / cp.N1, s[3] / cp.N1
            tire_out = tm.outputs(z, delta, delta_dot, v)
            tau_a = tire_out["tau_load"]
        else:
            tau_a, tire_out, z, delta, delta_dot = 0.0, None, None, 0.0, 0.0
        xo = np.zeros(ecu.N_INTERNAL)   # the ECU's internal state: the observer in use and the measured x
        xo[first_obs:first_obs + n_obs] = y[i_obs:]
        xo[ecu.LAYOUT["x_meas"][0]:][:3] = x
        u = stepper.command(mode, xo, (tau_v, tau_a)) if mode else 0.0
        return s, x, tau_v, tau_a, u, v, z, delta, delta_dot, tire_out, xo

    def rhs(t, y):
        s, x, tau_v, tau_a, u, v, z, delta, delta_dot, _, xo = parts(t, y)
        dy = np.empty(n)
        dy[:4] = Ac @ s + Bc @ np.array([tau_v, tau_a, u])
        if tm:
            dy[i_tire:i_obs] = tm.derivatives(z, delta, delta_dot, v)
        if observer:
            sensors = (x[1], cp.k * x[2])
            dy[i_obs:] = stepper.derivatives(observer, xo, sensors, (tau_v, tau_a), u)
        return dy

    y0 = np.zeros(n)
    if x0 is not None:
        y0[:4] = x0
    t_out = np.round(np.arange(0.0, t_end + 0.5 * dt_out, dt_out), 12)
    edges = [0.0] + sorted(breaks) + [t_end]
    ys, ts, n_rhs = [], [], 0
    for a, b in zip(edges[:-1], edges[1:]):
        last = b == t_end
        t_eval = np.append(t_out[(t_out >= a) & (t_out < b)], b)
        segment_end[0] = b if not last else np.inf
        sol = solve_ivp(rhs, (a, b), y0, method=method, rtol=rtol, atol=atol, t_eval=t_eval)
        if not sol.success:
            raise RuntimeError(f"reference solver failed on [{a}, {b}]: {sol.message}")
        n_rhs += sol.nfev
        keep = slice(None) if last else slice(0, -1)
        ts.append(sol.t[keep])
        ys.append(sol.y[:, keep])
        y0 = sol.y[:, -1]
    segment_end[0] = np.inf
    t = np.concatenate(ts)
    Y = np.concatenate(ys, axis=1)
    return _signals(t, Y, parts, cp, mode, stepper, n_rhs)


def _signals(t, Y, parts, cp, mode, stepper, n_rhs):
    names = ["theta_sw", "theta_s", "omega_sw", "omega_s", "torsion", "tau_torsion", "alpha_sw", "delta",
             "delta_dot", "tau_driver", "tau_load", "tau_motor", "M_sa", "M_st", "beta", "v",
             "zbar_y", "zhat_y", "z_z", "omega_sw_hat", "omega_s_hat", "torsion_hat",
             "tau_driver_hat", "tau_load_hat"]
    out = {k: np.zeros(len(t)) for k in names}
    for i in range(len(t)):
        s, x, tau_v, tau_a, u, v, z, delta, delta_dot, tire_out, xo = parts(t[i], Y[:, i])
        row = column.outputs(cp, s, tau_v)
        row.update(tau_driver=tau_v, tau_load=tau_a, tau_motor=u, v=v)
        if tire_out:
            row.update(M_sa=tire_out["M_sa"], M_st=tire_out["M_st"], beta=tire_out["beta"],
                       zbar_y=z[0], zhat_y=z[1], z_z=z[2])
        if mode:
            ecu_out = stepper.outputs(mode, xo, (tau_v, tau_a))
            ecu_out.pop("tau_motor")
            if mode.estimate == "measured":  # no observer runs: no torque estimates
                ecu_out.update(tau_driver_hat=0.0, tau_load_hat=0.0)
            row.update(ecu_out)
        for k, val in row.items():
            out[k][i] = val
    return ReferenceResult(t=t, signals=out, n_rhs=n_rhs)


def main():
    """Print the release scenario (open loop vs LQR) as a short table."""
    import time
    rows = []
    for label, kw in (("open loop", {}), ("LQR state feedback", {"controller": "state_feedback"})):
        t0 = time.perf_counter()
        r = simulate(t_end=20.0, **kw)
        tail = np.abs(r["omega_sw"][r.t >= 17.0]).max()
        rows.append((label, np.abs(r["omega_sw"][r.t >= 16.0]).max(), tail, time.perf_counter() - t0))
    print("release at 16 s      max|omega_sw| after  max|omega_sw| after 17 s  solve time")
    for label, peak, tail, dt in rows:
        print(f"{label:<20} {peak:12.4f} rad/s {tail:16.5f} rad/s {dt:9.2f} s")


if __name__ == "__main__":
    main()
