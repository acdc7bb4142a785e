"""Generic metrics over recorded variables: rms, max_abs, mean, final, rms_error, max_error, lag."""
import math

import numpy as np


def _window(time, spec):
    window = spec.get("window")
    if not window:
        return np.ones(len(time), dtype=bool)
    eps = 1e-9 * max(1.0, abs(window[1]))
    return (time >= window[0] - eps) & (time <= window[1] + eps)


def lag(x, ref, dt, max_lag=None):
    """Time by which x lags ref (x(t) ~ ref(t - lag)), from the peak of their cross-correlation
    (means removed), refined by a parabola through the peak; searched within +-max_lag."""
    from scipy.signal import correlate, correlation_lags
    x = np.asarray(x, float) - np.mean(x)
    ref = np.asarray(ref, float) - np.mean(ref)
    c = correlate(x, ref, mode="full", method="auto")
    lags = correlation_lags(len(x), len(ref), mode="full")
    if max_lag is not None:
        keep = np.abs(lags) <= max_lag / dt + 1e-9
        c, lags = c[keep], lags[keep]
    k = int(np.argmax(c))
    shift = 0.0
    if 0 < k < len(c) - 1:
        denom = c[k - 1] - 2.0 * c[k] + c[k + 1]
        if denom != 0.0:
            shift = 0.5 * (c[k - 1] - c[k + 1]) / denom
    return (lags[k] + shift) * dt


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
