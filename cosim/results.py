"""The Result of a run, and writing it: results.csv, metrics.json and PNG plots."""
import fcntl
import hashlib
import json
import math
import os
import re
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .errors import ScenarioError, close_names
from .values import csv_kind, hex_cell, quote as csv_quote


class Result:
    """Recorded values of a run.

    Attributes:
      time      1-D array of output times
      columns   recorded names '<component>.<variable>' (without 'time')
      data      2-D array, one row per output time, one column per name in `columns`
      status    'ok', 'failed' (an FMU failed; rows up to the failure are kept) or 'terminated'
      error     one-line reason when not 'ok'
      metrics   {metric name: value}
      steps, simulated_time, run_time (wall s, with initialization), loop_time (wall s of the stepping loop),
      warnings, scenario, algorithm, step
      pacing    None, or {factor, steps, overruns, worst_lateness_s} of a run.real_time run
      step_control  None, or {steps_taken, steps_rejected, smallest_step, ...} of a run.step_control run
      iteration  None, or {iterations, worst_residual, ...} of a run.iterate_loops run
      kinds     the canonical FMI type of each column (cosim.values; None: all Float64), which says how
                results.csv writes it
      exact     {column: exact values} of the columns a float64 does not hold (Int64, UInt64, FMI 3
                Enumeration: int64/uint64 arrays; String, Binary: object arrays); `data` holds their nearest
                float64 (NaN for String and Binary), values(name) the exact ones
    """

    def __init__(self, columns, time, data, status="ok", error=None, steps=0, simulated_time=0.0, run_time=0.0,
                 loop_time=0.0, warnings=(), scenario=None, algorithm=None, step=None, metrics=None, pacing=None,
                 kinds=None, exact=None):
        self.columns = list(columns)
        self.time = time
        self.kinds = list(kinds) if kinds is not None else None
        self.exact = dict(exact or {})
        for name, values in self.exact.items():
            j = self.columns.index(name)
            data[:, j] = values.astype(float) if values.dtype != object else np.nan
        self.data = data
        self.status = status
        self.error = error
        self.steps = steps
        self.simulated_time = simulated_time
        self.run_time = run_time
        self.loop_time = loop_time
        self.warnings = list(warnings)
        self.scenario = scenario
        self.algorithm = algorithm
        self.step = step
        self.metrics = metrics or {}
        self.pacing = pacing        # real-time pacing figures (cosim.pacing) or None
        self.step_control = None    # step control figures (cosim.step_control) or None
        self.iteration = None       # iterated-coupling figures (cosim.iteration) or None

    @property
    def ok(self):
        return self.status == "ok"

    @property
    def real_time_factor(self):
        """Simulated time per wall-clock time of the whole run (inf if too fast to measure)."""
        return self.simulated_time / self.run_time if self.run_time > 0 else math.inf

    def values(self, name):
        """The recorded values of 'comp.var' (or 'time')."""
        if name == "time":
            return self.time
        if name not in self.columns:
            raise ScenarioError(None, f"'{name}' was not recorded" + close_names(name, self.columns))
        if name in self.exact:
            return self.exact[name]
        return self.data[:, self.columns.index(name)]

    def __repr__(self):
        return f"<Result {self.scenario}: {self.status}, {len(self.time)} rows x {len(self.columns)} columns>"


CSV_CHUNK = 8192   # rows formatted per call
CELL = {"float": "%r", "int": "%d", "float32": "%s", "string": "%s", "binary": "%s"}


def _cells(kind, values):
    """The cells of one column of a chunk as Python objects for its CELL format."""
    if kind == "float32":
        return [str(x) for x in np.asarray(values, dtype=np.float32)]
    if kind == "string":
        return [csv_quote(x) for x in values]
    if kind == "binary":
        return [hex_cell(x) for x in values]
    return values.tolist()


def write_csv(result, path):
    """results.csv: columns 'time' and '<component>.<variable>'. Floats in the shortest form that reads back bit
    for bit (repr), Float32 in the shortest form that reads back as that Float32, integers, Booleans and
    enumerations as integers, String cells quoted ("" for a quote), Binary as 0x and hex digits. A chunk of rows
    is formatted per % call."""
    table = np.column_stack([result.time, result.data]) if len(result.time) else np.zeros((0, len(result.columns) + 1))
    kinds = ["float"] + [csv_kind(k) for k in result.kinds] if result.kinds else ["float"] * table.shape[1]
    row = ",".join(CELL[k] for k in kinds) + "\n"
    typed = [j for j, k in enumerate(kinds) if k in ("float32", "string", "binary")] + \
        [j for j, name in enumerate(result.columns, start=1) if name in result.exact and kinds[j] == "int"]
    with open(path, "w", encoding="utf-8") as f:
        f.write(",".join(["time"] + result.columns) + "\n")
        for start in range(0, len(table), CSV_CHUNK):
            chunk = table[start:start + CSV_CHUNK]
            if not typed:
                f.write(row * len(chunk) % tuple(chunk.ravel().tolist()))
                continue
            columns = [chunk[:, j].tolist() for j in range(table.shape[1])]
            for j in typed:
                name = result.columns[j - 1]
                values = result.exact[name][start:start + CSV_CHUNK] if name in result.exact else chunk[:, j]
                columns[j] = _cells(kinds[j], values)
            f.write(row * len(chunk) % tuple(x for r in zip(*columns) for x in r))


def _json_number(x):
    return None if isinstance(x, float) and not math.isfinite(x) else x


def summary(result):
    """The metrics.json content as a dict."""
    extra = {"real_time": result.pacing} if result.pacing is not None else {}
    if result.step_control is not None:
        extra["step_control"] = result.step_control
    if result.iteration is not None:
        extra["iterate_loops"] = result.iteration
    return {
        "scenario": result.scenario,
        "status": result.status,
        "error": result.error,
        "warnings": result.warnings,
        "algorithm": result.algorithm,
        "step": result.step,
        "steps": result.steps,
        "simulated_time": result.simulated_time,
        "run_time_s": result.run_time,
        "loop_time_s": result.loop_time,
        "real_time_factor": _json_number(result.real_time_factor),
        "metrics": {k: _json_number(v) for k, v in result.metrics.items()},
        "components": getattr(result, "origins", {}),   # where each component's FMU came from
        **extra,
    }


def write_metrics(result, path):
    with open(path, "w") as f:
        json.dump(summary(result), f, indent=2)
        f.write("\n")


MAX_POINTS = 4000
MAX_PANELS = 8


def axis_label(name, unit):
    """'torque [N.m]'; a dimensionless '1' or a missing unit says so."""
    if not unit:
        return f"{name} [unit not declared]"
    return f"{name} [-]" if unit == "1" else f"{name} [{unit}]"


# the plot layout, in inches: fixed, so no layout pass (tight_layout measured every label of a figure first)
PANEL_HEIGHT, WIDTH = 1.6, 8.0
LEFT, RIGHT, TOP, BOTTOM, GAP = 0.95, 0.2, 0.5, 0.55, 0.3


def plot(result, directory, units=None):
    """One PNG per component (several if it has many variables): <component>.png; returns the paths.
    units: {column: unit} from the model descriptions (default: result.units if set)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg   # here: matplotlib takes ~0.3 s to import
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    directory = Path(directory)
    units = units if units is not None else getattr(result, "units", None) or {}
    groups = {}
    for j, name in enumerate(result.columns):
        groups.setdefault(name.split(".", 1)[0], []).append(j)
    stride = max(1, math.ceil(len(result.time) / MAX_POINTS))
    t = result.time[::stride]
    paths = []
    for comp, indices in groups.items():
        for part in range(0, len(indices), MAX_PANELS):
            chunk = indices[part:part + MAX_PANELS]
            height = PANEL_HEIGHT * len(chunk) + 0.8
            fig = Figure(figsize=(WIDTH, height))
            FigureCanvasAgg(fig)
            axes_height = (height - TOP - BOTTOM - GAP * (len(chunk) - 1)) / len(chunk)
            fig.subplots_adjust(left=LEFT / WIDTH, right=1 - RIGHT / WIDTH, top=1 - TOP / height,
                                bottom=BOTTOM / height, hspace=GAP / axes_height)
            axes = fig.subplots(len(chunk), 1, sharex=True, squeeze=False)[:, 0]
            for ax, j in zip(axes, chunk):
                ax.plot(t, result.data[::stride, j], lw=1.0)
                name = result.columns[j]
                ax.set_ylabel(axis_label(name.split(".", 1)[1], units.get(name)), fontsize=8)
                ax.yaxis.set_major_locator(MaxNLocator(4, steps=[1, 2, 2.5, 5, 10]))  # fewer ticks: each
                ax.grid(True, lw=0.3)                                                 # costs ~1 ms to draw
                ax.tick_params(labelsize=7)
            axes[-1].xaxis.set_major_locator(MaxNLocator(5, steps=[1, 2, 2.5, 5, 10]))
            axes[-1].set_xlabel("time [s]")
            title = comp if result.status == "ok" else f"{comp} ({result.status})"
            fig.suptitle(title, fontsize=10, y=1 - 0.12 / height)
            suffix = "" if part == 0 else f"_{part // MAX_PANELS + 1}"
            path = directory / f"{safe_file_stem(comp)}{suffix}.png"
            fig.savefig(path, dpi=90)
            paths.append(path)
    return paths


MAX_STEM = 100   # characters of a file name stem taken from a component name (file systems allow 255 bytes)


def safe_file_stem(name):
    """`name` as a file name stem: characters other than letters, digits, '_', '-', '.' become '_'; names longer
    than MAX_STEM are cut and get a hash of the whole name, so distinct names stay distinct."""
    stem = re.sub(r"[^A-Za-z0-9_.-]", "_", name).lstrip(".") or "_"
    if len(stem) > MAX_STEM or stem != name:
        digest = hashlib.sha1(name.encode("utf-8")).hexdigest()[:10]
        stem = f"{stem[:MAX_STEM - 11]}-{digest}"
    return stem


RESULT_FILES = re.compile(r"^(results\.csv|metrics\.json|.+\.png)$")


def check_out_dir(directory):
    """Refuse an output folder that holds anything but earlier results (it is replaced as a whole).

    Read under the folder's lock, so that another run replacing it at that moment is never mistaken for
    foreign files."""
    directory = Path(directory).absolute()
    if not directory.parent.is_dir():
        return
    with _locked(directory):
        _check_unlocked(directory)


@contextmanager
def _locked(directory):
    """Hold the exclusive lock of an output folder: `.<name>.lock` beside it."""
    path = directory.parent / f".{directory.name}.lock"
    try:
        lock = open(path, "w")
    except OSError as e:
        raise ScenarioError("--out", f"cannot write beside {directory}: {e.strerror}") from None
    with lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        yield   # closing the file releases the lock


def _check_unlocked(directory):
    if directory.exists() and not directory.is_dir():
        raise ScenarioError("--out", f"{directory} exists and is not a folder")
    if directory.is_dir():
        others = sorted(p.name for p in directory.iterdir() if not (p.is_file() and RESULT_FILES.match(p.name)))
        if others:
            raise ScenarioError("--out", f"{directory} holds files that are not cosim results ({', '.join(others[:3])}"
                                         f"{', ...' if len(others) > 3 else ''}); choose a new or empty folder")


def write_all(result, directory, plots=True):
    """results.csv, metrics.json and (optionally) the plots, as the folder `directory`.

    The files are written to a temporary folder next to `directory`, which then replaces `directory` under an
    exclusive lock (`.<name>.lock` beside it): runs writing to one folder concurrently each leave a whole
    result, and the last one to finish is the one kept. A folder holding other files is refused.
    """
    directory = Path(directory).absolute()
    check_out_dir(directory)
    try:
        directory.parent.mkdir(parents=True, exist_ok=True)
        work = Path(tempfile.mkdtemp(prefix=f".{directory.name}.tmp-", dir=directory.parent))
    except OSError as e:
        raise ScenarioError("--out", f"cannot write results beside {directory}: {e.strerror}") from None
    umask = os.umask(0o022)
    os.umask(umask)
    os.chmod(work, 0o777 & ~umask)  # mkdtemp makes it private; the results folder gets the usual mode
    try:
        write_csv(result, work / "results.csv")
        write_metrics(result, work / "metrics.json")
        if plots and len(result.time) > 1:
            plot(result, work)
        with _locked(directory):
            _check_unlocked(directory)
            old = None
            if directory.exists():
                old = directory.parent / f"{work.name}.old"
                os.rename(directory, old)
            os.rename(work, directory)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    finally:
        if work.exists():
            shutil.rmtree(work, ignore_errors=True)
    return directory
