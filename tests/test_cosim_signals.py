"""Input signals match their formulas, alone and when driven into an FMU."""
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
from cosim_testkit import fixture_fmus  # noqa: E402

import cosim  # noqa: E402
from cosim import signals  # noqa: E402

T = np.linspace(0.0, 20.0, 2001)


def make(spec, base_dir="."):
    return signals.make_signal(dict(spec, to="x.u"), "inputs[0]", base_dir)(T)


def test_constant_step_ramp():
    np.testing.assert_array_equal(make({"type": "constant", "value": 2.5}), np.full_like(T, 2.5))
    y = make({"type": "step", "height": 2.0, "start_time": 1.0, "offset": -1.0})
    np.testing.assert_array_equal(y, np.where(T >= 1.0, 1.0, -1.0))
    y = make({"type": "ramp", "height": 4.0, "duration": 2.0, "start_time": 1.0, "offset": 1.0})
    np.testing.assert_allclose(y, 1.0 + 4.0 * np.clip((T - 1.0) / 2.0, 0, 1))
    assert y[T == 2.0][0] == pytest.approx(3.0)


def test_sine_and_chirp():
    y = make({"type": "sine", "amplitude": 2.0, "freq": 0.5, "phase": 0.3, "start_time": 1.0, "offset": 0.1})
    expected = 0.1 + np.where(T >= 1.0, 2.0 * np.sin(2 * np.pi * 0.5 * (T - 1.0) + 0.3), 0.0)
    np.testing.assert_allclose(y, expected, atol=1e-15)
    y = make({"type": "chirp", "amplitude": 1.5, "f0": 0.2, "f1": 2.0, "duration": 10.0, "start_time": 2.0})
    tau = T - 2.0
    inside = (tau >= 0) & (tau <= 10.0)
    expected = np.where(inside, 1.5 * np.sin(2 * np.pi * (0.2 * tau + 1.8 * tau ** 2 / 20.0)), 0.0)
    np.testing.assert_allclose(y, expected, atol=1e-15)
    # instantaneous frequency rises linearly from f0 to f1
    assert (0.2 + 1.8 * 5.0 / 10.0) == pytest.approx(1.1)


def test_driver_profile_is_the_papers():
    y = make({"type": "driver_profile"})
    tau = (1 - np.exp(-T / 0.3)) * (np.cos(2 * np.pi * 0.25 * T) + 0.3 * np.sin(2 * np.pi * 0.75 * T))
    np.testing.assert_allclose(y, np.where(T < 16.0, tau, 0.0), atol=1e-15)
    assert y[0] == 0.0 and y[T == 16.0][0] == 0.0
    y2 = make({"type": "driver_profile", "amplitude": 3.0, "t_release": 8.0})
    np.testing.assert_allclose(y2, np.where(T < 8.0, 3.0 * tau, 0.0), atol=1e-15)
    # spot value: t = 1 s
    assert make({"type": "driver_profile"})[100] == pytest.approx((1 - math.exp(-1 / 0.3)) * (0.0 + 0.3 * -1.0))


def test_table_linear_and_hold(tmp_path):
    (tmp_path / "profile.csv").write_text("# a comment\ntime,torque,other\n0,0,9\n1,2,9\n3,-2,9\n")
    lin = make({"type": "table", "file": "profile.csv"}, tmp_path)
    np.testing.assert_allclose(lin, np.interp(T, [0, 1, 3], [0, 2, -2]))
    assert lin[T == 2.0][0] == pytest.approx(0.0)
    assert lin[-1] == -2.0  # held after the end
    hold = make({"type": "table", "file": "profile.csv", "column": "torque", "interpolation": "hold"}, tmp_path)
    assert hold[T == 0.5][0] == 0.0 and hold[T == 1.0][0] == 2.0 and hold[T == 2.9][0] == 2.0
    assert hold[T == 3.0][0] == -2.0 and hold[-1] == -2.0
    with pytest.raises(cosim.ScenarioError) as e:
        make({"type": "table", "file": "profile.csv", "column": "torq"}, tmp_path)
    assert str(e.value) == "inputs[0].column: no column 'torq' in profile.csv (columns: time, torque, other)"
    with pytest.raises(cosim.ScenarioError) as e:
        make({"type": "table", "file": "nope.csv"}, tmp_path)
    assert str(e.value) == f"inputs[0].file: table file not found: {tmp_path / 'nope.csv'}"


def test_signal_into_fmu_is_sampled_at_step_start(tmp_path):
    """The gain outputs u held over each step: y(t_n+1) = signal(t_n) (zero-order hold, Jacobi or not)."""
    fmus = fixture_fmus()
    (tmp_path / "tab.csv").write_text("t,v\n0,0\n1,1\n")
    data = {"components": {"g": {"fmu": str(fmus["gain"])}, "h": {"fmu": str(fmus["gain"])}},
            "inputs": [{"to": "g.u", "type": "driver_profile", "amplitude": 2.0},
                       {"to": "h.u", "type": "table", "file": "tab.csv", "interpolation": "hold"}],
            "run": {"stop": 2.0, "step": 0.01, "output_interval": 0.01}}
    r = cosim.run(cosim.from_dict(data, base_dir=tmp_path))
    t = r.time
    np.testing.assert_allclose(r.values("g.u"), signals.driver_profile(t, 2.0), atol=1e-12)
    np.testing.assert_allclose(r.values("g.y")[1:], signals.driver_profile(t[:-1], 2.0), atol=1e-12)
    np.testing.assert_array_equal(r.values("h.u"), np.where(t >= 1.0 - 1e-12, 1.0, 0.0))


def test_long_runs_evaluate_signals_in_chunks():
    """More ticks than one signal chunk: values stay right across chunk borders."""
    fmus = fixture_fmus()
    data = {"components": {"g": {"fmu": str(fmus["gain"])}},
            "inputs": [{"to": "g.u", "type": "ramp", "height": 10.0, "duration": 10.0}],
            "run": {"stop": 10.0, "step": 0.001, "output_interval": 0.5}}
    r = cosim.run(data)
    np.testing.assert_allclose(r.values("g.u"), r.time, atol=1e-12)
