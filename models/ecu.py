"""The EPS ECU as a sampled-data stepper: LQR on measured or estimated states, three observers.

Per communication step the command u of the last communication point is held, the known torques are
held, the sensors (omega_s, tau_torsion) ramp linearly from their previous to their present values, and
every observer takes the exact step of that (first-order hold); then the sensors are sampled and u is
recomputed. With inputs polynomial over the step (input derivatives of order 2 or 3, ``step_poly``) the command
law runs continuously instead: u(t) = -K x_hat(t) at every instant of the step. The FMU adapters (pythonfmu and
C) and ``models.reference`` all follow ``MODES``.

Observers (continuous-time gains):
- known-input (3 states, y = omega_s, the driver and load torques known),
- extended (5 states [x, tau_v, tau_a], constant-torque model, y = omega_s and tau_torsion): the paper's,
- decoupled (7 states [x, tau_v, tau_v', tau_a, tau_a'], ramp model, structured gain
  ``control.decoupled_observer_gain``).
"""
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from . import column, control
from .column import ColumnParams
from .polynomial import POLY_DEGREE, taylor_at


@dataclass(frozen=True)
class Mode:
    """What one ECU mode uses: the state estimate, the torque estimates, the command law."""
    name: str
    estimate: str       # measured | known_inputs | extended | decoupled
    torques: str        # known | extended | decoupled
    command: bool       # False: u = 0
    feedforward: bool   # u = -K x_hat - k_ff tau_v_hat


# The one declaration of the mode enumeration (FMU values 1..n in this order).
MODES = (
    Mode("off", "extended", "extended", False, False),
    Mode("state_feedback", "measured", "extended", True, False),
    Mode("observer_known_inputs", "known_inputs", "known", True, False),
    Mode("extended_observer", "extended", "extended", True, False),
    Mode("assist_preserving", "extended", "extended", True, True),
    Mode("decoupled_observer", "decoupled", "decoupled", True, False),
)
MODE_NAMES = tuple(m.name for m in MODES)
MODE_DESCRIPTIONS = {
    "off": "u = 0",
    "state_feedback": "u = -K x, x measured",
    "observer_known_inputs": "u = -K x_hat, known-input observer",
    "extended_observer": "u = -K x_hat, the paper's extended torque observer",
    "assist_preserving": "u = -K x_hat - k_ff tau_v_hat (extended observer): keeps the open-loop DC gain",
    "decoupled_observer": "u = -K x_hat, decoupled ramp-model torque observer",
}

# Layout of the internal state vector (the C FMU uses the same offsets); "tick": samples taken so far;
# "x_meas_rate", "known_rate": d/dt of the measured state and of the known torques at the end of the last step
# (their input derivatives' polynomials there; 0 after a held step); for the start-of-step form (SAMPLING):
# "u_prev", "known_prev": the command and the known torques over the step before, "primed": 1 after a step,
# "h": the length of the last step (the estimates' prediction over it).
LAYOUT = {"x3": (0, 3), "xe": (3, 5), "xd": (8, 7), "u": (15, 1), "x_meas": (16, 3), "y_prev": (19, 2),
          "tick": (21, 1), "x_meas_rate": (22, 3), "known_rate": (25, 2), "u_prev": (27, 1), "known_prev": (28, 2),
          "primed": (30, 1), "h": (31, 1)}
N_INTERNAL = 32
# When the inputs set before a step from t to t + h were sampled. start_of_step: at t, as FMI reads a
# co-simulation step (any master, Jacobi, libcosim): the ECU filters its observers up to t and its outputs are
# for t + h (the command from the estimate at t, one sample of computational delay; the estimates predicted to
# t + h). end_of_step: at t + h, as a Gauss-Seidel master gives them when the column steps first: the observers
# run to t + h and the command is the estimate's there. The FMUs default to start_of_step.
SAMPLING = ("start_of_step", "end_of_step")
N_OBSERVER = sum(LAYOUT[key][1] for key in ("x3", "xe", "xd"))  # the observers x3, xe, xd: z[0:15]
# the inputs of the polynomial step, in this order: known torques, sensors, measured state
POLY_INPUTS = ("tau_driver_known", "tau_load_known", "omega_s", "tau_torsion", "omega_sw", "omega_s", "torsion")
ESTIMATE_OFFSET = {"measured": LAYOUT["x_meas"][0], "known_inputs": LAYOUT["x3"][0],
                   "extended": LAYOUT["xe"][0], "decoupled": LAYOUT["xd"][0]}
OBSERVER_STATE = {"known_inputs": "x3", "extended": "xe", "decoupled": "xd"}
TORQUE_OFFSET = {"known": (-1, -1), "extended": (LAYOUT["xe"][0] + 3, LAYOUT["xe"][0] + 4),
                 "decoupled": (LAYOUT["xd"][0] + 3, LAYOUT["xd"][0] + 5)}  # -1: the known input

_MASK = (1 << 64) - 1


def _mix64(z):
    """splitmix64's finalizer on a 64-bit integer."""
    z = (z + 0x9E3779B97F4A7C15) & _MASK
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
    return z ^ (z >> 31)


def sensor_noise(seed, channel, tick):
    """Standard normal sample for (seed, sensor channel, sample index), counter-based (no generator state):
    two splitmix64 hashes as uniforms, then Box-Muller. The C FMU computes the same numbers."""
    key = _mix64((int(seed) & _MASK) ^ _mix64(((channel << 40) + int(tick)) & _MASK))
    u1 = ((_mix64(key) >> 11) + 0.5) * 2.0 ** -53
    u2 = (_mix64(key ^ 0xD1B54A32D192ED03) >> 11) * 2.0 ** -53
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


def mode_by_name(name):
    if name not in MODE_NAMES:
        raise ValueError(f"ECU mode {name!r}: must be one of {', '.join(MODE_NAMES)}")
    return MODES[MODE_NAMES.index(name)]


def prediction_models(p: ColumnParams):
    """{name: (A, B)} of the models that carry the estimates over a step (start-of-step form): the column with
    inputs [u, tau_v, tau_a]; the extended and the decoupled state with input u."""
    A, B, G, _ = column.state_space(p)
    return {"column": (A, np.hstack([B, G])), "extended": control.extended_matrices(p),
            "decoupled": control.decoupled_matrices(p)}


def observer_systems(p: ColumnParams, d: control.EcuDesign):
    """{name: (F, Bin, B1)}: x' = F x + Bin v with v = [u, w..., y...], B1 the sensor columns of Bin.

    known_inputs: v = [u, tau_v, tau_a, omega_s]; extended and decoupled: v = [u, omega_s, tau_torsion]."""
    A, B, G, _ = column.state_space(p)
    L = np.asarray(d.L, float).reshape(3, 1)
    C1 = control.output_matrix(p, ["omega_s"], 3)
    systems = {"known_inputs": (A - L @ C1, np.hstack([B, G, L]), L)}
    for name, (Ax, Bx), Lx in (("extended", control.extended_matrices(p), d.Le),
                               ("decoupled", control.decoupled_matrices(p), d.Ld)):
        Lx = np.asarray(Lx, float)
        C = control.output_matrix(p, list(control.EXTENDED_OUTPUTS), Ax.shape[0])
        systems[name] = (Ax - Lx @ C, np.hstack([Bx, Lx]), Lx)
    return systems


class EcuStepper:
    """The ECU's internal state z (``LAYOUT``) stepped over communication steps."""

    def __init__(self, p: ColumnParams, design: control.EcuDesign, noise_rms=(0.0, 0.0), noise_seed=1,
                 sampling="end_of_step"):
        """noise_rms: standard deviations of Gaussian noise added to each sensor sample (omega_s [rad/s],
        tau_torsion [N.m]), seeded by noise_seed; a sampled-sensor model, so Co-Simulation only. sampling: one of
        SAMPLING, when the inputs of a step were sampled (Co-Simulation)."""
        if sampling not in SAMPLING:
            raise ValueError(f"sampling = {sampling!r}: must be one of {', '.join(SAMPLING)}")
        self.noise_rms = tuple(float(x) for x in noise_rms)
        self.noise_seed = int(noise_seed)
        self.sampling = sampling
        self.K = np.asarray(design.K, float).ravel()
        self.k_ff = float(design.k_ff)
        self.systems = observer_systems(p, design)
        self.models = prediction_models(p)
        self._h = self._h_ramp = self._poly_key = self._h_predict = None

    @staticmethod
    def part(z, name):
        first, n = LAYOUT[name]
        return z[first:first + n]

    def estimate(self, mode, z):
        first = ESTIMATE_OFFSET[mode.estimate]
        return z[first:first + 3]

    def torques(self, mode, z, tau_driver_known, tau_load_known):
        if mode.torques == "known":
            return tau_driver_known, tau_load_known
        i, j = TORQUE_OFFSET[mode.torques]
        return z[i], z[j]

    def command(self, mode, z, known_torques):
        if not mode.command:
            return 0.0
        u = -float(self.K @ self.estimate(mode, z))
        if mode.feedforward:
            u -= self.k_ff * self.torques(mode, z, *known_torques)[0]
        return u

    def noisy(self, sensors, tick):
        """The sensor sample `tick` as the ECU reads it: the value plus the seeded noise of each channel."""
        return np.array([y + sigma * sensor_noise(self.noise_seed, i, tick) if sigma > 0 else y
                         for i, (y, sigma) in enumerate(zip(sensors, self.noise_rms))], dtype=float)

    def sample(self, mode, z, sensors, measured, known_torques):
        """Store the sensors as read (omega_s, tau_torsion) and the measured state, then the command."""
        self.part(z, "x_meas")[:] = measured
        self.part(z, "y_prev")[:] = sensors
        self.part(z, "u")[0] = self.command(mode, z, known_torques)

    def initial(self, mode, sensors, measured, known_torques):
        z = np.zeros(N_INTERNAL)
        self.sample(mode, z, self.noisy(sensors, 0), measured, known_torques)
        return z

    def step(self, mode, z, sensors, measured, known_torques, h, rates=None, derivatives=None):
        """z after one step of length h; sensors and measured are the values at its end (held inputs), or at its
        start (with rates or derivatives).

        rates: None, or the input derivatives (sensor rates, measured-state rates, known-torque rates) of a step
        whose inputs are linear over it; see ``step_linear``. derivatives: the input derivatives by order, a list
        of such triples for orders 1, 2 (, 3): one is rates, more is ``step_poly``."""
        if self.sampling == "start_of_step":   # a sample is a value: input derivatives play no part
            return self.step_sampled(mode, z, sensors, measured, known_torques, h)
        if derivatives is not None and len(derivatives) > 1:
            return self.step_poly(mode, z, sensors, measured, known_torques, h, derivatives)
        if derivatives is not None:
            rates = derivatives[0]
        if rates is not None:
            return self.step_linear(mode, z, sensors, measured, known_torques, h, *rates)
        return self.step_held(mode, z, sensors, measured, known_torques, h)

    def step_held(self, mode, z, sensors, measured, known_torques, h):
        """z after a step with the inputs held, the sensors ramping from their last sample to `sensors`."""
        if h != self._h:
            self._steps = {name: column.foh_discretize(F, Bin, B1, h) for name, (F, Bin, B1) in self.systems.items()}
            self._h = h
        z = z.copy()
        u = z[LAYOUT["u"][0]]
        tick = z[LAYOUT["tick"][0]] + 1.0
        z[LAYOUT["tick"][0]] = tick
        sensors = self.noisy(sensors, tick)
        y_prev = self.part(z, "y_prev").copy()
        slope = (sensors - y_prev) / h
        for name, key in OBSERVER_STATE.items():
            Phi, G0, G1 = self._steps[name]   # G1: the sensor columns only
            x = self.part(z, key)
            x[:] = Phi @ x + G0 @ self.observer_inputs(name, u, known_torques, y_prev) + G1 @ slope[:G1.shape[1]]
        self.part(z, "x_meas_rate")[:] = 0.0
        self.part(z, "known_rate")[:] = 0.0
        self.sample(mode, z, sensors, measured, known_torques)
        return z

    def step_sampled(self, mode, z, sensors, measured, known_torques, h):
        """z after a step whose inputs are the samples at its start t (sampling start_of_step).

        The observers take the held step over the interval before, from the sample before to this one, with the
        command and the known torques the plant had then; the command for t + h is the mode's command from the
        estimate at t (the plant applies the present command over this step: one sample of computational delay).
        The first step has no interval before: it takes the inputs as the sample at the start (they may have
        changed since initialization), and the observers keep their initial estimate."""
        z = z.copy()
        first = LAYOUT["u"][0]
        applied = z[first]          # the command the plant applies over this step
        if z[LAYOUT["primed"][0]]:
            z[first] = z[LAYOUT["u_prev"][0]]
            z = self.step_held(mode, z, sensors, measured, tuple(self.part(z, "known_prev")), h)
        else:
            self.sample(mode, z, self.noisy(sensors, z[LAYOUT["tick"][0]]), measured, known_torques)
        z[LAYOUT["primed"][0]] = 1.0
        z[LAYOUT["u_prev"][0]] = applied
        self.part(z, "known_prev")[:] = known_torques
        z[first] = self.command(mode, z, known_torques)
        z[LAYOUT["h"][0]] = h
        return z

    def predicted(self, mode, z, known_torques):
        """z with its estimates at the end of the step just taken (start_of_step): each observer and the measured
        state advanced over the step by its model, with the command the plant applies and the torques the
        mode has (held)."""
        if self.sampling != "start_of_step" or not z[LAYOUT["primed"][0]]:
            return z
        h = z[LAYOUT["h"][0]]
        if h != self._h_predict:
            self._predict = {name: column.zoh_discretize(A, B, h) for name, (A, B) in self.models.items()}
            self._h_predict = h
        u = z[LAYOUT["u_prev"][0]]
        ahead = z.copy()
        for name, key in (("known_inputs", "x3"), ("measured", "x_meas")):
            torques = known_torques if name == "known_inputs" else self.torques(mode, z, *known_torques)
            Phi, Gamma = self._predict["column"]
            self.part(ahead, key)[:] = Phi @ self.part(z, key) + Gamma @ np.array([u, *torques])
        for name in ("extended", "decoupled"):
            Phi, Gamma = self._predict[name]
            key = OBSERVER_STATE[name]
            self.part(ahead, key)[:] = Phi @ self.part(z, key) + Gamma[:, 0] * u
        return ahead

    def step_linear(self, mode, z, sensors, measured, known_torques, h, sensor_rates, measured_rates, known_rates):
        """z after a step whose inputs start at the given values with the given slopes (input derivatives).

        The sensors ramp from their last sample to their values at the end of the step, sensors + h rates; the
        known torques ramp with their rates; the command u ramps from its held value with the slope
        ``output_rates`` announces for tau_motor, the slope the master gives the command's receiver. Then the
        sensors and the measured state are sampled at the end of the step as in ``step``.

        The ramp of u extrapolates the ECU's inner loop x_hat -> u -> x_hat explicitly (eigenvalues of F - B K
        near -660 +- 3100j 1/s for the known-input design): the observer loops are stable at order 1 up to about
        1.2 ms, not at 2 ms (docs/cosim.md). Closing that loop inside the step (u = -K x_hat at every instant)
        with these linear sensor inputs leaves a growing mode at 100-160 rad/s from 1 ms up; with the sensors
        cubic over the step (the master's iterated Hermite interpolation) it is exact: ``step_poly``."""
        if h != self._h_ramp:
            self._ramps = {name: column.foh_discretize(F, Bin, Bin, h) for name, (F, Bin, _) in self.systems.items()}
            self._h_ramp = h
        z = z.copy()
        u, u_rate = z[LAYOUT["u"][0]], self.output_rates(mode, z, known_torques, known_rates)["tau_motor"]
        known_end = tuple(np.add(known_torques, h * np.asarray(known_rates, float)))
        tick = z[LAYOUT["tick"][0]] + 1.0
        z[LAYOUT["tick"][0]] = tick
        sensors = self.noisy(np.add(sensors, h * np.asarray(sensor_rates, float)), tick)
        y_prev = self.part(z, "y_prev").copy()
        slope = (sensors - y_prev) / h
        for name, key in OBSERVER_STATE.items():
            Phi, G0, G1 = self._ramps[name]
            x = self.part(z, key)
            x[:] = (Phi @ x + G0 @ self.observer_inputs(name, u, known_torques, y_prev)
                    + G1 @ self.observer_inputs(name, u_rate, known_rates, slope))
        self.part(z, "x_meas_rate")[:] = measured_rates
        self.part(z, "known_rate")[:] = known_rates
        self.sample(mode, z, sensors, np.add(measured, h * np.asarray(measured_rates, float)), known_end)
        return z

    def closed_loop(self, mode):
        """(A, B): the three observers X = z[0:15] under the mode's command law u = cx X + cw w applied at every
        instant, X' = A X + B w, w the inputs in ``POLY_INPUTS`` order."""
        n_in = len(POLY_INPUTS)
        F = np.zeros((N_OBSERVER, N_OBSERVER))
        Bu = np.zeros(N_OBSERVER)
        Bw = np.zeros((N_OBSERVER, n_in))
        columns = {"known_inputs": [0, 1, 2], "extended": [2, 3], "decoupled": [2, 3]}  # v[1:] in w
        for name, key in OBSERVER_STATE.items():
            first, n = LAYOUT[key]
            Fo, Bin, _ = self.systems[name]
            F[first:first + n, first:first + n] = Fo
            Bu[first:first + n] = Bin[:, 0]
            Bw[first:first + n, columns[name]] = Bin[:, 1:]
        cx, cw = np.zeros(N_OBSERVER), np.zeros(n_in)
        if mode.command:
            if mode.estimate == "measured":
                cw[4:7] = -self.K
            else:
                first = ESTIMATE_OFFSET[mode.estimate]
                cx[first:first + 3] = -self.K
            if mode.feedforward:
                if mode.torques == "known":
                    cw[0] -= self.k_ff
                else:
                    cx[TORQUE_OFFSET[mode.torques][0]] -= self.k_ff
        return F + np.outer(Bu, cx), Bw + np.outer(Bu, cw)

    @staticmethod
    def poly_blocks(mode):
        """{observer key: indices into z[0:15]}: each observer with the observers its command reads (its
        estimate's and, with feedforward, its torque estimate's). The closed loop is block triangular (an observer
        the command does not read feeds nothing back), so each such subsystem is exact on its own; stepping
        them apart keeps the decoupled observer's badly scaled exponential out of the others' steps."""
        read = set()
        if mode.command and mode.estimate != "measured":
            read.add(OBSERVER_STATE[mode.estimate])
        if mode.command and mode.feedforward and mode.torques != "known":
            read.add(OBSERVER_STATE[mode.torques])
        blocks = {}
        for key in OBSERVER_STATE.values():
            idx = []
            for other in OBSERVER_STATE.values():
                if other == key or other in read:
                    first, n = LAYOUT[other]
                    idx += range(first, first + n)
            blocks[key] = np.array(idx)
        return blocks

    def step_poly(self, mode, z, sensors, measured, known_torques, h, derivatives):
        """z after a step whose inputs are polynomials: sensors, measured and known_torques are their values at
        the step's start, derivatives[k - 1] = (sensor, measured, known-torque derivatives of order k).

        The command law runs continuously: u(t) = -K x_hat(t) (- k_ff tau_v_hat(t); 0 in off; -K x_meas(t) in
        state_feedback) at every instant, and all three observers integrate with that u(t) and the input
        polynomials. With u eliminated this is one linear system of the 15 observer states driven by the 7
        inputs (``closed_loop``), stepped exactly in the blocks of ``poly_blocks`` (``column.poly_discretize``,
        cached per mode and h). At the end the inputs are sampled as in ``step``: y_prev, x_meas and
        u = command(end). Sensor noise (a sampled-sensor model) cannot be given to a continuous command: an
        error."""
        for name, sigma in zip(("noise_omega_s", "noise_tau_torsion"), self.noise_rms):
            if sigma > 0:
                raise ValueError(f"{name} = {sigma:g}: sensor noise models sampled sensors and needs held or "
                                 f"order-1 inputs, not input derivatives of order {len(derivatives)}")
        if (mode.name, h) != self._poly_key:
            A, B = self.closed_loop(mode)
            self._poly = {key: (idx, column.poly_discretize(A[np.ix_(idx, idx)], B[idx], h, POLY_DEGREE))
                          for key, idx in self.poly_blocks(mode).items()}
            self._poly_key = (mode.name, h)
        w = np.concatenate([np.asarray(known_torques, float), np.asarray(sensors, float), np.asarray(measured, float)])
        d = [np.concatenate([np.asarray(k, float), np.asarray(s, float), np.asarray(m, float)])
             for s, m, k in derivatives]
        z = z.copy()
        X = z[:N_OBSERVER].copy()
        for key, (idx, (Phi, Gammas)) in self._poly.items():
            x = Phi @ X[idx] + Gammas[0] @ w
            for Gamma, dk in zip(Gammas[1:], d):
                x = x + Gamma @ dk
            first, n = LAYOUT[key]
            own = (idx >= first) & (idx < first + n)
            z[first:first + n] = x[own]
        w_end, rate_end = taylor_at(w, d, h)
        z[LAYOUT["tick"][0]] += 1.0
        self.part(z, "x_meas_rate")[:] = rate_end[4:7]
        self.part(z, "known_rate")[:] = rate_end[0:2]
        self.sample(mode, z, w_end[2:4], w_end[4:7], tuple(w_end[0:2]))
        return z

    def output_rates(self, mode, z, known_torques, known_rates=None):
        """d/dt of every output (keys of ``outputs``): the observers' derivatives at the last sample, the
        measured state's rate at the end of the last step, the known torques' rates (known_rates, or, when
        None, their rates at the end of the last step as kept in z)."""
        if known_rates is None:
            known_rates = self.part(z, "known_rate")
        u = z[LAYOUT["u"][0]]
        sensors = self.part(z, "y_prev")

        def rate_of(observer):
            return self.derivatives(observer, z, sensors, known_torques, u)
        x_rate = self.part(z, "x_meas_rate") if mode.estimate == "measured" else rate_of(mode.estimate)[:3]
        if mode.torques == "known":
            tau_rates = tuple(known_rates)
        else:
            dx = rate_of(mode.torques)
            i, j = TORQUE_OFFSET[mode.torques]
            first = LAYOUT[OBSERVER_STATE[mode.torques]][0]
            tau_rates = (dx[i - first], dx[j - first])
        u_rate = 0.0
        if mode.command and self.sampling == "end_of_step":   # start_of_step holds the command: rate 0
            u_rate = -float(self.K @ x_rate)
            if mode.feedforward:
                u_rate -= self.k_ff * tau_rates[0]
        return {"tau_motor": u_rate, "omega_sw_hat": x_rate[0], "omega_s_hat": x_rate[1], "torsion_hat": x_rate[2],
                "tau_driver_hat": tau_rates[0], "tau_load_hat": tau_rates[1]}

    def outputs(self, mode, z, known_torques):
        """The outputs after a step: for sampling start_of_step the estimates predicted to the step's end."""
        z = self.predicted(mode, z, known_torques)
        x = self.estimate(mode, z)
        tau_v, tau_a = self.torques(mode, z, *known_torques)
        return {"tau_motor": z[LAYOUT["u"][0]], "omega_sw_hat": x[0], "omega_s_hat": x[1], "torsion_hat": x[2],
                "tau_driver_hat": tau_v, "tau_load_hat": tau_a}

    def derivatives(self, observer, z, sensors, known_torques, u):
        """Continuous-time derivative of one observer (known_inputs, extended, decoupled) in z."""
        F, Bin, _ = self.systems[observer]
        v = self.observer_inputs(observer, u, known_torques, sensors)
        return F @ self.part(z, OBSERVER_STATE[observer]) + Bin @ v

    @staticmethod
    def observer_inputs(observer, u, known_torques, sensors):
        """v of one observer's x' = F x + Bin v (``observer_systems``), or its d/dt from the rates of u, the
        known torques and the sensors."""
        if observer == "known_inputs":
            return np.array([u, known_torques[0], known_torques[1], sensors[0]])
        return np.array([u, sensors[0], sensors[1]])


def design_parameters(q1=control.PAPER_WEIGHTS[0], q2=control.PAPER_WEIGHTS[1], r=control.PAPER_WEIGHTS[2],
                      observer_poles=control.KNOWN_INPUT_POLES, extended_poles=control.EXTENDED_POLES,
                      wheel_poles=control.DECOUPLED_WHEEL_POLES, motor_poles=control.DECOUPLED_MOTOR_POLES,
                      **column_params):
    """ECU parameters {FMU variable name: value} for LQR weights and observer poles.

    The design hook of this project's EpsEcu FMUs (a component's ``design: {args: {...}}``). It returns the gains
    K, L, Le, Ld and k_ff (and the column parameters given, which the observers' models use).

    Args:
        q1: LQR weight on the hand-wheel and motor speed difference (x1 - x2)^2, 1.
        q2: LQR weight on the torsion x3^2, 1/rad^2.
        r: LQR weight on the motor torque u^2, > 0.
        observer_poles: the known-input observer's 3 poles, 1/s, each < 0.
        extended_poles: the extended observer's 5 poles, 1/s, each < 0.
        wheel_poles: the decoupled observer's 4 wheel-side poles (torsion sensor), 1/s.
        motor_poles: the decoupled observer's 3 motor-side poles (motor speed sensor), 1/s.
        column_params: any parameter of models.column.ColumnParams (Jv, Jm, k, N1, N2, Bv, Bm, ...): the column
            the design is for (default: the paper's).
    """
    poles = tuple(tuple(float(x) for x in group)
                  for group in (observer_poles, extended_poles, wheel_poles, motor_poles))
    values = dict(_design_values(float(q1), float(q2), float(r), poles, tuple(sorted(column_params.items()))))
    values.update({k: float(v) for k, v in column_params.items()})
    return values


@lru_cache(maxsize=64)
def _design_values(q1, q2, r, poles, column_items):
    """The gains of one design, computed once per process (the pole placement takes ~0.3 s)."""
    p = ColumnParams(**dict(column_items))
    d = control.design_ecu(p, q1, q2, r, *poles)
    return tuple(gain_values(d).items())


# The one declaration of the gains' parameter names: {field of control.EcuDesign: its shape}. A gain is the
# parameter "K[i]" (a vector or a one-column matrix), "Le[i,j]" (a matrix) or "k_ff" (a scalar), 1-based.
GAINS = {"K": (3,), "L": (3, 1), "Le": (5, 2), "Ld": (7, 2), "k_ff": ()}


def gain_entries(symbol):
    """[(parameter name, index into the gain)] of one gain of ``GAINS``, rows first."""
    shape = GAINS[symbol]
    if not shape:
        return [(symbol, ())]
    rows, columns = shape[0], shape[1] if len(shape) > 1 else 1
    if columns == 1:
        return [(f"{symbol}[{i + 1}]", (i,) + (0,) * (len(shape) - 1)) for i in range(rows)]
    return [(f"{symbol}[{i + 1},{j + 1}]", (i, j)) for i in range(rows) for j in range(columns)]


def gain_names():
    """Every gain's parameter name, in ``GAINS`` order."""
    return [name for symbol in GAINS for name, _ in gain_entries(symbol)]


def gain_values(d: control.EcuDesign):
    """{FMU parameter name: value} of every gain of a design."""
    return {name: float(np.asarray(getattr(d, symbol))[index]) for symbol in GAINS
            for name, index in gain_entries(symbol)}


def design_from_gains(values):
    """The control.EcuDesign of {gain parameter name: value} (every name of ``gain_names``)."""
    fields = {}
    for symbol, shape in GAINS.items():
        entries = gain_entries(symbol)
        if not shape:
            fields[symbol] = values[symbol]
        else:
            fields[symbol] = np.array([values[name] for name, _ in entries]).reshape(shape)
    return control.EcuDesign(**fields)
