"""EpsEcu FMU: LQR assist driven by measurements, the known-input observer or the extended observer.

Discrete-time ECU with zero-order hold: the motor torque computed at a communication point is held
over the step, and both observers are integrated exactly with that torque and the held sensor values.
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


def gain_vars(design):
    """K, L and Le as parameters, with the units of d(state)/dt per measured output."""
    out = [Var(f"K[{i + 1}]", "parameter", unit, f"LQR gain on {x} (u = -K x)", float(design.K[i]))
           for i, (x, unit) in enumerate((("omega_sw", "N.m.s/rad"), ("omega_s", "N.m.s/rad"),
                                          ("torsion", "N.m/rad")))]
    per_omega = ("1/s", "1/s", "1", "N.m/rad", "N.m/rad")
    per_torque = ("rad/(N.m.s2)", "rad/(N.m.s2)", "rad/(N.m.s)", "1/s", "1/s")
    out += [Var(f"L[{i + 1}]", "parameter", per_omega[i], f"Known-input observer gain, row {i + 1} (y = omega_s)",
                float(design.L[i, 0])) for i in range(3)]
    for i in range(5):
        for j, units in enumerate((per_omega, per_torque)):
            out.append(Var(f"Le[{i + 1},{j + 1}]", "parameter", units[i],
                           f"Extended observer gain, state {i + 1}, output {j + 1} (omega_s, tau_torsion)",
                           float(design.Le[i, j])))
    return out


class EpsEcu(BlockSlave):
    DESCRIPTION = "EPS controller/observer: LQR oscillation damping (q1=3, q2=12, r=1) with observers"
    VARIABLES = (contract_vars("EpsEcu", depends={
                     "tau_motor": ("omega_sw_meas", "omega_s_meas", "torsion_meas"),
                     "omega_sw_hat": ("omega_sw_meas",), "omega_s_hat": ("omega_s_meas",),
                     "torsion_hat": ("torsion_meas",), "tau_driver_hat": ("tau_driver_known",),
                     "tau_load_hat": ("tau_load_known",)})
                 + [Var("mode", "parameter", "1", "Control mode: " + ", ".join(MODES), "extended_observer",
                        variability="tunable", enum=MODES)]
                 + gain_vars(DEFAULT)
                 + params_vars(describe(ColumnParams), prefix="")
                 )
    INTERNAL = ("xe", "x3")

    def setup(self, keep_state=False):
        p = ColumnParams(**{name: getattr(self, name) for name in describe(ColumnParams)})
        self.K = np.array([self.K_1, self.K_2, self.K_3])
        L = np.array([[self.L_1], [self.L_2], [self.L_3]])
        Le = np.array([[getattr(self, f"Le_{i}_{j}") for j in (1, 2)] for i in range(1, 6)])
        A, B, G, _ = column.state_space(p)
        Ae, Be = control.extended_matrices(p)
        C1 = control.output_matrix(p, ["omega_s"], 3)
        Ce = control.output_matrix(p, list(control.EXTENDED_OUTPUTS), 5)
        # x3' = (A - L C) x3 + [B G L] [u, tau_v, tau_a, y1];  xe' = (Ae - Le Ce) xe + [Be Le] [u, y1, y2]
        self._known = (A - L @ C1, np.hstack([B, G, L]))
        self._ext = (Ae - Le @ Ce, np.hstack([Be, Le]))
        self._h = None
        if not keep_state:
            self.xe = np.zeros(5)
            self.x3 = np.zeros(3)

    def advance(self, t, h):
        if h != self._h:
            self._Phi3, self._Gam3 = column.zoh_discretize(*self._known, h)
            self._Phie, self._Game = column.zoh_discretize(*self._ext, h)
            self._h = h
        u = self.compute_outputs()["tau_motor"]
        self.x3 = self._Phi3 @ self.x3 + self._Gam3 @ np.array(
            [u, self.tau_driver_known, self.tau_load_known, self.omega_s_meas])
        self.xe = self._Phie @ self.xe + self._Game @ np.array([u, self.omega_s_meas, self.tau_torsion_meas])

    def compute_outputs(self):
        mode = MODES[int(self.mode) - 1]
        tau_hat = self.xe[3:]
        if mode == "state_feedback":
            x = np.array([self.omega_sw_meas, self.omega_s_meas, self.torsion_meas])
        elif mode == "observer_known_inputs":
            x = self.x3
            tau_hat = (self.tau_driver_known, self.tau_load_known)
        else:
            x = self.xe[:3]
        u = 0.0 if mode == "off" else -float(self.K @ x)
        return {"tau_motor": u, "omega_sw_hat": x[0], "omega_s_hat": x[1], "torsion_hat": x[2],
                "tau_driver_hat": tau_hat[0], "tau_load_hat": tau_hat[1]}


def design_parameters(q1=3.0, q2=12.0, r=1.0, observer_poles=control.KNOWN_INPUT_POLES,
                      extended_poles=control.EXTENDED_POLES, **column_params):
    """ECU gain parameters {FMU variable name: value} for LQR weights and observer poles.

    This is the scenario ``design:`` hook: ``function: fmus.eps_ecu:design_parameters``.
    """
    d = control.design_ecu(ColumnParams(**column_params), q1, q2, r, observer_poles, extended_poles)
    values = {f"K[{i + 1}]": float(d.K[i]) for i in range(3)}
    values.update({f"L[{i + 1}]": float(d.L[i, 0]) for i in range(3)})
    values.update({f"Le[{i + 1},{j + 1}]": float(d.Le[i, j]) for i in range(5) for j in range(2)})
    values.update(column_params)
    return values
