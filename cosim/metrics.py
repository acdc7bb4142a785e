"""Generic metrics over recorded variables: rms, max_abs, mean, final, overshoot, rms_error, max_error, lag."""
import math

import numpy as np


def _window(time, spec):
    window = spec.get("window")
    if not window:
        return np.ones(len(time), dtype=bool)
    eps = 1e-9 * max(1.0, abs(window[1]))
    return (time >= window[0] - eps) & (time <= window[1] + eps)


def lag(x, ref, dt, max_lag=None):
    """Time by which x lags ref (x(t) ~ ref(t - lag)): the shift with the largest correlation coefficient
    between the overlapping parts, refined by a parabola through the peak; searched within +-max_lag
    (default a quarter of the record)."""
    x = np.asarray(x, float)
    ref = np.asarray(ref, float)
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
    if 0 < i < len(score) - 1 and np.all(np.isfinite(score[i - 1:i + 2])):
        denom = score[i - 1] - 2.0 * score[i] + score[i + 1]
        if denom != 0.0:
            shift = 0.5 * (score[i - 1] - score[i + 1]) / denom
    return (shifts[i] + shift) * dt


def metric(spec, result):
    """Value of one metric spec ({'type', 'of', 'ref'?, 'window'?, 'max_lag'?}) on a Result; NaN if empty."""
    mask = _window(result.time, spec)
    if not np.any(mask):
        return math.nan
    x = result.values(spec["of"])[mask]
    kind = spec["type"]
    if kind == "rms":
        return float(np.sqrt(np.mean(x * x)))
    if kind == "max_abs":
        return float(np.max(np.abs(x)))
    if kind == "mean":
        return float(np.mean(x))
    if kind == "final":
        return float(x[-1])
    if kind == "overshoot":     # how far x goes past its final value, in the direction it moved in the window
        direction = np.sign(x[-1] - x[0])
        return float(max(0.0, np.max(direction * (x - x[-1]))))
    r = result.values(spec["ref"])[mask]
    if kind == "rms_error":
        return float(np.sqrt(np.mean((x - r) ** 2)))
    if kind == "max_error":
        return float(np.max(np.abs(x - r)))
    if kind == "lag":
        t = result.time[mask]
        if len(t) < 3:
            return math.nan
        return float(lag(x, r, float(t[1] - t[0]), spec.get("max_lag")))
    raise ValueError(f"unknown metric type {kind}")


def compute_metrics(specs, result):
    """{name: value} of all metric specs on a Result."""
    return {spec["name"]: metric(spec, result) for spec in specs}
