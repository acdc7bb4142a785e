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
import copy
import csv
import hashlib
import itertools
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

from .errors import ScenarioError
from .scenario import parse_yaml

MAX_CASES = 10_000        # cases of one sweep (--max-cases)
HANG_MARGIN = 5.0         # seconds past a case's timeout (and HANG_GRACE) after which its worker is restarted
POLL = 0.5                # seconds between looks at the running cases when a timeout is set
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
    """['KEY=V1,V2', ...] -> [(KEY, [values])] in the order given; a key given twice is refused."""
    grid = []
    for text in items or []:
        key, sep, values = text.partition("=")
        if not sep or not key.strip() or not values.strip():
            raise ScenarioError("--grid", f"expected KEY=V1,V2,..., got '{text}'")
        if key.strip() in [k for k, _ in grid]:
            raise ScenarioError(f"--grid {key.strip()}", "given twice; list all its values in one --grid")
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
        if not all(math.isfinite(x) for x in numbers) or not math.isfinite(sum(abs(x) for x in numbers)):
            raise ScenarioError(f"--samples {key}", f"{kind}() takes finite numbers, got {match.group(2)}")
        if key.strip() in [k for k, _, _ in dists]:
            raise ScenarioError(f"--samples {key.strip()}", "given twice")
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


def case_count(grid, count):
    """How many cases the grid and the samples give, without building them."""
    return math.prod(len(values) for _, values in grid) * max(count, 1)


def check_keys(grid, dists, overrides):
    """A key may be swept once, by --grid or --samples, and not also be set by --set."""
    grid_keys = {k for k, _ in grid}
    for key, _, _ in dists:
        if key in grid_keys:
            raise ScenarioError(f"--samples {key}", "is swept by --grid too")
    for key in overrides:
        if key in grid_keys or key in {k for k, _, _ in dists}:
            raise ScenarioError(f"--set {key}", "is swept too; leave it to --grid or --samples")


def check_count(grid, count, limit=MAX_CASES):
    n = case_count(grid, count)
    if n > limit:
        raise ScenarioError("--max-cases", f"the sweep has {n} cases, more than the limit {limit}; raise "
                                           f"--max-cases or sweep fewer values")
    return n


def check_seed(seed):
    if not 0 <= seed < 2 ** 63:
        raise ScenarioError("--seed", f"must be an integer from 0 to 2**63 - 1, got {seed}")


def make_cases(base_plan, grid, count, dists, seed=0):
    """[{key: value}] of every case: the grid product, each point with `count` draws (or none)."""
    check_seed(seed)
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


# --- making cases self-contained (on the client) ------------------------------------------------------------------

PYPROJECT = """# the block registry of a sweep's bundle (cosim.sweep): contracts and design hooks travel with the cases
[tool.cosim.blocks]
contracts = "contracts"
fmus = "fmus"
python_path = ["python"]
"""


def _implementations_toml(implementations):
    """The [tool.cosim.blocks.implementations] table of a bundle's pyproject.toml."""
    if not implementations:
        return ""
    lines = ["[tool.cosim.blocks.implementations]"]
    for block, implementation in sorted(implementations.items()):
        items = ", ".join(f'{k} = "{v}"' for k, v in vars(implementation).items() if v is not None)
        lines.append(f"{block} = {{{items}}}")
    return "\n".join(lines) + "\n"


class Bundle:
    """The files the cases of a sweep need, under content-addressed names: {name in the bundle: client path}."""

    def __init__(self):
        self.files = {}
        self._digests = {}
        self._done = {}     # what was looked up once per sweep: contracts, hooks, built-block paths
        self.implementations = {}   # block -> cosim.registry.Implementation of the blocks' own FMUs

    def _digest(self, path):
        path = Path(path)
        if path not in self._digests:
            h = hashlib.sha256()
            with open(path, "rb") as f:
                for block in iter(lambda: f.read(1 << 20), b""):
                    h.update(block)
            self._digests[path] = h.hexdigest()[:16]
        return self._digests[path]

    def add(self, path, folder, key):
        """Put the file `path` into the bundle's `folder`; returns its name in the bundle."""
        path = Path(path)
        if not path.is_file():
            raise ScenarioError(key, f"file not found: {path}")
        name = f"{folder}/{self._digest(path)}/{path.name}"
        self.files[name] = path
        return name

    def add_contracts(self, base_dir, key):
        from . import registry
        if ("contracts", base_dir) in self._done:
            return
        found = registry.required(key, base_dir)
        for part in found.parts:
            for path in sorted(Path(part.contracts_dir).glob("*.yaml")):
                self.files[f"contracts/{path.name}"] = path
        self.implementations.update(found.implementations)   # what the blocks' own FMUs offer travels too
        self._done["contracts", base_dir] = True

    def built_block(self, spec, key, base_dir):
        """The path of a built block (cosim.blocks.built_block_path), looked up once per block, backend, version."""
        from .blocks import built_block_path
        args = (spec["block"], spec.get("backend"), spec.get("fmi_version"))
        if ("built", args, base_dir) not in self._done:
            self._done["built", args, base_dir] = built_block_path(*args, key, base_dir)
        return self._done["built", args, base_dir]

    def add_hook(self, function, base_dir, key):
        """The design hook's own source: its top-level package (or, for a plain module, the .py files beside it,
        what cosim.memo hashes) when it lies under the scenario's folder or the registry's python_path; a hook
        from an installed package is left to the workers' installation."""
        import importlib.util
        from . import registry
        if ("hook", function, base_dir) in self._done:
            return
        self._done["hook", function, base_dir] = True
        project = registry.registry(base_dir)
        roots = [Path(p).resolve() for p in (project.python_path if project else [])] + [Path(base_dir).resolve()]
        top = function.partition(":")[0].partition(".")[0]
        added = [str(p) for p in roots if str(p) not in sys.path]
        sys.path[:0] = added
        try:
            spec = importlib.util.find_spec(top)
        except (ImportError, ValueError):
            spec = None
        finally:
            for p in added:
                sys.path.remove(p)
        if spec is None:
            return
        if spec.submodule_search_locations is not None:
            folders = [Path(f).resolve() for f in spec.submodule_search_locations]
            files = [(f, f"{top}/{p.relative_to(f).as_posix()}") for f in folders for p in f.rglob("*.py")]
            files = [(folder / name.partition("/")[2], name) for folder, name in files]
        elif spec.origin and spec.origin.endswith(".py"):
            folder = Path(spec.origin).resolve().parent
            files = [(p, p.name) for p in folder.glob("*.py")]
        else:
            return
        if not files or not any(_within(files[0][0], r) for r in roots):
            return
        for path, name in files:
            self.files[f"python/{name}"] = path

    def payload(self):
        """(bundle id, {name: bytes}) to scatter to the workers."""
        files = {name: Path(path).read_bytes() for name, path in sorted(self.files.items())}
        files["pyproject.toml"] = (PYPROJECT + _implementations_toml(self.implementations)).encode()
        ident = hashlib.sha256(json.dumps({n: hashlib.sha256(b).hexdigest() for n, b in files.items()},
                                          sort_keys=True).encode()).hexdigest()[:16]
        return ident, files


def _within(path, root):
    try:
        Path(path).resolve().relative_to(root)
        return True
    except ValueError:
        return False


def portable(data, base_dir, bundle):
    """A copy of the scenario data whose every file is in `bundle` and named relative to the bundle's root."""
    data = copy.deepcopy(data)
    base_dir = Path(base_dir)
    for name, spec in data["components"].items():
        key = f"components.{name}"
        if "fmu" in spec:
            path = (base_dir / spec["fmu"]).resolve()
        else:
            path = bundle.built_block(spec, key, base_dir)
            for option in ("backend", "fmi_version"):
                spec.pop(option, None)
        spec["fmu"] = bundle.add(path, "fmus", f"{key}.fmu")
        if spec.get("block"):
            bundle.add_contracts(base_dir, f"{key}.block")
        design = spec.get("design")
        if isinstance(design, dict):     # the function defaults to the registry's hook for the block: name it
            function = design.get("function") or _default_hook(spec.get("block"), base_dir)
            if function:
                design["function"] = function
                bundle.add_hook(function, base_dir, f"{key}.design")
    for i, signal in enumerate(data.get("inputs", [])):
        if signal.get("type") == "table":
            signal["file"] = bundle.add((base_dir / signal["file"]).resolve(), "data", f"inputs[{i}].file")
    designs = data.get("design") or []
    for i, d in enumerate(designs if isinstance(designs, list) else [designs]):
        bundle.add_hook(d["function"], base_dir, "design" if not isinstance(designs, list) else f"design[{i}]")
    return data


def _default_hook(block, base_dir):
    """The design hook the block registry declares for `block`, or None (the plan names the problem)."""
    from . import registry
    project = registry.registry(base_dir) if block else None
    implementation = project.implementations.get(block) if project else None
    return implementation.design_hook if implementation else None


class Prepared:
    """A sweep ready to go out: the cases' values, their self-contained scenario data (None for a case that is
    invalid, with its error in `errors`) and the bundle of files."""

    def __init__(self, cases, data, errors, bundle, name):
        self.cases, self.data, self.errors, self.bundle, self.name = cases, data, errors, bundle, name


def prepare(scenario, cases, plan_first=True, sampled=()):
    """Check and make self-contained every case of `scenario` (a validated Scenario, --set applied): the first
    case down to its plan, and against the schema every case that holds a value no case before it held (every
    grid value; each sampled value is a number for a key the first case checked, and its worker checks it
    again; `sampled` names those keys). A problem with the first case raises ScenarioError (the sweep does not start); one with a later case
    makes that case fail without running."""
    from .plan import build_plan
    from .scenario import apply_overrides, validate_data
    base = copy.deepcopy(scenario.data)
    base.setdefault("name", scenario.name)
    bundle = Bundle()
    data, errors, seen = [], {}, set()
    for i, values in enumerate(cases):
        try:
            case = apply_overrides(base, values)
            new = {(k, json.dumps(v, sort_keys=True)) for k, v in values.items() if k not in sampled} - seen
            if new or i == 0:
                validate_data(case)
                seen |= new
            if i == 0 and plan_first:
                from .scenario import Scenario
                build_plan(Scenario(case, path=scenario.path, base_dir=scenario.base_dir))
            data.append(portable(case, scenario.base_dir, bundle))
        except ScenarioError as e:
            if i == 0:
                raise ScenarioError(e.key, f"{e.message} (the first case: {_shown(values)})") from None
            data.append(None)
            errors[i] = f"invalid case: {e}"
    return Prepared(cases, data, errors, bundle, scenario.name)


def _shown(values):
    return ", ".join(f"{k}={v!r}" for k, v in values.items()) or "no swept values"


# --- one case, on a worker -----------------------------------------------------------------------------------

_BUNDLES = {}   # bundle id -> the folder it is unpacked into, in this worker process


def unpacked(bundle):
    """The folder holding the bundle's files in this process (unpacked on its first case)."""
    ident, files = bundle
    if ident not in _BUNDLES:
        root = Path(tempfile.mkdtemp(prefix=f"cosim-sweep-{ident}-", dir=_scratch()))
        for name, content in files.items():
            path = root / name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(content)
        _BUNDLES[ident] = root
    return _BUNDLES[ident]


def _scratch():
    """The dask worker's own local directory (dask removes it with the worker, also one that was killed), or
    None (the temporary folder) outside a worker."""
    try:
        from distributed import get_worker
        return get_worker().local_directory
    except (ImportError, ValueError):
        return None


def forget(ident):
    """Delete a bundle's folder from this process (the client calls it on every worker at the end)."""
    root = _BUNDLES.pop(ident, None)
    if root is not None:
        shutil.rmtree(root, ignore_errors=True)
    return True


def run_case(bundle, data):
    """Run one case in this (worker) process; returns (its row of the tidy table, {file name: bytes} of its
    results folder). Never raises."""
    from .master import simulate
    from .plan import build_plan
    from .results import write_all
    from .scenario import from_dict
    from .stopping import StopRequest
    wall0 = clock.perf_counter()
    started = clock.monotonic()
    row = {"status": "failed", "error": None, "metrics": {}, "steps": 0, "worker_pid": os.getpid()}
    files = {}
    try:
        scenario = from_dict(data, base_dir=unpacked(bundle))
        plan = build_plan(scenario)
        result = simulate(plan, stop=StopRequest(plan.timeout, started=started))   # counted from the case's start
        result.metrics = {k: v for k, v in result.metrics.items()}
        with tempfile.TemporaryDirectory(prefix="cosim-case-") as folder:
            written = write_all(result, Path(folder) / "case", plots=False)
            files = {p.name: p.read_bytes() for p in sorted(written.iterdir())}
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
    return row, files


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
    from .results import _locked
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
        from .results import _locked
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
    from .stopping import HANG_GRACE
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
    from .stopping import HANG_GRACE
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
