"""A sweep's cases made self-contained on the client (every file a case names put into a content-addressed
bundle, sent once to every worker) and one case run on a worker (cosim.apps.sweep)."""
import copy
import hashlib
import json
import math
import os
import shutil
import sys
import tempfile
import time as clock
from pathlib import Path

from ..errors import ScenarioError


# --- making cases self-contained (on the client) ------------------------------------------------------------------

PYPROJECT = """# the block registry of a sweep's bundle (cosim.apps.sweep): contracts and design hooks travel with the cases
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
        from .. import registry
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
        from ..blocks import built_block_path
        args = (spec["block"], spec.get("backend"), spec.get("fmi_version"))
        if ("built", args, base_dir) not in self._done:
            self._done["built", args, base_dir] = built_block_path(*args, key, base_dir)
        return self._done["built", args, base_dir]

    def add_hook(self, function, base_dir, key):
        """The design hook's own source: its top-level package (or, for a plain module, the .py files beside it,
        what cosim.memo hashes) when it lies under the scenario's folder or the registry's python_path; a hook
        from an installed package is left to the workers' installation."""
        import importlib.util
        from .. import registry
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
    from .. import registry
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
    from ..plan import build_plan
    from ..scenario import apply_overrides, validate_data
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
                from ..scenario import Scenario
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
    from ..master import simulate
    from ..plan import build_plan
    from ..results import write_all
    from ..scenario import from_dict
    from ..stopping import StopRequest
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


