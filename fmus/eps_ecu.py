"""EpsEcu FMU: a sampled-data ECU running LQR assist on measurements or on observer estimates.

One control cycle per communication step, whose length must equal the parameter ``sample_time``:
1. time update of both observers with the command held over the finished interval;
2. correction with the sensor values present at doStep (current estimator);
3. the new command u = -K x (x measured or estimated, by mode), held until the next cycle.
The outputs depend on the internal state only (no direct feedthrough). Under Gauss-Seidel with the
column stepped first, the sensors at doStep are those at the end of the interval, so the current
estimator is exact; under Jacobi they are one interval old (see docs/ecu.md).
The extended observer (sensors omega_s and k(theta_v - theta_s) only) always runs; its torque
estimates are the outputs in every mode except observer_known_inputs.
"""
import math

import numpy as np

from fmus.contracts_io import contract_vars
from fmus.runtime import BlockSlave, Var, params_vars
from models import column, control
from models.column import ColumnParams
from models.params import describe

MODES = ("off", "state_feedback", "observer_known_inputs", "extended_observer")
SAMPLE_TIME = 1e-3
DEFAULT = control.discrete_ecu(ColumnParams(), SAMPLE_TIME)


def gain_vars(d):
    """K, L and Le as parameters; L, Le are current-estimator gains for sample_time."""
    out = [Var("sample_time", "parameter", "s", "ECU cycle time; the communication step must equal it",
               d.sample_time, min=0.0)]
    out += [Var(f"K[{i + 1}]", "parameter", unit, f"LQR gain on {x} (u = -K x)", float(d.K[i]))
            for i, (x, unit) in enumerate((("omega_sw", "N.m.s/rad"), ("omega_s", "N.m.s/rad"),
                                           ("torsion", "N.m/rad")))]
    per_omega = ("1", "1", "s", "N.m.s/rad", "N.m.s/rad")
    per_torque = ("rad/(N.m.s)", "rad/(N.m.s)", "rad/(N.m)", "1", "1")
    out += [Var(f"L[{i + 1}]", "parameter", per_omega[i],
                f"Known-input current-estimator gain, row {i + 1} (y = omega_s), for sample_time",
                float(d.Lc[i, 0])) for i in range(3)]
    for i in range(5):
        for j, units in enumerate((per_omega, per_torque)):
            out.append(Var(f"Le[{i + 1},{j + 1}]", "parameter", units[i],
                           f"Extended current-estimator gain, state {i + 1}, output {j + 1} "
                           "(omega_s, tau_torsion), for sample_time", float(d.Lec[i, j])))
    return out


class EpsEcu(BlockSlave):
    DESCRIPTION = ("EPS controller/observer: sampled LQR oscillation damping (q1=3, q2=12, r=1) on "
                   "measured or estimated states, with a known-input and an extended torque observer")
    VARIABLES = (contract_vars("EpsEcu", depends={})
                 + [Var("mode", "parameter", "1", "Control mode: " + ", ".join(MODES), "extended_observer",
                        variability="tunable", enum=MODES)]
                 + gain_vars(DEFAULT)
                 + params_vars(describe(ColumnParams)))
    INTERNAL = ("xe", "x3", "u", "x_meas")

    def setup(self, keep_state=False):
        p = ColumnParams(**{name: getattr(self, name) for name in describe(ColumnParams)})
        if not (math.isfinite(self.sample_time) and self.sample_time > 0):
            raise ValueError(f"sample_time = {self.sample_time}: must be > 0")
        self.K = np.array([self.K_1, self.K_2, self.K_3])
        self.Lc = np.array([self.L_1, self.L_2, self.L_3])
        self.Lec = np.array([[getattr(self, f"Le_{i}_{j}") for j in (1, 2)] for i in range(1, 6)])
        A, B, G, _ = column.state_space(p)
        Ae, Be = control.extended_matrices(p)
        self.Phi3, self.Gam3 = column.zoh_discretize(A, np.hstack([B, G]), self.sample_time)
        self.Phie, self.Game = column.zoh_discretize(Ae, Be, self.sample_time)
        self.Ce = control.output_matrix(p, list(control.EXTENDED_OUTPUTS), 5)
        if not keep_state:
            self.xe = np.zeros(5)
            self.x3 = np.zeros(3)
            self.x_meas = self._measured()
            self.u = self._command()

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
        if abs(h - self.sample_time) > 1e-9 * self.sample_time:
            self._fail(f"{self.modelName}: communication step {h} s differs from sample_time = "
                       f"{self.sample_time} s; design the gains for this step "
                       "(fmus.eps_ecu:design_parameters(sample_time=...))")
        x3 = self.Phi3 @ self.x3 + self.Gam3 @ np.array([self.u, self.tau_driver_known, self.tau_load_known])
        self.x3 = x3 + self.Lc * (self.omega_s_meas - x3[1])
        xe = self.Phie @ self.xe + self.Game[:, 0] * self.u
        self.xe = xe + self.Lec @ (np.array([self.omega_s_meas, self.tau_torsion_meas]) - self.Ce @ xe)
        self.x_meas = self._measured()
        self.u = self._command()

    def compute_outputs(self):
        x = self._estimate()
        tau_hat = ((self.tau_driver_known, self.tau_load_known) if self._mode() == "observer_known_inputs"
                   else self.xe[3:])
        return {"tau_motor": self.u, "omega_sw_hat": x[0], "omega_s_hat": x[1], "torsion_hat": x[2],
                "tau_driver_hat": tau_hat[0], "tau_load_hat": tau_hat[1]}


def design_parameters(q1=3.0, q2=12.0, r=1.0, observer_poles=control.KNOWN_INPUT_POLES,
                      extended_poles=control.EXTENDED_POLES, sample_time=SAMPLE_TIME, **column_params):
    """ECU parameters {FMU variable name: value} for LQR weights, observer poles and sample time.

    This is the scenario ``design:`` hook: ``function: fmus.eps_ecu:design_parameters``.
    """
    p = ColumnParams(**column_params)
    d = control.discrete_ecu(p, sample_time, control.design_ecu(p, q1, q2, r, observer_poles, extended_poles))
    values = {"sample_time": float(sample_time)}
    values.update({f"K[{i + 1}]": float(d.K[i]) for i in range(3)})
    values.update({f"L[{i + 1}]": float(d.Lc[i, 0]) for i in range(3)})
    values.update({f"Le[{i + 1},{j + 1}]": float(d.Lec[i, j]) for i in range(5) for j in range(2)})
    values.update({k: float(v) for k, v in column_params.items()})
    return values
