"""Parameter sweeps and Monte-Carlo runs of one scenario on dask.distributed.

    python -m cosim sweep SCENARIO.yaml|SYSTEM.ssp --grid KEY=V1,V2,... [--samples N KEY=DIST ...] [--out DIR]
                                        [--scheduler ADDRESS | --workers N] [--timeout S] [--isolate]

Cases are the product of the --grid values (scenario keys as for --set, values parsed as YAML; commas inside
[...] belong to a list value), each combined with N random draws of the --samples keys. DIST is
uniform(LO,HI), normal(MEAN,SD) or tolerance(F): the key's nominal value (from the scenario, else the FMU's
start value) times a uniform factor in [1 - F, 1 + F]. At most --max-cases cases (MAX_CASES by default), counted
before any is built; a key given twice is refused.

Everything is checked on the client before the cluster starts: the first case down to its plan (FMUs, design
hook, units), every case against the schema. The client then makes each case self-contained (prepare): the
scenario with every file it names (FMUs, table files, block contracts, the design hook's own Python package) put
into a *bundle* under content-addressed names, sent once to every worker (dask scatter, broadcast) and unpacked
there once per worker process. A case travels as its scenario data; its results.csv and metrics.json come back
to the client, which writes every case folder. So a sweep works the same on workers that do not see the client's
files. The folder OUT is written like a run's: into a temporary folder beside it, which replaces OUT under its
lock at the end; an OUT holding anything but a sweep's files is refused.

Without --scheduler a LocalCluster starts one single-threaded worker process per core (or --workers N). A case
that fails (FMU error, divergence, invalid values, timeout) is recorded as failed and the others go on; the
command exits 1 when any failed, unless --allow-failures. With --timeout each case stops at a step boundary after
that many seconds (rows kept); a case stuck inside an FMU call HANG_MARGIN seconds past it has its worker
restarted and is recorded as timed out (with --isolate the stuck FMU is killed instead and the rows are kept).
Ctrl-C writes the table of the finished cases.
"""
import csv
import json
import math
import os
import re
import shutil
import sys
import tempfile
import time as clock
from pathlib import Path

import numpy as np

from ..errors import ScenarioError
from .sweep_bundle import forget, run_case

HANG_MARGIN = 5.0         # seconds past a case's timeout (and HANG_GRACE) after which its worker is restarted
POLL = 0.5                # seconds between looks at the running cases when a timeout is set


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


def tidy_rows(cases, rows):
    """The tidy table of the cases that have a row (rows: {case index: row}), in case order."""
    keys = list(dict.fromkeys(k for case in cases for k in case))
    metrics = list(dict.fromkeys(m for row in rows.values() for m in row["metrics"]))
    table = []
    for i in sorted(rows):
        case, row = cases[i], rows[i]
        entry = {"case": i}
        entry.update({k: _cell(case.get(k)) for k in keys})
        entry.update(status=row["status"], error=row["error"])
        entry.update({m: row["metrics"].get(m, math.nan) for m in metrics})
        entry.update(steps=row["steps"], run_time_s=row["run_time_s"], worker_pid=row["worker_pid"],
                     finished=row["finished"], results=case_folder(i) if row.get("written") else None)
        table.append(entry)
    return table


def case_folder(i):
    return f"case_{i:04d}"


def write_table(table, out):
    """OUT/sweep.parquet and OUT/sweep.csv from the tidy rows."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    columns = list(table[0]) if table else ["case", "status", "error"]
    data = {c: [row[c] for row in table] for c in columns}
    arrays = {}
    for c, values in data.items():
        kinds = {type(v) for v in values if v is not None}
        if kinds and kinds <= {int, float} and kinds != {int}:
            values = [math.nan if v is None else float(v) for v in values]
        elif len(kinds) > 1:
            values = [None if v is None else str(v) for v in values]
        arrays[c] = pa.array(values, type=None if values else pa.null())
    pq.write_table(pa.table(arrays), Path(out) / "sweep.parquet")
    with open(Path(out) / "sweep.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        writer.writerows(table)


SWEEP_FILES = re.compile(r"^(sweep\.parquet|sweep\.csv)$")
SWEEP_FOLDERS = re.compile(r"^(case_\d{4,}|workers_\d+_run_\d+)$")


def check_out(out):
    """Refuse an OUT that is a file or holds anything but a sweep's own files (it is replaced as a whole)."""
    from ..results import _locked
    out = Path(out).absolute()
    if out.exists() and not out.is_dir():
        raise ScenarioError("--out", f"{out} exists and is not a folder")
    if not out.parent.is_dir():
        if out.parent.exists():
            raise ScenarioError("--out", f"{out.parent} is not a folder")
        return
    with _locked(out):
        _check_unlocked(out)


def _check_unlocked(out):
    if out.is_dir():
        others = sorted(p.name for p in out.iterdir() if not (p.is_file() and SWEEP_FILES.match(p.name)
                                                               or p.is_dir() and SWEEP_FOLDERS.match(p.name)))
        if others:
            raise ScenarioError("--out", f"{out} holds files that are not a sweep's ({', '.join(others[:3])}"
                                         f"{', ...' if len(others) > 3 else ''}); choose a new or empty folder")


class Output:
    """The sweep's folder being written: a temporary folder beside OUT that replaces OUT at the end (under the
    lock of cosim.results), so that two sweeps into one OUT each leave a whole sweep, the last one kept."""

    def __init__(self, out):
        out = Path(out).absolute()
        check_out(out)
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            self.work = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
        except OSError as e:
            raise ScenarioError("--out", f"cannot write beside {out}: {e.strerror}") from None
        umask = os.umask(0o022)
        os.umask(umask)
        os.chmod(self.work, 0o777 & ~umask)
        self.out = out

    def write_case(self, i, files):
        folder = self.work / case_folder(i)
        folder.mkdir()
        for name, content in files.items():
            (folder / name).write_bytes(content)

    def finish(self, table):
        """Write the table and put the folder in place of OUT."""
        from ..results import _locked
        write_table(table, self.work)
        with _locked(self.out):
            _check_unlocked(self.out)
            old = None
            if self.out.exists():
                old = self.out.parent / f"{self.work.name}.old"
                os.rename(self.out, old)
            os.rename(self.work, self.out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)

    def discard(self):
        shutil.rmtree(self.work, ignore_errors=True)


class Cluster:
    """The dask client of a sweep: a LocalCluster (one single-threaded worker process per core, or `workers`)
    or the existing cluster at `scheduler`. It starts in a background thread; .client waits for it."""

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


def _lost_row(error):
    return {"status": "failed", "error": error, "metrics": {}, "steps": 0, "run_time_s": math.nan,
            "worker_pid": None, "finished": clock.time()}


def sweep(prepared, out, cluster=None, progress=True, timeout=None):
    """Run every case of a Prepared sweep on `cluster` (a Cluster, closed at the end; default a new
    LocalCluster) and write OUT; returns (the tidy table, whether it was interrupted by Ctrl-C).

    timeout: the cases' run.timeout, if any: a case still running HANG_MARGIN seconds after it (plus the
    master's HANG_GRACE) is stuck in an FMU call; its worker is restarted and the case recorded as timed out."""
    from dask.distributed import as_completed
    from ..stopping import HANG_GRACE
    output = Output(out)
    rows = {i: _lost_row(error) for i, error in prepared.errors.items()}
    interrupted = False
    cluster = cluster or Cluster()
    try:
        client = cluster.client
        ident, files = prepared.bundle.payload()
        [bundle] = client.scatter([(ident, files)], broadcast=True, hash=False)   # once per worker
        stamp = f"{os.getpid()}-{clock.time_ns()}"
        futures = {client.submit(run_case, bundle, data, key=f"cosim-case-{i}-{stamp}", pure=False): i
                   for i, data in enumerate(prepared.data) if data is not None}
        bar = CaseBar(len(prepared.cases), progress)
        failed = sum(1 for r in rows.values() if r["status"] != "ok")
        running_since = {}
        finished = as_completed(futures)
        try:
            while not finished.is_empty():
                batch = finished.next_batch(block=not timeout)
                for future in batch:
                    i = futures[future]
                    if i in rows:           # a hung case, already recorded and cancelled
                        continue
                    try:
                        rows[i], case_files = future.result()
                        if case_files:
                            output.write_case(i, case_files)
                            rows[i]["written"] = True
                    except Exception as e:      # the worker process itself died
                        rows[i] = _lost_row(f"worker lost: {type(e).__name__}: {e}")
                    failed += rows[i]["status"] != "ok"
                    bar(len(rows), failed)
                if timeout and not batch:
                    clock.sleep(POLL)
                    pending = [f for f, i in futures.items() if i not in rows and not f.done()]
                    for future in _hung(client, pending, running_since, timeout):
                        rows[futures[future]] = dict(_lost_row(
                            f"run.timeout: no step boundary reached {HANG_GRACE + HANG_MARGIN:g} s after the {timeout:g} s "
                            f"timeout: an FMU call has not returned; its worker was restarted and its rows are lost "
                            f"(with --isolate the FMU is killed instead and the rows are kept)"), status="timeout")
                        failed += 1
                        bar(len(rows), failed)
        except KeyboardInterrupt:
            interrupted = True
            client.cancel([f for f, i in futures.items() if i not in rows])
        try:
            client.run(forget, ident)
        except Exception:
            pass
    except BaseException:
        output.discard()
        cluster.close()
        raise
    cluster.close()
    table = tidy_rows(prepared.cases, rows)
    output.finish(table)
    return table, interrupted


def _hung(client, pending, running_since, timeout):
    """The pending futures that have been running on a worker for longer than the timeout allows; their
    workers are restarted."""
    from ..stopping import HANG_GRACE
    now = clock.monotonic()
    running = {key: worker for worker, tasks in client.processing().items() for key in tasks}
    hung, restart = [], set()
    for future in list(pending):
        worker = running.get(future.key)
        if worker is None:
            running_since.pop(future.key, None)
            continue
        since = running_since.setdefault(future.key, (worker, now))
        if since[0] != worker:
            running_since[future.key] = (worker, now)
            continue
        if now - since[1] > timeout + HANG_GRACE + HANG_MARGIN:
            hung.append(future)
            restart.add(worker)
    if hung:
        client.cancel(hung)
        try:
            client.restart_workers(list(restart))
        except Exception:
            pass
    return hung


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


def time_workers(prepared, out, counts, repeat=3):
    """Wall seconds of the same sweep on LocalClusters of each worker count, in turn (A B A B ...), each time
    with the cluster's start-up; returns {count: [seconds per repeat]}."""
    times = {n: [] for n in counts}
    for r in range(repeat):
        for n in counts:
            wall0 = clock.perf_counter()
            sweep(prepared, Path(out) / f"workers_{n}_run_{r}", Cluster(workers=n), progress=False)
            times[n].append(clock.perf_counter() - wall0)
    return times
