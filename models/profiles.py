"""Input profiles: the paper's driver torque (spec section 5, an assumption) and test signals.

Each function takes time (scalar or array) and returns the same shape.
"""
import numpy as np


def driver_torque(t, amplitude=1.0, t_release=16.0, rise=0.3):
    """Zero-mean driver torque A (1 - e^(-t/rise)) [cos(2 pi 0.25 t) + 0.3 sin(2 pi 0.75 t)], 0 after release."""
    t = np.asarray(t, dtype=float)
    tau = amplitude * (1 - np.exp(-np.maximum(t, 0) / rise)) * (
        np.cos(2 * np.pi * 0.25 * t) + 0.3 * np.sin(2 * np.pi * 0.75 * t))
    return np.where((t >= 0) & (t < t_release), tau, 0.0)


def step(t, amplitude=1.0, t0=0.0, offset=0.0):
    t = np.asarray(t, dtype=float)
    return np.where(t >= t0, offset + amplitude, offset)


def ramp(t, slope=1.0, t0=0.0, offset=0.0):
    t = np.asarray(t, dtype=float)
    return offset + slope * np.maximum(t - t0, 0.0)


def sine(t, amplitude=1.0, freq=1.0, phase=0.0, offset=0.0):
    t = np.asarray(t, dtype=float)
    return offset + amplitude * np.sin(2 * np.pi * freq * t + phase)


def chirp(t, amplitude=1.0, f0=0.1, f1=10.0, duration=10.0, offset=0.0):
    """Linear chirp: instantaneous frequency f0 + (f1 - f0) t / duration over [0, duration], 0 outside."""
    t = np.asarray(t, dtype=float)
    phase = 2 * np.pi * (f0 * t + 0.5 * (f1 - f0) / duration * t ** 2)
    return np.where((t >= 0) & (t <= duration), offset + amplitude * np.sin(phase), offset)
