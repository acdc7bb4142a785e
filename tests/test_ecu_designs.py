"""The two ECU designs beyond the paper: assist-preserving feedforward and the decoupled torque observer.

Design properties from models/, then the claims measured through the co-simulation (native FMUs)."""
from pathlib import Path

import numpy as np
import pytest

import cosim
from models import column, control, ecu, reference
from models.column import ColumnParams

P = ColumnParams()
D = control.design_ecu(P)
STEERING = (0.5, 15.9)


def test_feedforward_restores_the_open_loop_dc_gain_and_keeps_the_lqr_poles():
    A, B, G, _ = column.state_space(P)
    Acl = A - B @ D.K[None, :]
    dc = -np.linalg.solve(Acl, G[:, :1] - B * D.k_ff)[0, 0]
    assert dc == pytest.approx(control.dc_gain_omega_v(P), rel=1e-12)
    assert control.dc_gain_omega_v(P, D.K) / control.dc_gain_omega_v(P) > 2.6  # the paper's LQR: +8.6 dB


def test_decoupled_observer_places_its_poles_and_separates_the_sensors():
    Ad, _ = control.decoupled_matrices(P)
    C = control.output_matrix(P, list(control.EXTENDED_OUTPUTS), 7)
    F = Ad - D.Ld @ C
    want = np.sort(control.DECOUPLED_WHEEL_POLES + control.DECOUPLED_MOTOR_POLES)
    assert np.allclose(np.sort(np.linalg.eigvals(F).real), want, rtol=1e-6)
    wheel, motor = [2, 0, 3, 4], [1, 5, 6]
    assert np.all(F[np.ix_(wheel, motor)] == 0) and np.all(F[np.ix_(motor, wheel)] == 0)  # decoupled errors
    assert np.all(D.Ld[[3, 4], 0] == 0) and np.all(D.Ld[[5, 6], 1] == 0)  # each torque sees one sensor


def test_mode_table_is_the_fmu_enumeration():
    from fmus.declarations import DECLARATIONS
    mode = next(v for v in DECLARATIONS["EpsEcu"].variables if v.name == "mode")
    assert mode.enum == ecu.MODE_NAMES and len(ecu.MODES) == 6


def test_dc_gain_through_the_cosimulation():
    r = cosim.run("cosim/scenarios/dc_gain.yaml")
    assert r.ok, r.error
    m = r.metrics
    assert abs(20 * np.log10(m["omega_sw_assist"] / m["omega_sw_open"])) < 0.1
    assert 20 * np.log10(m["omega_sw_lqr"] / m["omega_sw_open"]) == pytest.approx(8.63, abs=0.05)
    assert m["omega_sw_open"] == pytest.approx(0.1 * control.dc_gain_omega_v(P), rel=1e-3)


def _relative_rms(r, of, ref, window):
    keep = (r.time >= window[0]) & (r.time <= window[1])
    x, y = r.values(of)[keep], r.values(ref)[keep]
    return np.sqrt(np.mean((x - y) ** 2) / np.mean(y ** 2))


@pytest.fixture(scope="module")
def torque_runs():
    runs = {}
    for mode in ("extended_observer", "decoupled_observer"):
        runs[mode] = cosim.run("cosim/scenarios/torque_estimation.yaml",
                               overrides={"components.ecu.parameters.mode": mode})
        assert runs[mode].ok, runs[mode].error
    return runs


def test_decoupled_observer_estimates_the_driver_torque_to_one_percent(torque_runs):
    paper = _relative_rms(torque_runs["extended_observer"], "ecu.tau_driver_hat", "column.tau_driver", STEERING)
    decoupled = _relative_rms(torque_runs["decoupled_observer"], "ecu.tau_driver_hat", "column.tau_driver", STEERING)
    assert 0.10 < paper < 0.12       # the paper's design: 10.9 %
    assert decoupled < 0.01


def test_decoupled_mode_matches_the_reference(torque_runs):
    ref = reference.simulate(t_end=20.0, controller="decoupled_observer", tire=True, speed=10 / 3.6, dt_out=1e-2)
    r = torque_runs["decoupled_observer"]
    for recorded, signal in (("column.omega_sw", "omega_sw"), ("ecu.tau_driver_hat", "tau_driver_hat")):
        got = np.interp(ref.t, r.time, r.values(recorded))
        want = ref[signal]
        assert np.sqrt(np.mean((got - want) ** 2) / np.mean(want ** 2)) < 0.005, recorded


def test_assist_preserving_decays_after_the_release():
    from cosim import analysis
    r = cosim.run("cosim/scenarios/closed_loop_observer.yaml",
                  overrides={"components.ecu.parameters.mode": "assist_preserving"})
    assert r.ok, r.error
    after = r.time >= 16.0
    assert analysis.sign_changes(r.values("column.omega_sw")[after], 0.01) <= 1


def test_sensor_noise_is_seeded_standard_normal():
    g = np.array([ecu.sensor_noise(7, 0, k) for k in range(20000)])
    assert abs(g.mean()) < 4 / np.sqrt(len(g)) and abs(g.std() - 1.0) < 0.02
    assert ecu.sensor_noise(7, 0, 5) == ecu.sensor_noise(7, 0, 5) != ecu.sensor_noise(8, 0, 5)
    assert ecu.sensor_noise(7, 0, 5) != ecu.sensor_noise(7, 1, 5)
    assert abs(np.corrcoef(g[:-1], g[1:])[0, 1]) < 0.03   # white


def _noise_gain(clean, mode, parameter, sigma=0.01, backend=None, **run):
    over = {"components.ecu.parameters.mode": mode, f"components.ecu.parameters.{parameter}": sigma}
    over.update({f"run.{k}": v for k, v in run.items()})
    if backend:
        over["components.ecu.backend"] = backend
    r = cosim.run("cosim/scenarios/torque_estimation.yaml", overrides=over)
    assert r.ok, r.error
    d = r.values("ecu.tau_driver_hat") - clean.values("ecu.tau_driver_hat")
    return float(np.sqrt(np.mean(d ** 2)) / sigma), r


def test_decoupled_observer_has_the_lower_driver_torque_noise_gain_on_both_sensors(torque_runs):
    gains = {(mode, ch): _noise_gain(torque_runs[mode], mode, f"noise_{ch}")[0]
             for mode in torque_runs for ch in ("omega_s", "tau_torsion")}
    for ch in ("omega_s", "tau_torsion"):
        assert gains["decoupled_observer", ch] < gains["extended_observer", ch], gains


def test_noisy_run_python_equals_native(torque_runs):
    # held inputs on both sides: the pythonfmu ECU takes no input derivatives
    _, native = _noise_gain(torque_runs["extended_observer"], "extended_observer", "noise_omega_s", 0.01,
                            input_derivatives=0)
    _, python = _noise_gain(torque_runs["extended_observer"], "extended_observer", "noise_omega_s", 0.01,
                            backend="python", input_derivatives=0)
    x, y = native.values("ecu.tau_driver_hat"), python.values("ecu.tau_driver_hat")
    assert np.max(np.abs(x - y)) < 1e-9 * np.max(np.abs(y))


def test_declarations_native_build_and_design_hook_run_without_pythonfmu():
    import subprocess
    import sys
    code = ("import sys; sys.modules['pythonfmu'] = None\n"
            "from fmus.native import build_native\n"
            "from models.ecu import design_parameters\n"
            "assert 'MODE_DECOUPLED_OBSERVER = 6' in build_native.generate_header('EpsEcu', 't')\n"
            "assert design_parameters()['k_ff'] > 0\n")
    root = Path(__file__).resolve().parents[1]
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root)
    assert done.returncode == 0, done.stderr
