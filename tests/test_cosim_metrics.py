"""The lag metric: FFT cross-correlation equals the direct shift-by-shift correlation it replaced."""
import math

import numpy as np
import pytest

from cosim.metrics import lag


def direct_lag(x, ref, dt, max_lag=None):
    """The former O(n * shifts) implementation, kept here as the oracle."""
    n = min(len(x), len(ref))
    k_max = int(round(max_lag / dt)) if max_lag else n // 4
    k_max = max(1, min(k_max, n - 2))
    shifts = np.arange(-k_max, k_max + 1)
    score = np.empty(len(shifts))
    for i, k in enumerate(shifts):
        a, b = (x[k:n], ref[:n - k]) if k >= 0 else (x[:n + k], ref[-k:n])
        a = a - a.mean()
        b = b - b.mean()
        denom = math.sqrt(float(a @ a) * float(b @ b))
        score[i] = float(a @ b) / denom if denom > 0 else -math.inf
    i = int(np.argmax(score))
    shift = 0.0
    if 0 < i < len(score) - 1:
        denom = score[i - 1] - 2.0 * score[i] + score[i + 1]
        if denom != 0.0:
            shift = 0.5 * (score[i - 1] - score[i + 1]) / denom
    return (shifts[i] + shift) * dt


@pytest.mark.parametrize("delay", [-0.0137, 0.0, 0.0333, 0.2])
def test_fft_lag_equals_the_direct_correlation(delay):
    dt = 1e-3
    t = np.arange(0.0, 3.0, dt)
    rng = np.random.default_rng(5)
    ref = np.sin(2 * np.pi * 0.7 * t) + 0.3 * np.sin(2 * np.pi * 2.1 * t)
    x = np.sin(2 * np.pi * 0.7 * (t - delay)) + 0.3 * np.sin(2 * np.pi * 2.1 * (t - delay)) \
        + 0.01 * rng.standard_normal(len(t))
    got, want = lag(x, ref, dt), direct_lag(x, ref, dt)
    assert abs(got - want) < 1e-9
    assert abs(got - delay) < 2e-3  # and it finds the delay


def test_lag_of_the_torque_estimation_run_is_unchanged():
    """The shipped scenario's lags: the direct implementation's values on the same records, to 1e-6 s."""
    import cosim
    r = cosim.run("cosim/scenarios/torque_estimation.yaml")
    assert r.ok, r.error
    keep = (r.time >= 0.5 - 1e-9) & (r.time <= 16.0 + 1e-9)
    for name, of, ref in (("tau_driver_lag", "ecu.tau_driver_hat", "column.tau_driver"),
                          ("tau_load_lag", "ecu.tau_load_hat", "tire.tau_load")):
        want = direct_lag(r.values(of)[keep], r.values(ref)[keep], 1e-3)
        assert abs(r.metrics[name] - want) < 1e-6, (name, r.metrics[name], want)
