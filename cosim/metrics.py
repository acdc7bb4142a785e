"""Generic metrics over recorded variables: rms, max_abs, mean, final, overshoot, rms_error, max_error, lag,
relative_rms_error, ratio, sign_changes, settle_time, transfer_peak_db."""
import math

import numpy as np

from . import analysis


def _window(time, spec):
    window = spec.get("window")
    if not window:
        return np.ones(len(time), dtype=bool)
    eps = 1e-9 * max(1.0, abs(window[1]))
    return (time >= window[0] - eps) & (time <= window[1] + eps)


def lag(x, ref, dt, max_lag=None):
    """Time by which x lags ref (x(t) ~ ref(t - lag)): the shift with the largest correlation coefficient
    between the overlapping parts, refined by a parabola through the peak; searched within +-max_lag
    (default a quarter of the record). Cross-correlation and the overlap sums by FFT: O(n log n)."""
    x = np.asarray(x, float)
    ref = np.asarray(ref, float)
    n = min(len(x), len(ref))
    x, ref = x[:n], ref[:n]
    k_max = int(round(max_lag / dt)) if max_lag else n // 4
    k_max = max(1, min(k_max, n - 2))
    shifts = np.arange(-k_max, k_max + 1)
    # overlap of shift k: x[k:n] with ref[:n-k] (k >= 0), x[:n+k] with ref[-k:n] (k < 0)
    size = 1 << int(2 * n - 1).bit_length()
    cross = np.fft.irfft(np.fft.rfft(x, size) * np.conj(np.fft.rfft(ref, size)), size)
    sxy = cross[shifts % size]
    cx, cx2 = np.concatenate([[0.0], np.cumsum(x)]), np.concatenate([[0.0], np.cumsum(x * x)])
    cr, cr2 = np.concatenate([[0.0], np.cumsum(ref)]), np.concatenate([[0.0], np.cumsum(ref * ref)])
    pos = shifts >= 0
    a_lo, a_hi = np.where(pos, shifts, 0), np.where(pos, n, n + shifts)      # x part
    b_lo, b_hi = np.where(pos, 0, -shifts), np.where(pos, n - shifts, n)      # ref part
    m = (a_hi - a_lo).astype(float)
    sx, sx2 = cx[a_hi] - cx[a_lo], cx2[a_hi] - cx2[a_lo]
    sr, sr2 = cr[b_hi] - cr[b_lo], cr2[b_hi] - cr2[b_lo]
    cov = sxy - sx * sr / m
    var = np.maximum(sx2 - sx * sx / m, 0.0) * np.maximum(sr2 - sr * sr / m, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        score = np.where(var > 0, cov / np.sqrt(var), -math.inf)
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
    if kind == "sign_changes":  # NaN when x is 0 throughout
        return float(analysis.sign_changes(x, spec.get("deadband", 0.01)))
    if kind == "settle_time":   # from the window's start until |x| stays within the band; NaN: never in the window
        return analysis.settle_time(result.time[mask], x, spec.get("fraction", 0.01))
    r = result.values(spec["ref"])[mask]
    if kind == "relative_rms_error":
        scale = math.sqrt(float(np.mean(r * r)))
        return float(np.sqrt(np.mean((x - r) ** 2))) / scale if scale > 0 else math.nan
    if kind == "ratio":         # mean of x over mean of ref in the window (a steady-state gain)
        mean_ref = float(np.mean(r))
        return float(np.mean(x)) / mean_ref if mean_ref != 0 else math.nan
    if kind == "transfer_peak_db":  # peak of |X/R| in the band over |X/R| at `at` (spectra of the two records)
        t = result.time[mask]
        if len(t) < 3:
            return math.nan
        f, H = analysis.transfer_function(r, x, float(t[1] - t[0]))
        in_band = np.abs(analysis.band(f, H, *spec["band"])[1])
        if not len(in_band):
            return math.nan
        return float(analysis.db(np.max(in_band)) - analysis.db(analysis.value_at(f, H, spec["at"])))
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
