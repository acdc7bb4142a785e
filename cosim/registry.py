"""The block registry: which blocks exist, where their contracts and built FMUs live, and what a project's own
implementation of a block offers beyond its contract.

cosim knows no folder of any project. Blocks come from, in this order:

1. a registry injected from Python (use(...));
2. a project folder's pyproject.toml with a [tool.cosim.blocks] table, looked up in the scenario's folder, then
   in the working directory, and never in a parent of either: a table in a parent folder (another user's, on a
   shared machine) does not decide which FMU a scenario loads;
3. the installed distributions that register blocks under the entry point group `cosim.blocks`: each entry
   point is a callable returning a table with the keys below and `root`, the folder its relative paths start
   from. Several installed distributions are merged; a block two of them register is an error naming both.

A project table replaces the installed registries (an explicit override). Its keys:

    [tool.cosim.blocks]
    contracts = "blocks/contracts"          # folder of <Block>.yaml port contracts (and cases/<Block>/)
    fmus = "out/fmus"                       # root of the built block FMUs
    contracts_env = "MY_CONTRACTS_DIR"      # optional: environment variables that replace the two folders
    fmus_env = "MY_FMU_DIR"
    python_path = ["."]                     # put on sys.path while a design hook is imported
    default_backend = "native"
    build_command = "make fmus"             # optional: named when a built block is missing
    build = "pkg.builder:build"             # optional: callable(out_dir) that builds the FMUs; `cosim build`
                                            # calls it, and a registry with build_on_first_use = true calls it
                                            # when a built block is missing
    scenarios = "examples"                  # optional: scenarios run by name (`cosim run NAME`), `cosim examples`
    [tool.cosim.blocks.backends]            # backend -> FMU path under `fmus` and the FMI versions built
    native = {path = "native/fmi{fmi_version}/{block}.fmu", fmi_versions = [2, 3]}
    [tool.cosim.blocks.implementations]     # optional: what the project's own FMU of a block offers beyond
    MyEcu = {design_hook = "pkg.design:gains", design_selector = "mode"}   # its contract (see Implementation)

Paths are relative to that pyproject.toml (an entry point's: to its `root`).
"""
import os
import re
import string
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path

from .errors import ScenarioError


@dataclass
class Backend:
    path: str                  # pattern with {block} and {fmi_version}, relative to Registry.fmu_dir
    fmi_versions: tuple = (2,)


@dataclass
class Implementation:
    """What the project's own FMU of a block offers that the block's contract does not say.

    design_hook: 'module:function' that a component's `design: {args}` calls when it names no function;
    design_selector: the Enumeration parameter whose item names select the design an equivalence case of
    `certify` is of (an FMU without it is certified on the designs given with --design only);
    sampling_parameter: an Enumeration parameter with the items start_of_step and end_of_step, telling the FMU
    when the inputs of a step were sampled; the master sets it from how it exchanges the component (see
    cosim.plan, `sampling`) unless the scenario does."""
    design_hook: str = None
    design_selector: str = None
    sampling_parameter: str = None


@dataclass
class Registry:
    """One project's or one distribution's blocks (a Merged registry combines several)."""
    contracts_dir: Path
    fmu_dir: Path
    backends: dict = field(default_factory=dict)   # name -> Backend
    default_backend: str = None
    python_path: list = field(default_factory=list)
    build_command: str = None  # how the project builds its blocks, named when one is missing
    source: str = "python"     # where it was configured, for messages
    implementations: dict = field(default_factory=dict)   # block -> Implementation
    build: str = None          # 'module:callable' building the FMUs into a folder (cosim build)
    build_on_first_use: bool = False
    scenarios_dir: Path = None  # scenarios run by name

    @property
    def parts(self):
        """The registries this one is made of (itself)."""
        return [self]

    def built_path(self, block, backend, fmi_version):
        """Path of a built block FMU; fmi_version None means the backend's first version."""
        b = self.backends[backend]
        return self.fmu_dir / b.path.format(block=block, fmi_version=fmi_version or b.fmi_versions[0])


@dataclass
class Merged:
    """The installed distributions' registries, searched in turn (cosim.blocks finds which one has a block)."""
    parts: list

    @property
    def source(self):
        return " and ".join(p.source for p in self.parts)

    @property
    def python_path(self):
        return [path for p in self.parts for path in p.python_path]

    @property
    def implementations(self):
        return {block: i for p in self.parts for block, i in p.implementations.items()}


_INJECTED = None


def use(registry):
    """Use `registry` for every later lookup (None: discover from pyproject.toml again)."""
    global _INJECTED
    _INJECTED = registry


_PARSED = {}  # (path, mtime, size) -> parsed pyproject.toml: a scenario's checks look the registry up per component
KEYS = {"contracts": str, "fmus": str, "contracts_env": str, "fmus_env": str, "python_path": list,
        "default_backend": str, "build_command": str, "backends": dict, "implementations": dict, "build": str,
        "build_on_first_use": bool, "scenarios": str}
CALLABLE = r"[A-Za-z_][A-Za-z0-9_.]*:[A-Za-z_][A-Za-z0-9_]*"
ENTRY_POINTS = "cosim.blocks"
PATTERN_FIELDS = ("block", "fmi_version")   # the only replacement fields of a backend's path pattern
FMI_VERSIONS = (2, 3)


def _parsed(path):
    stat = path.stat()
    stamp = (str(path), stat.st_mtime_ns, stat.st_size)
    if stamp not in _PARSED:
        try:
            text = path.read_bytes().decode("utf-8")
        except UnicodeDecodeError as e:
            raise ScenarioError(str(path), f"is not UTF-8 text (byte 0x{e.object[e.start]:02x} at offset "
                                           f"{e.start})") from None
        except OSError as e:
            raise ScenarioError(str(path), f"cannot read: {e.strerror}") from None
        try:
            _PARSED[stamp] = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise ScenarioError(str(path), f"invalid TOML: {e}") from None
        except RecursionError:
            raise ScenarioError(str(path), "invalid TOML: nested too deeply") from None
    return _PARSED[stamp]


def _table(data, path):
    """The [tool.cosim.blocks] table of a parsed pyproject.toml, or None; a non-table on the way is an error."""
    node = data
    for i, part in enumerate(("tool", "cosim", "blocks")):
        node = node.get(part) if isinstance(node, dict) else None
        if node is None:
            return None
        if not isinstance(node, dict):
            raise ScenarioError(f"{path} [{'.'.join(('tool', 'cosim', 'blocks')[:i + 1])}]",
                                f"must be a table, got {type(node).__name__} {node!r}"[:200])
    return node


def check_pattern(pattern, where):
    """A backend path pattern may use {block} and {fmi_version} only, with no format spec, conversion,
    attribute or index (a pattern is data, never evaluated)."""
    try:
        parsed = list(string.Formatter().parse(pattern))
    except ValueError as e:
        raise ScenarioError(where, f"path pattern {pattern!r} is malformed ({e}); use {{block}} and "
                                   f"{{fmi_version}}, and {{{{ }}}} for literal braces") from None
    for _, field_name, spec, conversion in parsed:
        if field_name is None:
            continue
        if field_name not in PATTERN_FIELDS or spec or conversion:
            shown = "{" + field_name + (f"!{conversion}" if conversion else "") + (f":{spec}" if spec else "") + "}"
            raise ScenarioError(where, f"path pattern {pattern!r}: {shown} is not allowed; the only fields are "
                                       f"{{block}} and {{fmi_version}}")


def _check_table(table, where):
    """Types and values of every key of a [tool.cosim.blocks] table; each problem names its key."""
    for key, value in table.items():
        if key not in KEYS:
            raise ScenarioError(f"{where} {key}", f"unknown key (allowed: {', '.join(KEYS)})")
        if not isinstance(value, KEYS[key]):
            raise ScenarioError(f"{where} {key}", f"must be a {KEYS[key].__name__.replace('str', 'string')}, "
                                                  f"got {type(value).__name__}")
    for i, p in enumerate(table.get("python_path", [])):
        if not isinstance(p, str):
            raise ScenarioError(f"{where} python_path[{i}]", f"must be a string (a folder), got {type(p).__name__}")
    for name, spec in table.get("backends", {}).items():
        key = f"{where} backends.{name}"
        if not isinstance(spec, dict) or not isinstance(spec.get("path"), str):
            raise ScenarioError(key, "needs path = \"<pattern with {block} and {fmi_version}>\"")
        unknown = sorted(set(spec) - {"path", "fmi_versions"})
        if unknown:
            raise ScenarioError(f"{key}.{unknown[0]}", "unknown key (allowed: path, fmi_versions)")
        check_pattern(spec["path"], f"{key}.path")
        versions = spec.get("fmi_versions", [2])
        if (not isinstance(versions, list) or not versions
                or any(isinstance(v, bool) or v not in FMI_VERSIONS for v in versions)):
            raise ScenarioError(f"{key}.fmi_versions", f"must be a non-empty list of FMI versions "
                                                       f"{' and '.join(map(str, FMI_VERSIONS))}, got {versions!r}"[:200])


def _from_pyproject(path):
    table = _table(_parsed(path), path)
    if table is None:
        return None
    return from_table(table, path.parent, f"{path} [tool.cosim.blocks]")


def from_table(table, root, where):
    """A Registry from a [tool.cosim.blocks]-style table whose relative paths start at `root`; errors name
    `where` and the key."""
    root = Path(root)
    _check_table(table, where)

    replaced = set()

    def folder(key):
        env = table.get(f"{key}_env")
        if env and os.environ.get(env):
            replaced.add(key)
            return Path(os.environ[env])
        if key not in table:
            raise ScenarioError(where, f"missing key '{key}'")
        return root / table[key]
    backends = {name: Backend(path=spec["path"], fmi_versions=tuple(spec.get("fmi_versions", [2])))
                for name, spec in table.get("backends", {}).items()}
    default = table.get("default_backend", next(iter(backends), None))
    if default is not None and default not in backends:
        raise ScenarioError(where, f"default_backend '{default}' is not one of the backends ({', '.join(backends)})")
    implementations = {}
    for block, spec in table.get("implementations", {}).items():
        keys = {f.name for f in fields(Implementation)}
        if not isinstance(spec, dict) or set(spec) - keys or not all(isinstance(v, str) for v in spec.values()):
            raise ScenarioError(f"{where} implementations.{block}", f"expected a table of strings with keys "
                                                                     f"{', '.join(sorted(keys))}")
        hook = spec.get("design_hook")
        if hook is not None and not re.fullmatch(CALLABLE, hook):
            raise ScenarioError(f"{where} implementations.{block}.design_hook",
                                f"expected 'package.module:callable', got '{hook}'")
        implementations[block] = Implementation(**spec)
    if "build" in table and not re.fullmatch(CALLABLE, table["build"]):
        raise ScenarioError(f"{where} build", f"expected 'package.module:callable', got '{table['build']}'")
    contracts_dir, fmu_dir = folder("contracts"), folder("fmus")
    return Registry(contracts_dir=contracts_dir, fmu_dir=fmu_dir, backends=backends,
                    default_backend=default, python_path=[root / p for p in table.get("python_path", [])],
                    build_command=table.get("build_command"), source=where, implementations=implementations,
                    build=table.get("build"),   # never into a folder an environment variable names instead
                    build_on_first_use=table.get("build_on_first_use", False) and "fmus" not in replaced,
                    scenarios_dir=root / table["scenarios"] if "scenarios" in table else None)


def project(base_dir=None):
    """The registry of the pyproject.toml in base_dir, else in the working directory (no parent), or None."""
    for folder in dict.fromkeys(([Path(base_dir).resolve()] if base_dir else []) + [Path.cwd().resolve()]):
        candidate = folder / "pyproject.toml"
        if candidate.is_file():
            found = _from_pyproject(candidate)
            if found is not None:
                return found
    return None


_INSTALLED = []   # [[(where, table, root)] of the installed distributions], read once per process


def installed():
    """The installed distributions' registries merged (entry point group cosim.blocks), or None. Their tables
    are read once per process; the registries are made from them at each call (the *_env variables count)."""
    if not _INSTALLED:
        from importlib.metadata import entry_points
        tables = []
        for ep in sorted(entry_points(group=ENTRY_POINTS), key=lambda e: e.name):
            where = f"entry point {ENTRY_POINTS}:{ep.name} ({ep.value})"
            try:
                table = dict(ep.load()())
            except Exception as e:   # a broken distribution must not take every run with it
                raise ScenarioError(where, f"failed: {type(e).__name__}: {e}") from None
            root = table.pop("root", None)
            if root is None:
                raise ScenarioError(where, "returned no 'root' (the folder its paths start from)")
            tables.append((where, table, root))
        _INSTALLED.append(tables)
    parts = [from_table(table, root, where) for where, table, root in _INSTALLED[0]]
    return Merged(parts) if parts else None


def build(part, say=None):
    """Build one registry's FMUs into its fmus folder with its `build` callable; returns the problems found.
    The build goes to a folder beside it, renamed into place under a lock, so that concurrent processes (sweep
    workers) never see half a build and build it once."""
    import fcntl
    import importlib
    import shutil
    import sys
    import tempfile
    if not part.build:
        raise ScenarioError("build", f"{part.source} declares no build (a 'module:callable')")
    say = say or (lambda line: print(line, file=sys.stderr))
    module_name, _, name = part.build.partition(":")
    function = getattr(importlib.import_module(module_name), name)
    target = Path(part.fmu_dir)
    target.parent.mkdir(parents=True, exist_ok=True)
    with open(target.parent / f".{target.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        work = Path(tempfile.mkdtemp(prefix=f".{target.name}-", dir=target.parent))
        try:
            problems = function(work, say=say)
            if target.exists():
                shutil.rmtree(target)
            work.replace(target)
        finally:
            shutil.rmtree(work, ignore_errors=True)
    return problems


def ensure_built(part, path, key, block):
    """`path` (the built `block` of the registry `part`) exists, built now if the registry builds on first use;
    else a ScenarioError naming `key` and how to build it."""
    path = Path(path)
    if path.is_file():
        return
    if part.build and part.build_on_first_use:
        import sys
        import time
        t0 = time.perf_counter()
        print(f"note: building the FMUs of {part.source} into {part.fmu_dir} (first use) ...", file=sys.stderr)
        problems = build(part, say=lambda line: None if line.endswith("no problems") else print(line, file=sys.stderr))
        print(f"note: built in {time.perf_counter() - t0:.1f} s" + (f", {problems} problems" if problems else ""),
              file=sys.stderr)
        if path.is_file():
            return
    raise ScenarioError(key, f"built block {block} not found at {path}"
                        + (f"; run `{part.build_command}`" if part.build_command else ""))


def registry(base_dir=None):
    """The injected registry, else the project table of base_dir or the cwd, else the installed ones, or None."""
    if _INJECTED is not None:
        return _INJECTED
    return project(base_dir) or installed()


def required(key, base_dir=None):
    """The registry, or a ScenarioError naming `key` when no project or installed distribution declares blocks."""
    found = registry(base_dir)
    if found is None:
        raise ScenarioError(key, "no block registry: block: components need an installed distribution that "
                                 "registers blocks (entry point group cosim.blocks), or a pyproject.toml with a "
                                 "[tool.cosim.blocks] table in the scenario's folder or the working directory "
                                 "(or cosim.registry.use(...))")
    return found
