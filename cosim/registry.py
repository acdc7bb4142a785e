"""The block registry: where block contracts and built block FMUs live, injected by the project using cosim.

cosim knows no folder of any project. A project declares its blocks in its pyproject.toml:

    [tool.cosim.blocks]
    contracts = "blocks/contracts"          # folder of <Block>.yaml port contracts
    fmus = "out/fmus"                       # root of the built block FMUs
    contracts_env = "MY_CONTRACTS_DIR"      # optional: environment variables that replace the two folders
    fmus_env = "MY_FMU_DIR"
    python_path = ["."]                     # put on sys.path while a design hook is imported
    default_backend = "native"
    build_command = "make fmus"             # optional: named when a built block is missing
    [tool.cosim.blocks.backends]            # backend -> FMU path under `fmus` and the FMI versions built
    native = {path = "native/fmi{fmi_version}/{block}.fmu", fmi_versions = [2, 3]}
    [tool.cosim.blocks.implementations]     # optional: what the project's own FMU of a block offers beyond
    MyEcu = {design_hook = "pkg.design:gains", design_selector = "mode"}   # its contract (see Implementation)

Paths are relative to that pyproject.toml. The registry is found from the scenario's folder, then from the
working directory, walking up to the first pyproject.toml with a [tool.cosim.blocks] table; use(registry)
injects one from Python instead.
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
    contracts_dir: Path
    fmu_dir: Path
    backends: dict = field(default_factory=dict)   # name -> Backend
    default_backend: str = None
    python_path: list = field(default_factory=list)
    build_command: str = None  # how the project builds its blocks, named when one is missing
    source: str = "python"     # where it was configured, for messages
    implementations: dict = field(default_factory=dict)   # block -> Implementation

    def built_path(self, block, backend, fmi_version):
        """Path of a built block FMU; fmi_version None means the backend's first version."""
        b = self.backends[backend]
        return self.fmu_dir / b.path.format(block=block, fmi_version=fmi_version or b.fmi_versions[0])


_INJECTED = None


def use(registry):
    """Use `registry` for every later lookup (None: discover from pyproject.toml again)."""
    global _INJECTED
    _INJECTED = registry


_PARSED = {}  # (path, mtime, size) -> parsed pyproject.toml: a scenario's checks look the registry up per component
KEYS = {"contracts": str, "fmus": str, "contracts_env": str, "fmus_env": str, "python_path": list,
        "default_backend": str, "build_command": str, "backends": dict, "implementations": dict}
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
    root = path.parent
    where = f"{path} [tool.cosim.blocks]"
    _check_table(table, where)

    def folder(key):
        env = table.get(f"{key}_env")
        if env and os.environ.get(env):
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
        if hook is not None and not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.]*:[A-Za-z_][A-Za-z0-9_]*", hook):
            raise ScenarioError(f"{where} implementations.{block}.design_hook",
                                f"expected 'package.module:callable', got '{hook}'")
        implementations[block] = Implementation(**spec)
    return Registry(contracts_dir=folder("contracts"), fmu_dir=folder("fmus"), backends=backends,
                    default_backend=default, python_path=[root / p for p in table.get("python_path", [])],
                    build_command=table.get("build_command"), source=where, implementations=implementations)


def registry(base_dir=None):
    """The injected registry, else the one of the first pyproject.toml up from base_dir or the cwd, else None."""
    if _INJECTED is not None:
        return _INJECTED
    for start in ([Path(base_dir)] if base_dir else []) + [Path.cwd()]:
        for folder in [start.resolve(), *start.resolve().parents]:
            candidate = folder / "pyproject.toml"
            if candidate.is_file():
                found = _from_pyproject(candidate)
                if found is not None:
                    return found
    return None


def required(key, base_dir=None):
    """The registry, or a ScenarioError naming `key` when no project declares blocks."""
    found = registry(base_dir)
    if found is None:
        raise ScenarioError(key, "no block registry: block: components need a pyproject.toml with a "
                                 "[tool.cosim.blocks] table in the scenario's folder, the working directory or "
                                 "a parent of either (or cosim.registry.use(...))")
    return found
