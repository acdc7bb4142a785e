"""Input signals for unconnected FMU inputs, evaluated vectorized over a time array.

Each signal type is a function f(t, **params) -> array. `make_signal(spec, key, base_dir)` checks a scenario
`inputs:` entry and returns a function of the time array.
"""
import csv
import inspect
import math
from pathlib import Path

import numpy as np

from .errors import ScenarioError


def constant(t, value):
    """y = value."""
    return np.full_like(t, float(value))


def step(t, height=1.0, start_time=0.0, offset=0.0):
    """y = offset + height for t >= start_time, offset before."""
    return offset + np.where(t >= start_time, height, 0.0)


def ramp(t, height=1.0, duration=1.0, start_time=0.0, offset=0.0):
    """y rises linearly by `height` over [start_time, start_time + duration] and holds after."""
    if duration <= 0.0:
        return step(t, height, start_time, offset)
    return offset + height * np.clip((t - start_time) / duration, 0.0, 1.0)


def sine(t, amplitude=1.0, freq=1.0, phase=0.0, start_time=0.0, offset=0.0):
    """y = offset + amplitude sin(2 pi freq (t - start_time) + phase) for t >= start_time, offset before."""
    tau = t - start_time
    return offset + np.where(tau >= 0.0, amplitude * np.sin(2.0 * math.pi * freq * tau + phase), 0.0)


def chirp(t, amplitude=1.0, f0=0.1, f1=10.0, duration=10.0, start_time=0.0, offset=0.0):
    """Linear chirp y = offset + amplitude sin(2 pi (f0 tau + (f1 - f0) tau^2 / (2 duration))), tau = t - start_time,
    for 0 <= tau <= duration; offset outside."""
    tau = t - start_time
    phase = 2.0 * math.pi * (f0 * tau + (f1 - f0) * tau * tau / (2.0 * duration))
    inside = (tau >= 0.0) & (tau <= duration)
    return offset + np.where(inside, amplitude * np.sin(phase), 0.0)


def driver_profile(t, amplitude=1.0, t_release=16.0):
    """tau(t) = A (1 - exp(-t/0.3)) [cos(2 pi 0.25 t) + 0.3 sin(2 pi 0.75 t)] for t < t_release, 0 after."""
    y = amplitude * (1.0 - np.exp(-t / 0.3)) * (np.cos(2.0 * math.pi * 0.25 * t)
                                                + 0.3 * np.sin(2.0 * math.pi * 0.75 * t))
    return np.where(t < t_release, y, 0.0)


def table(t, times, values, interpolation="linear"):
    """Interpolate (times, values) at t: 'linear' or 'hold' (zero-order hold); end values held outside."""
    if interpolation == "hold":
        index = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 1)
        return values[index]
    return np.interp(t, times, values)


SIGNALS = {
    "constant": constant,
    "step": step,
    "ramp": ramp,
    "sine": sine,
    "chirp": chirp,
    "driver_profile": driver_profile,
    "table": table,
}

# keys of an inputs: entry that are not signal parameters
NON_PARAMETERS = {"to", "type", "unit", "file", "column", "time_column", "interpolation"}


def read_table(path, key, column=None, time_column=None):
    """(times, values) from a CSV file with a header row; the time column defaults to the first, the value
    column to the second."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"{key}.file", f"table file not found: {path}")
    from .scenario import read_text
    lines = read_text(path, f"{key}.file").splitlines()
    rows = [(n, r) for n, r in enumerate(csv.reader(lines), start=1) if r and not r[0].lstrip().startswith("#")]
    for n, r in rows[1:]:
        if len(r) != len(rows[0][1]):
            raise ScenarioError(f"{key}.file", f"table {path.name} line {n} has {len(r)} columns, the header "
                                               f"{len(rows[0][1])}")
    rows = [r for _, r in rows]
    if len(rows) < 2:
        raise ScenarioError(f"{key}.file", f"table {path.name} needs a header row and at least one data row")
    header = [h.strip() for h in rows[0]]
    time_column = time_column or header[0]
    if column is None:
        if len(header) < 2:
            raise ScenarioError(f"{key}.file", f"table {path.name} needs a time and a value column")
        column = header[1]
    for name, what in ((time_column, "time_column"), (column, "column")):
        if name not in header:
            raise ScenarioError(f"{key}.{what}", f"no column '{name}' in {path.name} (columns: {', '.join(header)})")
    try:
        data = np.array([[float(x) for x in r] for r in rows[1:]])
    except ValueError as e:
        raise ScenarioError(f"{key}.file", f"table {path.name}: {e}") from None
    if not np.all(np.isfinite(data)):
        raise ScenarioError(f"{key}.file", f"table {path.name}: every value must be a finite number")
    times = data[:, header.index(time_column)]
    if np.any(np.diff(times) < 0):
        raise ScenarioError(f"{key}.file", f"table {path.name}: time column '{time_column}' is not increasing")
    return times, data[:, header.index(column)]


def parameter(spec, name):
    """A signal parameter of an `inputs:` entry: its value there, else the signal function's default."""
    if name in spec:
        return spec[name]
    return inspect.signature(SIGNALS[spec["type"]]).parameters[name].default


def make_signal(spec, key, base_dir="."):
    """A function of the time array for one scenario `inputs:` entry (already schema-checked)."""
    kind = spec["type"]
    params = {k: v for k, v in spec.items() if k not in NON_PARAMETERS}
    if kind == "table":
        times, values = read_table(Path(base_dir) / spec["file"], key, spec.get("column"), spec.get("time_column"))
        interpolation = spec.get("interpolation", "linear")
        function = lambda t: table(t, times, values, interpolation)  # noqa: E731
        function.times = times
        function.kind, function.arguments = kind, {"times": times, "values": values, "interpolation": interpolation}
        return function
    if kind == "chirp" and parameter(spec, "duration") <= 0.0:
        raise ScenarioError(f"{key}.duration", f"must be > 0, got {params['duration']}")
    signal = SIGNALS[kind]
    function = lambda t: np.asarray(signal(t, **params), dtype=float)  # noqa: E731
    # what the function computes, for the compiled Model Exchange partition (cosim/me_signals.h evaluates it)
    function.kind = kind
    function.arguments = {name: parameter(spec, name) for name in list(inspect.signature(signal).parameters)[1:]}
    return function


def converted(function, scale, offset):
    """The signal `function` in another unit: scale * function(t) + offset (its description kept)."""
    wrapped = lambda t: scale * function(t) + offset  # noqa: E731 (converted once per chunk, not per step)
    wrapped.kind, wrapped.arguments = getattr(function, "kind", None), getattr(function, "arguments", None)
    wrapped.conversion = (scale, offset)
    return wrapped


def signal_breaks(spec, table_times=None):
    """Times where the signal of an `inputs:` entry jumps or has a kink (a solver restarts there)."""
    kind = spec["type"]
    if kind == "step" or kind == "sine":
        return (parameter(spec, "start_time"),)
    if kind == "ramp" or kind == "chirp":
        start = parameter(spec, "start_time")
        return (start, start + parameter(spec, "duration"))
    if kind == "driver_profile":
        return (parameter(spec, "t_release"),)
    if kind == "table":
        return tuple(float(t) for t in table_times)
    return ()
