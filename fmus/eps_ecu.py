"""EpsEcu FMU: LQR assist on measurements or on observer estimates, in a sampled-data loop.

Per communication step: the command u computed at the last communication point is held; both
observers (continuous-time gains, as designed in the paper) are integrated exactly over the step
with u held, the known torques held, and the sensor values interpolated linearly between the
previous and the present communication point; then u = -K x (x measured or estimated, by mode).
The outputs depend on the internal state only, except the known torques that mode
observer_known_inputs passes through as its torque estimates (declared as direct feedthrough). Under Gauss-Seidel with the
column stepped first, the sensors present at doStep are those at the end of the step, so the
interpolation reconstructs them closely (second order in h); under Jacobi they lag one step.
The extended observer (sensors omega_s and k(theta_v - theta_s) only) always runs; its torque
estimates are the outputs in every mode except observer_known_inputs.
"""
import numpy as np

from fmus.contracts_io import contract_vars
from fmus.runtime import BlockSlave, Var, params_vars
from models import column, control
from models.column import ColumnParams
from models.params import describe

MODES = ("off", "state_feedback", "observer_known_inputs", "extended_observer")
DEFAULT = control.design_ecu(ColumnParams())


def gain_vars(d):
    """K, L and Le (continuous-time) as parameters, with the units of d(state)/dt per measured output."""
    out = [Var(f"K[{i + 1}]", "parameter", unit, f"LQR gain on {x} (u = -K x)", float(d.K[i]))
           for i, (x, unit) in enumerate((("omega_sw", "N.m.s/rad"), ("omega_s", "N.m.s/rad"),
                                          ("torsion", "N.m/rad")))]
    per_omega = ("1/s", "1/s", "1", "N.m/rad", "N.m/rad")
    per_torque = ("rad/(N.m.s2)", "rad/(N.m.s2)", "rad/(N.m.s)", "1/s", "1/s")
    out += [Var(f"L[{i + 1}]", "parameter", per_omega[i], f"Known-input observer gain, row {i + 1} (y = omega_s)",
                float(d.L[i, 0])) for i in range(3)]
    for i in range(5):
        for j, units in enumerate((per_omega, per_torque)):
            out.append(Var(f"Le[{i + 1},{j + 1}]", "parameter", units[i],
                           f"Extended observer gain, state {i + 1}, output {j + 1} (omega_s, tau_torsion)",
                           float(d.Le[i, j])))
    return out


class EpsEcu(BlockSlave):
    DESCRIPTION = ("EPS controller/observer: sampled LQR oscillation damping (default gains: the paper's "
                   "q1=3, q2=12, r=1) on measured or estimated states, with a known-input and an extended "
                   "torque observer")
    VARIABLES = (contract_vars("EpsEcu")
                 + [Var("mode", "parameter", "1", "Control mode: " + ", ".join(MODES), "extended_observer",
                        variability="tunable", enum=MODES)]
                 + gain_vars(DEFAULT)
                 + params_vars(describe(ColumnParams)))
    INTERNAL = ("xe", "x3", "u", "x_meas", "y_prev")

    def setup(self, keep_state=False):
        p = ColumnParams(**{name: getattr(self, name) for name in describe(ColumnParams)})
        self.K = np.array([self.K_1, self.K_2, self.K_3])
        L = np.array([[self.L_1], [self.L_2], [self.L_3]])
        Le = np.array([[getattr(self, f"Le_{i}_{j}") for j in (1, 2)] for i in range(1, 6)])
        A, B, G, _ = column.state_space(p)
        Ae, Be = control.extended_matrices(p)
        C1 = control.output_matrix(p, ["omega_s"], 3)
        Ce = control.output_matrix(p, list(control.EXTENDED_OUTPUTS), 5)
        # x3' = (A - L C1) x3 + [B G L] [u, tau_v, tau_a, y1] ;  xe' = (Ae - Le Ce) xe + [Be Le] [u, y1, y2]
        self._known = (A - L @ C1, np.hstack([B, G, L]), L)
        self._ext = (Ae - Le @ Ce, np.hstack([Be, Le]), Le)
        self._h = None
        if not keep_state:
            self.xe = np.zeros(5)
            self.x3 = np.zeros(3)
            self.x_meas = self._measured()
            self.y_prev = self._sensors()
            self.u = self._command()

    def _sensors(self):
        return np.array([self.omega_s_meas, self.tau_torsion_meas])

    def _measured(self):
        return np.array([self.omega_sw_meas, self.omega_s_meas, self.torsion_meas])

    def _mode(self):
        return MODES[int(self.mode) - 1]

    def _estimate(self):
        mode = self._mode()
        if mode == "state_feedback":
            return self.x_meas
        return self.x3 if mode == "observer_known_inputs" else self.xe[:3]

    def _command(self):
        return 0.0 if self._mode() == "off" else -float(self.K @ self._estimate())

    def advance(self, t, h):
        if h != self._h:
            self._step3 = column.foh_discretize(*self._known, h)
            self._stepe = column.foh_discretize(*self._ext, h)
            self._h = h
        y = self._sensors()
        slope = (y - self.y_prev) / h
        Phi, G0, G1 = self._step3
        self.x3 = Phi @ self.x3 + G0 @ np.array([self.u, self.tau_driver_known, self.tau_load_known,
                                                 self.y_prev[0]]) + G1[:, 0] * slope[0]
        Phi, G0, G1 = self._stepe
        self.xe = Phi @ self.xe + G0 @ np.array([self.u, self.y_prev[0], self.y_prev[1]]) + G1 @ slope
        self.y_prev = y
        self.x_meas = self._measured()
        self.u = self._command()

    def compute_outputs(self):
        x = self._estimate()
        tau_hat = ((self.tau_driver_known, self.tau_load_known) if self._mode() == "observer_known_inputs"
                   else self.xe[3:])
        return {"tau_motor": self.u, "omega_sw_hat": x[0], "omega_s_hat": x[1], "torsion_hat": x[2],
                "tau_driver_hat": tau_hat[0], "tau_load_hat": tau_hat[1]}


def design_parameters(q1=control.PAPER_WEIGHTS[0], q2=control.PAPER_WEIGHTS[1], r=control.PAPER_WEIGHTS[2],
                      observer_poles=control.KNOWN_INPUT_POLES, extended_poles=control.EXTENDED_POLES,
                      **column_params):
    """ECU parameters {FMU variable name: value} for LQR weights and observer poles.

    This is the scenario ``design:`` hook: ``function: fmus.eps_ecu:design_parameters``.
    """
    p = ColumnParams(**column_params)
    d = control.design_ecu(p, q1, q2, r, observer_poles, extended_poles)
    values = {f"K[{i + 1}]": float(d.K[i]) for i in range(3)}
    values.update({f"L[{i + 1}]": float(d.L[i, 0]) for i in range(3)})
    values.update({f"Le[{i + 1},{j + 1}]": float(d.Le[i, j]) for i in range(5) for j in range(2)})
    values.update({k: float(v) for k, v in column_params.items()})
    return values
