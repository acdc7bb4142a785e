"""Signal analysis for reports: transfer functions from records, oscillation and decay measures.

Plain functions on arrays; nothing here knows what the signals mean.
"""
import numpy as np


def transfer_function(u, y, dt):
    """(f [Hz], H) = FFT(y)/FFT(u) of two records sampled every dt (for a broadband input such as a chirp)."""
    U = np.fft.rfft(np.asarray(u, float))
    Y = np.fft.rfft(np.asarray(y, float))
    f = np.fft.rfftfreq(len(u), dt)
    with np.errstate(divide="ignore", invalid="ignore"):
        return f, Y / U


def band(f, values, lo, hi):
    keep = (f >= lo) & (f <= hi)
    return f[keep], values[keep]


def value_at(f, H, f0):
    """|H| at the bin nearest f0."""
    return float(np.abs(H[int(np.argmin(np.abs(f - f0)))]))


def db(x):
    return 20.0 * np.log10(np.abs(x))


def zero_crossing_frequency(t, x):
    """Mean oscillation frequency [Hz] from the sign changes of x (NaN if fewer than 3)."""
    x = np.asarray(x, float)
    idx = np.nonzero(np.signbit(x[1:]) != np.signbit(x[:-1]))[0]
    if len(idx) < 3:
        return float("nan")
    # linear interpolation of each crossing instant
    tc = t[idx] - x[idx] * (t[idx + 1] - t[idx]) / (x[idx + 1] - x[idx])
    return 0.5 * (len(tc) - 1) / (tc[-1] - tc[0])


def sign_changes(x, deadband=0.01):
    """Number of sign changes of x, ignoring values within deadband * max|x| of zero (NaN if x is all 0)."""
    x = np.asarray(x, float)
    if not np.any(x):
        return float("nan")
    big = x[np.abs(x) > deadband * np.max(np.abs(x))]
    return int(np.count_nonzero(np.signbit(big[1:]) != np.signbit(big[:-1])))


def settle_time(t, x, fraction=0.05):
    """Time from t[0] until |x| stays below fraction * max|x| for good (NaN if it never does in the record)."""
    x = np.abs(np.asarray(x, float))
    above = np.nonzero(x > fraction * x.max())[0]
    if len(above) and above[-1] == len(x) - 1:
        return float("nan")
    return float(t[above[-1]] - t[0]) if len(above) else 0.0


def decay_time_constant(t, x, periods=1.0):
    """Time constant [s] of the exponential envelope of an oscillation, from a log-linear fit of the
    peak magnitudes taken in windows of ``periods`` oscillation periods."""
    f = zero_crossing_frequency(t, x)
    if not np.isfinite(f):
        return float("nan")
    win = periods / f
    edges = np.arange(t[0], t[-1], win)
    peaks = [(t[(t >= a) & (t < a + win)][np.argmax(np.abs(x[(t >= a) & (t < a + win)]))],
              np.max(np.abs(x[(t >= a) & (t < a + win)]))) for a in edges[:-1]]
    tp, xp = np.array(peaks).T
    slope = np.polyfit(tp, np.log(xp), 1)[0]
    return float(-1.0 / slope)


def exponential_fit(x, y):
    """(rate, r2) of |y| ~ A exp(-rate x), by a log-linear least-squares fit."""
    x = np.asarray(x, float)
    ly = np.log(np.abs(np.asarray(y, float)))
    slope, icept = np.polyfit(x, ly, 1)
    fit = slope * x + icept
    ss = float(np.sum((ly - ly.mean()) ** 2))
    return float(-slope), (1.0 - float(np.sum((ly - fit) ** 2)) / ss) if ss > 0 else 1.0
