"""Native C FMUs against the pythonfmu FMUs, block by block and in the closed loop.

Tolerance: every compared signal agrees to 1e-9 of its own peak magnitude (max |native - python| <=
1e-9 max |python|). Measured: 6e-13 for the column, 0 (bit-identical) for the tire at every speed and
kappa/nu mode, 2e-12 to 8e-11 for the ECU alone, 1e-12 to 8e-12 for the closed loop in each ECU mode. FMI 3 and FMI 2 native FMUs share the model code and must agree exactly.
"""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "native"))
import native_support as ns  # noqa: E402
from models import ecu, profiles  # noqa: E402

END_OF_STEP = ecu.SAMPLING.index("end_of_step") + 1   # the ECU's sampling item these tests drive it in

RTOL = 1e-9
H = 1e-3
N = 2000  # 2 s at 1 ms
KMH = 1 / 3.6
MODES = {name: i + 1 for i, name in enumerate(ecu.MODE_NAMES)}
# The decoupled observer's gains reach 5.8e6 (load-torque rate row), so its matrix exponential is badly
# scaled and the C and scipy exponentials differ by more round-off: measured 7e-10 in the closed loop,
# 1.9e-7 (the load-torque estimate) in the unstable replay of the ECU alone below.
RTOL_MODE = {"decoupled_observer": 1e-8}
RTOL_REPLAY = {"decoupled_observer": 1e-6}


def column_inputs(t):
    return {"tau_driver": float(profiles.driver_torque(t, 1.0, 1.2)), "tau_load": 2.0 * np.sin(1.3 * t),
            "tau_motor": 0.1 * np.cos(5.0 * t)}


def tire_inputs(v):
    return lambda t: {"delta": 0.03 * np.sin(2.0 * t) + 0.01 * t, "delta_dot": 0.06 * np.cos(2.0 * t) + 0.01,
                      "v": v}


def both(python_fmus, block, inputs, params=None, n=N):
    outs = ns.outputs_of(block)
    py = ns.run_cs(python_fmus[block], inputs, outs, n=n, h=H, params=params)
    nat = ns.run_cs(ns.native_fmus()[block, 2], inputs, outs, n=n, h=H, params=params)
    nat3 = ns.run_cs(ns.native_fmus()[block, 3], inputs, outs, n=n, h=H, params=params)
    assert np.array_equal(nat, nat3), "FMI 2 and FMI 3 binaries of the same model code differ"
    assert np.all(np.isfinite(py)) and np.max(np.abs(py)) > 0
    return nat, py


def test_column_agrees_with_python(python_fmus):
    nat, py = both(python_fmus, "SteeringColumn", column_inputs)
    err = ns.rel_err(nat, py)
    assert err.max() < RTOL, dict(zip(ns.outputs_of("SteeringColumn"), err))


@pytest.mark.parametrize("speed_kmh", [0.0, 5.0, 30.0])
@pytest.mark.parametrize("mode", [1, 2], ids=["consistent", "paper"])
def test_tire_agrees_with_python(python_fmus, speed_kmh, mode):
    nat, py = both(python_fmus, "LuGreTire", tire_inputs(speed_kmh * KMH), params={"kappa_nu_mode": mode})
    assert ns.rel_err(nat, py).max() < RTOL
    if speed_kmh == 0.0:  # standstill: no aligning torque, sticking torque only
        assert np.max(np.abs(py[:, 1])) == 0.0 and np.max(np.abs(py[:, 2])) > 1.0


def closed_loop(paths, mode, speed=5 * KMH, n=N, h=H):
    """Column, tire and ECU stepped Gauss-Seidel (column first, its new outputs feed the ECU step).
    Returns every recorded signal per step, and the ECU inputs seen at each step."""
    col, tire, ecu = (ns.Fmu(paths[b]) for b in ns.BLOCKS)
    col.init()
    tire.init()
    ecu.init(mode=mode, sampling=END_OF_STEP)
    c_out = ["theta_sw", "omega_sw", "alpha_sw", "theta_s", "omega_s", "torsion", "tau_torsion", "delta",
             "delta_dot"]
    t_out, e_out = ns.outputs_of("LuGreTire"), ns.outputs_of("EpsEcu")
    rows, ecu_inputs = [], []
    for i in range(n):
        t = i * h
        c = dict(zip(c_out, col.get(c_out)))
        tire.set(delta=c["delta"], delta_dot=c["delta_dot"], v=speed)
        tau_load = float(tire.get(["tau_load"])[0])
        tau_v = float(profiles.driver_torque(t, 1.0, 1.2))
        col.set(tau_driver=tau_v, tau_load=tau_load, tau_motor=float(ecu.get(["tau_motor"])[0]))
        col.step(t, h)
        tire.step(t, h)
        c = dict(zip(c_out, col.get(c_out)))
        e_in = dict(omega_s_meas=c["omega_s"], tau_torsion_meas=c["tau_torsion"], omega_sw_meas=c["omega_sw"],
                    torsion_meas=c["torsion"], tau_driver_known=tau_v, tau_load_known=tau_load)
        ecu.set(**e_in)
        ecu.step(t, h)
        ecu_inputs.append(e_in)
        rows.append(np.concatenate([col.get(c_out), tire.get(t_out), ecu.get(e_out)]))
    for f in (col, tire, ecu):
        f.free()
    return np.array(rows), ecu_inputs


_PY_LOOPS = {}


def python_loop(python_fmus, mode):
    """The closed loop with the pythonfmu components, once per mode (pythonfmu instances are costly)."""
    if mode not in _PY_LOOPS:
        _PY_LOOPS[mode] = closed_loop(python_fmus, MODES[mode])
    return _PY_LOOPS[mode]


@pytest.mark.parametrize("mode", list(MODES), ids=list(MODES))
def test_closed_loop_native_equals_python(python_fmus, mode):
    py, _ = python_loop(python_fmus, mode)
    nat, _ = closed_loop({b: ns.native_fmus()[b, 2] for b in ns.BLOCKS}, MODES[mode])
    assert np.all(np.isfinite(py)) and np.max(np.abs(py[:, 1])) > 0.1  # the wheel moves
    err = ns.rel_err(nat, py)
    assert err.max() < RTOL_MODE.get(mode, RTOL), err


def test_closed_loop_fmi3_equals_fmi2():
    a, _ = closed_loop({b: ns.native_fmus()[b, 2] for b in ns.BLOCKS}, 4, n=500)
    b, _ = closed_loop({b: ns.native_fmus()[b, 3] for b in ns.BLOCKS}, 4, n=500)
    assert np.array_equal(a, b)


# The ECU alone replays the sensor signals of the closed loop. Without the column its command is not fed
# back, and the observer-based compensator of modes 3 and 4 is unstable on its own (mode 3:
# eig(A - L C1 - B K) has a pole at +28 1/s; mode 4: the command held over 1 ms steps destabilizes
# the fast observer; likewise the modes beyond the paper), so round-off differences grow by orders of
# magnitude per 10 ms. Those modes are compared over the first 25 steps here; over 2 s they are compared in
# the closed loop above.
ECU_STEPS = {name: N if name in ("off", "state_feedback") else 25 for name in MODES}


@pytest.mark.parametrize("mode", list(MODES), ids=list(MODES))
def test_ecu_block_agrees_with_python(python_fmus, mode):
    _, recorded = python_loop(python_fmus, mode)
    nat, py = both(python_fmus, "EpsEcu", lambda t: recorded[int(round(t / H))],
                   params={"mode": MODES[mode], "sampling": END_OF_STEP}, n=ECU_STEPS[mode])
    assert ns.rel_err(nat, py).max() < RTOL_REPLAY.get(mode, RTOL)


def test_known_input_compensator_alone_is_unstable():
    """Why the replay of mode 3 is short: the compensator without the plant has an unstable pole."""
    from models import column, control
    from models.column import ColumnParams
    p = ColumnParams()
    d = control.design_ecu(p)
    A, B, _, _ = column.state_space(p)
    C1 = control.output_matrix(p, ["omega_s"], 3)
    assert np.max(np.linalg.eigvals(A - d.L @ C1 - B @ d.K[None, :]).real) > 10.0


def test_ecu_mode_is_tunable_during_the_run(python_fmus):
    """Switching the tunable mode between steps acts the same in both."""
    outs = ns.outputs_of("EpsEcu")
    results = []
    for path in (python_fmus["EpsEcu"], ns.native_fmus()["EpsEcu", 2]):
        f = ns.Fmu(path)
        f.init(mode=4, sampling=END_OF_STEP)
        rows = []
        for i in range(400):
            if i == 200:
                f.set(mode=2)
            f.set(omega_s_meas=np.sin(10 * i * H), tau_torsion_meas=np.cos(7 * i * H), omega_sw_meas=0.1,
                  torsion_meas=0.001)
            f.step(i * H, H)
            rows.append(f.get(outs))
        f.free()
        results.append(np.array(rows))
    assert ns.rel_err(results[1], results[0]).max() < RTOL
