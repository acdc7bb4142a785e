"""Parameter sweeps and Monte-Carlo runs of one scenario on dask.distributed.

    python -m cosim sweep SCENARIO.yaml --grid KEY=V1,V2,... [--samples N KEY=DIST ...] [--out DIR]
                                        [--scheduler ADDRESS | --workers N]

Cases are the product of the --grid values (scenario keys as for --set, values parsed as YAML; commas inside
[...] belong to a list value), each combined with N random draws of the --samples keys. DIST is
uniform(LO,HI), normal(MEAN,SD) or tolerance(F): the key's nominal value (from the scenario, else the FMU's
start value) times a uniform factor in [1 - F, 1 + F].

Without --scheduler a LocalCluster (started in a background thread while the scenario is checked) starts one single-threaded worker process per core (or --workers N).
Every worker is a long-lived process that runs many cases one after the other. Each case writes its own
results folder (OUT/case_0000/ ...); the tidy table, one row per case (swept values, status, error, metrics,
run time, worker process, finish time), is OUT/sweep.parquet and OUT/sweep.csv. A case that fails (FMU error, divergence,
invalid values) is recorded as failed and the others go on.
"""
import csv
import itertools
import json
import math
import os
import re
import sys
import time as clock
from pathlib import Path

import numpy as np

from .errors import ScenarioError
from .scenario import parse_yaml

DIST = re.compile(r"^\s*(uniform|normal|tolerance)\s*\(([^()]*)\)\s*$")
ARITY = {"uniform": 2, "normal": 2, "tolerance": 1}


# --- parsing the command line ------------------------------------------------------------------------------

def split_values(text):
    """'1,2,[3,4]' -> ['1', '2', '[3,4]']: commas inside brackets belong to the value."""
    parts, depth, current = [], 0, ""
    for ch in text:
        if ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        if ch == "," and depth == 0:
            parts.append(current)
            current = ""
        else:
            current += ch
    parts.append(current)
    return [p.strip() for p in parts]


def parse_grid(items):
    """['KEY=V1,V2', ...] -> [(KEY, [values])] in the order given."""
    grid = []
    for text in items or []:
        key, sep, values = text.partition("=")
        if not sep or not key.strip() or not values.strip():
            raise ScenarioError("--grid", f"expected KEY=V1,V2,..., got '{text}'")
        parsed = []
        for v in split_values(values):
            if not v:
                raise ScenarioError(f"--grid {key.strip()}", f"empty value in '{values}'")
            parsed.append(parse_yaml(v))
        grid.append((key.strip(), parsed))
    return grid


def parse_samples(items):
    """['N', 'KEY=DIST', ...] -> (N, [(KEY, kind, (numbers))])."""
    if not items:
        return 0, []
    try:
        count = int(items[0])
    except ValueError:
        raise ScenarioError("--samples", f"the first value must be the number of samples, got '{items[0]}'") from None
    if count < 1:
        raise ScenarioError("--samples", f"the number of samples must be >= 1, got {count}")
    if len(items) < 2:
        raise ScenarioError("--samples", "give at least one KEY=DIST after the number of samples")
    dists = []
    for text in items[1:]:
        key, sep, dist = text.partition("=")
        match = DIST.match(dist) if sep else None
        if not match:
            raise ScenarioError(f"--samples {key.strip() or text}", f"expected uniform(LO,HI), normal(MEAN,SD) or "
                                                                   f"tolerance(F), got '{dist or text}'")
        kind = match.group(1)
        try:
            numbers = tuple(float(x) for x in match.group(2).split(","))
        except ValueError:
            raise ScenarioError(f"--samples {key}", f"{kind}() takes numbers, got '{match.group(2)}'") from None
        if len(numbers) != ARITY[kind]:
            raise ScenarioError(f"--samples {key}", f"{kind}() takes {ARITY[kind]} number(s), got {len(numbers)}")
        if kind == "tolerance" and not 0.0 <= numbers[0] < 1.0:
            raise ScenarioError(f"--samples {key}", f"tolerance(F) needs 0 <= F < 1, got {numbers[0]}")
        if kind == "uniform" and not numbers[0] < numbers[1]:
            raise ScenarioError(f"--samples {key}", f"uniform(LO,HI) needs LO < HI, got {numbers}")
        if kind == "normal" and numbers[1] < 0.0:
            raise ScenarioError(f"--samples {key}", f"normal(MEAN,SD) needs SD >= 0, got {numbers[1]}")
        dists.append((key.strip(), kind, numbers))
    return count, dists


def _nominal(plan, key):
    """The value a 'components.C.parameters.V' / '.start.V' key has in the checked plan (else the FMU start)."""
    parts = key.split(".")
    if len(parts) < 4 or parts[0] != "components" or parts[2] not in ("parameters", "start"):
        raise ScenarioError(f"--samples {key}", "tolerance() applies to components.<name>.parameters.<var> or "
                                                ".start.<var> keys")
    name, section, var = parts[1], parts[2], ".".join(parts[3:])
    if name not in plan.components:
        raise ScenarioError(f"--samples {key}", f"unknown component '{name}'")
    comp = plan.components[name]
    var = comp.variable(var)
    if var not in comp.info.variables:
        raise ScenarioError(f"--samples {key}", f"no variable '{var}' in component '{name}'")
    value = getattr(comp, section).get(var, comp.info.variables[var].start)
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ScenarioError(f"--samples {key}", f"'{var}' has no numeric nominal value to scale") from None


def make_cases(base_plan, grid, count, dists, seed=0):
    """[{key: value}] of every case: the grid product, each point with `count` draws (or none)."""
    rng = np.random.default_rng(seed)
    keys = [k for k, _ in grid]
    points = [dict(zip(keys, combo)) for combo in itertools.product(*[values for _, values in grid])] or [{}]
    nominal = {key: _nominal(base_plan, key) for key, kind, _ in dists if kind == "tolerance"}
    cases = []
    for point in points:
        for _ in range(count or 1):
            case = dict(point)
            for key, kind, numbers in (dists if count else []):
                if kind == "uniform":
                    case[key] = float(rng.uniform(*numbers))
                elif kind == "normal":
                    case[key] = float(rng.normal(*numbers))
                else:
                    case[key] = float(nominal[key] * rng.uniform(1.0 - numbers[0], 1.0 + numbers[0]))
            cases.append(case)
    return cases


# --- one case, on a worker -----------------------------------------------------------------------------------

def run_case(scenario_path, base_overrides, values, directory):
    """Run one case in this (worker) process; returns its row of the tidy table. Never raises."""
    from . import run
    from .results import write_all
    wall0 = clock.perf_counter()
    row = {"status": "failed", "error": None, "metrics": {}, "steps": 0, "worker_pid": os.getpid()}
    try:
        overrides = dict(base_overrides)
        overrides.update(values)
        result = run(scenario_path, overrides)
        write_all(result, directory, plots=False)
        row.update(status=result.status, error=result.error, metrics=result.metrics, steps=result.steps)
        if result.status == "ok":
            diverged = [k for k, v in result.metrics.items() if not math.isfinite(v)]
            if diverged:
                row.update(status="failed", error=f"non-finite metrics: {', '.join(diverged)}")
    except ScenarioError as e:
        row["error"] = f"invalid case: {e}"
    except Exception as e:  # a case must never take the sweep down
        row["error"] = f"{type(e).__name__}: {e}"
    row["run_time_s"] = clock.perf_counter() - wall0
    row["finished"] = clock.time()
    return row


# --- the sweep -----------------------------------------------------------------------------------------------

class CaseBar:
    """'[#####.....] 7/16 cases, 1 failed' on stderr (a terminal only)."""

    def __init__(self, total, enabled=True, width=30):
        self.total, self.width = total, width
        self.enabled = enabled and sys.stderr.isatty()

    def __call__(self, done, failed):
        if not self.enabled:
            return
        filled = int(self.width * done / self.total)
        sys.stderr.write(f"\r[{'#' * filled}{'.' * (self.width - filled)}] {done}/{self.total} cases"
                         + (f", {failed} failed" if failed else ""))
        if done == self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _cell(value):
    """A swept value as a table cell: numbers and strings as they are, lists and maps as JSON."""
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    return json.dumps(value)


def tidy_rows(cases, rows, case_dirs):
    keys = list(dict.fromkeys(k for case in cases for k in case))
    metrics = list(dict.fromkeys(m for row in rows for m in row["metrics"]))
    table = []
    for i, (case, row, folder) in enumerate(zip(cases, rows, case_dirs)):
        entry = {"case": i}
        entry.update({k: _cell(case.get(k)) for k in keys})
        entry.update(status=row["status"], error=row["error"])
        entry.update({m: row["metrics"].get(m, math.nan) for m in metrics})
        entry.update(steps=row["steps"], run_time_s=row["run_time_s"], worker_pid=row["worker_pid"],
                     finished=row["finished"], results=folder.name)
        table.append(entry)
    return table


def write_table(table, out):
    """OUT/sweep.parquet and OUT/sweep.csv from the tidy rows."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    columns = list(table[0])
    data = {c: [row[c] for row in table] for c in columns}
    arrays = {}
    for c, values in data.items():
        kinds = {type(v) for v in values if v is not None}
        if kinds and kinds <= {int, float} and kinds != {int}:
            values = [math.nan if v is None else float(v) for v in values]
        elif len(kinds) > 1:
            values = [None if v is None else str(v) for v in values]
        arrays[c] = pa.array(values)
    pq.write_table(pa.table(arrays), Path(out) / "sweep.parquet")
    with open(Path(out) / "sweep.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        writer.writerows(table)


class Cluster:
    """The dask client of a sweep: a LocalCluster (one single-threaded worker process per core, or `workers`)
    or the existing cluster at `scheduler`. It starts in a background thread, so that the workers come up
    while the caller checks the scenario; .client waits for it."""

    def __init__(self, scheduler=None, workers=None):
        from concurrent.futures import ThreadPoolExecutor
        self.scheduler, self.workers = scheduler, workers
        self.local = None
        self._pool = ThreadPoolExecutor(1)
        self._started = self._pool.submit(self._start)

    def _start(self):
        from dask.distributed import Client, LocalCluster
        if self.scheduler:
            return Client(self.scheduler)
        self.local = LocalCluster(n_workers=self.workers or os.cpu_count() or 1, threads_per_worker=1,
                                  processes=True, dashboard_address=None)
        return Client(self.local)

    @property
    def client(self):
        """The connected client; a scheduler that cannot be reached, or a LocalCluster that does not start, is a
        ScenarioError naming --scheduler or --workers."""
        try:
            return self._started.result()
        except Exception as e:
            key = "--scheduler" if self.scheduler else "--workers"
            raise ScenarioError(key, f"cannot start the dask cluster ({type(e).__name__}: {e})") from None

    def close(self):
        try:
            if self._started.exception() is None:   # waits for the start; a failed start has no client to close
                self._started.result().close()
        finally:
            if self.local is not None:
                self.local.close()
            self._pool.shutdown()


def sweep(scenario_path, cases, out, base_overrides=None, cluster=None, progress=True):
    """Run every case on `cluster` (a Cluster, closed at the end; default a new LocalCluster); returns the
    tidy table (list of dicts), also written into `out`."""
    from dask.distributed import as_completed
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    case_dirs = [out / f"case_{i:04d}" for i in range(len(cases))]
    scenario_path = str(Path(scenario_path).resolve())
    cluster = cluster or Cluster()
    try:
        client = cluster.client
        futures = {client.submit(run_case, scenario_path, dict(base_overrides or {}), case, str(folder),
                                 key=f"cosim-case-{i}-{os.getpid()}-{clock.time_ns()}", pure=False): i
                   for i, (case, folder) in enumerate(zip(cases, case_dirs))}
        rows = [None] * len(cases)
        bar = CaseBar(len(cases), progress)
        failed = 0
        for done, future in enumerate(as_completed(futures), start=1):
            i = futures[future]
            try:
                rows[i] = future.result()
            except Exception as e:      # the worker process itself died
                rows[i] = {"status": "failed", "error": f"worker lost: {type(e).__name__}: {e}", "metrics": {},
                           "steps": 0, "run_time_s": math.nan, "worker_pid": None, "finished": clock.time()}
            failed += rows[i]["status"] != "ok"
            bar(done, failed)
    finally:
        cluster.close()
    table = tidy_rows(cases, rows, case_dirs)
    write_table(table, out)
    return table


def spread(table, cases):
    """{metric: (min, mean, max, std)} over the cases with status ok."""
    ok = [row for row in table if row["status"] == "ok"]
    fixed = {"case", "status", "error", "steps", "run_time_s", "worker_pid", "finished", "results"}
    fixed |= {k for case in cases for k in case}
    names = [k for k in table[0] if k not in fixed and all(isinstance(r[k], float) for r in ok)] if ok else []
    out = {}
    for name in names:
        x = np.array([r[name] for r in ok], dtype=float)
        if np.all(np.isfinite(x)):
            out[name] = (float(x.min()), float(x.mean()), float(x.max()), float(x.std()))
    return out


def per_worker(table):
    """{worker pid: [run time of each of its cases, in the order it ran them]}."""
    runs = {}
    for row in sorted(table, key=lambda r: r["finished"]):
        if row["worker_pid"]:
            runs.setdefault(row["worker_pid"], []).append(row["run_time_s"])
    return runs


def time_workers(scenario_path, cases, out, base_overrides, counts, repeat=3):
    """Wall seconds of the same sweep on LocalClusters of each worker count, in turn (A B A B ...), each time
    with the cluster's start-up; returns {count: [seconds per repeat]}."""
    times = {n: [] for n in counts}
    for r in range(repeat):
        for n in counts:
            wall0 = clock.perf_counter()
            sweep(scenario_path, cases, Path(out) / f"workers_{n}_run_{r}", base_overrides, Cluster(workers=n),
                  progress=False)
            times[n].append(clock.perf_counter() - wall0)
    return times
