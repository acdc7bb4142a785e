"""Loading scenario YAML files: YAML 1.2 style scalars, --set overrides, JSON Schema validation, basic checks.

A Scenario is the validated data plus where it came from; cosim.plan resolves it against the FMUs.
"""
import copy
import json
import math
import re
from pathlib import Path

import yaml

from .algorithms import ALGORITHMS
from .errors import ScenarioError, key_path
from .rates import is_multiple

SCHEMA_PATH = Path(__file__).resolve().parent / "scenario.schema.json"
DEFAULT_ALGORITHM = "gauss_seidel"


class _Loader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2 booleans (only true/false; `off`, `no` stay strings) and floats like 1e-3."""


_Loader.yaml_implicit_resolvers = {
    first: [(tag, regexp) for tag, regexp in resolvers if tag != "tag:yaml.org,2002:bool"]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_Loader.add_implicit_resolver("tag:yaml.org,2002:bool", re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$"),
                              list("tTfF"))
_Loader.add_implicit_resolver("tag:yaml.org,2002:float",
                              re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
                              list("-+0123456789."))


MAX_DEPTH = 64            # nesting levels of mappings and lists
MAX_NODES = 100_000       # nodes after expanding aliases (a scenario has a few hundred)
PLAIN_TAGS = {f"tag:yaml.org,2002:{t}" for t in ("str", "int", "float", "bool", "null", "map", "seq")}
MERGE_TAG = "tag:yaml.org,2002:merge"


class YamlRefused(Exception):
    """A YAML document outside the scenario subset; key path and message."""

    def __init__(self, path, message):
        self.path, self.message = path, message
        super().__init__(message)


def _check_depth(loader):
    """Refuse nesting deeper than MAX_DEPTH from the event stream, before the (recursive) composer runs."""
    depth = 0
    while loader.check_event():
        event = loader.get_event()
        if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
            depth += 1
            if depth > MAX_DEPTH:
                mark = event.start_mark
                raise YamlRefused([], f"nested deeper than {MAX_DEPTH} levels (line {mark.line + 1})")
        elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
            depth -= 1


def _check_nodes(root):
    """Plain tags only, string keys, no duplicate keys, at most MAX_NODES nodes with aliases expanded."""
    sizes = {}

    def size(node):  # expanded size, memoized per node: linear in the document even for alias bombs
        if id(node) not in sizes:
            if isinstance(node, yaml.MappingNode):
                sizes[id(node)] = 1 + sum(size(k) + size(v) for k, v in node.value)
            elif isinstance(node, yaml.SequenceNode):
                sizes[id(node)] = 1 + sum(size(v) for v in node.value)
            else:
                sizes[id(node)] = 1
        return sizes[id(node)]

    if size(root) > MAX_NODES:
        raise YamlRefused([], f"expands to {size(root)} nodes (aliases included), more than the limit {MAX_NODES}")
    seen = set()

    def walk(node, path):
        if id(node) in seen:  # an alias of a node already checked
            return
        seen.add(id(node))
        if node.tag not in PLAIN_TAGS:
            kind = node.tag.replace("tag:yaml.org,2002:", "!!")
            raise YamlRefused(path, f"{kind} values are not supported (use strings, numbers, true/false, "
                                    f"lists and mappings)")
        if isinstance(node, yaml.SequenceNode):
            for i, item in enumerate(node.value):
                walk(item, path + [i])
        elif isinstance(node, yaml.MappingNode):
            keys = set()
            for k, v in node.value:
                if k.tag == MERGE_TAG:
                    walk(v, path)
                    continue
                if k.tag != "tag:yaml.org,2002:str":
                    kind = k.tag.replace("tag:yaml.org,2002:", "")
                    shown = k.value if isinstance(k, yaml.ScalarNode) else "a " + kind
                    raise YamlRefused(path + [str(shown)], f"keys must be strings, got {kind} key {shown!r} "
                                                           f"(quote it)")
                if k.value in keys:
                    raise YamlRefused(path + [k.value], f"duplicate key (line {k.start_mark.line + 1})")
                keys.add(k.value)
                walk(v, path + [k.value])

    walk(root, [])


def parse_yaml(text, key=None, prefix=None):
    """Parse YAML text with the scenario rules (YAML 1.2 booleans, exponent floats, MAX_DEPTH, MAX_NODES,
    plain tags, string keys, no duplicate keys). Raises ScenarioError naming the key path (after `prefix`, the
    key of a --set value) and `key`, the source."""
    try:
        loader = _Loader(text)
        try:
            _check_depth(loader)
            loader = _Loader(text)
            node = loader.get_single_node()
            if node is None:
                return None
            _check_nodes(node)
            return loader.construct_document(node)
        finally:
            loader.dispose()
    except YamlRefused as e:
        where = ".".join(p for p in (prefix, key_path(e.path)) if p)
        raise ScenarioError(where or key, e.message + (f" (in {key})" if where and key else "")) from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        raise ScenarioError(key, f"invalid YAML{where}: {getattr(e, 'problem', None) or e}") from None


class Scenario:
    """A validated scenario.

    Attributes: data (the scenario as dicts/lists), path (the YAML file or None), base_dir (paths in the
    scenario are relative to it), name (scenario name, default the file stem).
    """

    def __init__(self, data, path=None, base_dir=None):
        self.data = data
        self.path = Path(path).resolve() if path else None
        self.base_dir = Path(base_dir).resolve() if base_dir else (self.path.parent if self.path else Path.cwd())
        self.name = data.get("name") or (self.path.stem if self.path else "scenario")

    @property
    def run(self):
        return self.data["run"]


NAME_MAPS = ("parameters", "start", "ports", "args")  # below these the rest of a key is one name (may hold . [ ])


def parse_override(text):
    """'KEY=VALUE' -> (KEY, value parsed as YAML)."""
    if "=" not in text:
        raise ScenarioError("--set", f"expected KEY=VALUE, got '{text}'")
    key, value = text.split("=", 1)
    return key.strip(), parse_yaml(value, f"--set {key.strip()}", key.strip()) if value.strip() else ""


def _set_key(data, key, value):
    """Set a dotted key: 'run.step', 'connections[2].to' / 'connections.2.to',
    'components.ecu.parameters.K[1]' (names below parameters/start/ports/args are taken whole)."""
    parts = key.split(".")
    node, path, i = data, [], 0
    while i < len(parts):
        piece = parts[i]
        last = i == len(parts) - 1
        if isinstance(node, dict) and path and path[-1] in NAME_MAPS:
            node[".".join(parts[i:])] = value
            return
        index = re.fullmatch(r"(.*?)\[(\d+)\]", piece)
        if isinstance(node, list) and piece.isdigit():
            steps = [int(piece)]
        elif isinstance(node, dict) and index and isinstance(node.get(index.group(1)), list):
            steps = [index.group(1), int(index.group(2))]
        else:
            steps = [piece]
        for j, step in enumerate(steps):
            final = last and j == len(steps) - 1
            if isinstance(step, int):
                if not isinstance(node, list) or step >= len(node):
                    raise ScenarioError(f"--set {key}", f"{key_path(path + [step])} does not exist")
            elif not isinstance(node, dict):
                raise ScenarioError(f"--set {key}", f"{key_path(path) or 'the scenario'} is not a mapping")
            if final:
                node[step] = value
                return
            if isinstance(step, str) and step not in node:
                node[step] = {}
            node = node[step]
            path.append(step)
        i += 1


def apply_overrides(data, overrides):
    """Set dotted keys in a copy of `data`; overrides is {key: value} or a list of 'KEY=VALUE' strings."""
    data = copy.deepcopy(data)
    if not overrides:
        return data
    items = overrides.items() if isinstance(overrides, dict) else [parse_override(o) for o in overrides]
    for key, value in items:
        if not key:
            raise ScenarioError("--set", "empty key")
        _set_key(data, key, value)
    return data


_VALIDATOR = None, None   # (algorithm names, validator)


def schema():
    """The published scenario JSON Schema as a dict, with run.algorithm one of the algorithms registered in
    this process (cosim.algorithms.register; the file lists the built-in ones)."""
    with open(SCHEMA_PATH) as f:
        published = json.load(f)
    published["$defs"]["run"]["properties"]["algorithm"]["enum"] = list(ALGORITHMS)
    return published


def _validator():
    global _VALIDATOR
    names = tuple(ALGORITHMS)
    if _VALIDATOR[0] != names:   # built once, again after an algorithm was registered
        import jsonschema   # here: commands that check no scenario need not import it (40 ms)
        _VALIDATOR = names, jsonschema.Draft202012Validator(schema())
    return _VALIDATOR[1]


def _show(value):
    text = json.dumps(value) if not isinstance(value, str) else repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _schema_message(error):
    """(key path, message) for one jsonschema error."""
    path = list(error.absolute_path)
    v = error.validator
    if v == "required":
        missing = [r for r in error.validator_value if r not in error.instance]
        return key_path(path + [missing[0]]), "required key is missing"
    if v == "additionalProperties":
        allowed = sorted(error.schema.get("properties", {}))
        extra = sorted(set(error.instance) - set(allowed))
        return key_path(path + [extra[0]]), f"unknown key (allowed: {', '.join(allowed)})"
    if "errorMessage" in error.schema:
        if "propertyNames" in error.relative_schema_path:  # a bad key: name the key itself
            path = path + [error.instance]
        return key_path(path), f"{error.schema['errorMessage']}, got {_show(error.instance)}"
    if v == "type":
        types = error.validator_value if isinstance(error.validator_value, list) else [error.validator_value]
        return key_path(path), f"expected {' or '.join(types)}, got {_show(error.instance)}"
    if v == "enum":
        return key_path(path), f"{_show(error.instance)} is not one of {', '.join(map(str, error.validator_value))}"
    return key_path(path), f"{error.message}"


def _deepest(error):
    """The error itself, or the deeper-pathed one among the alternatives of an anyOf/oneOf."""
    best = error
    for sub in error.context or ():
        sub = _deepest(sub)
        if len(sub.absolute_path) > len(best.absolute_path):
            best = sub
    return best


def validate_data(data):
    """Raise ScenarioError for the first schema violation, NaN/inf number or bad run number."""
    if not isinstance(data, dict):
        raise ScenarioError(None, f"a scenario is a mapping, got {_show(data)}")
    _check_plain(data, [])
    errors = [_deepest(e) for e in _validator().iter_errors(data)]
    if errors:
        first = max(errors, key=lambda e: len(e.absolute_path))  # deepest first: it says most
        raise ScenarioError(*_schema_message(first))
    _check_finite(data, [])
    data.setdefault("run", {})
    _check_run(data["run"])


def _check_plain(node, path):
    """Plain data only: string keys, str/number/bool/None leaves, at most MAX_DEPTH levels, numbers a float holds
    (also for dicts given to the Python API and --set values)."""
    if len(path) > MAX_DEPTH:
        raise ScenarioError(key_path(path), f"nested deeper than {MAX_DEPTH} levels")
    if isinstance(node, dict):
        for k, v in node.items():
            if not isinstance(k, str):
                raise ScenarioError(key_path(path + [str(k)]), f"keys must be strings, got {type(k).__name__} "
                                                               f"key {k!r}")
            _check_plain(v, path + [k])
    elif isinstance(node, list):
        for i, v in enumerate(node):
            _check_plain(v, path + [i])
    elif isinstance(node, int) and not isinstance(node, bool):
        if not -2 ** 63 <= node <= 2 ** 64 - 1:   # the range of FMI's Int64 and UInt64 together
            raise ScenarioError(key_path(path), f"{_show(node)} is too large (limits -2**63 .. 2**64 - 1)")
    elif not (node is None or isinstance(node, (str, float, bool))):
        raise ScenarioError(key_path(path), f"{type(node).__name__} values are not supported (use strings, "
                                            f"numbers, true/false, lists and mappings)")


def _check_finite(node, path):
    if isinstance(node, dict):
        for k, v in node.items():
            _check_finite(v, path + [k])
    elif isinstance(node, list):
        for i, v in enumerate(node):
            _check_finite(v, path + [i])
    elif isinstance(node, float) and not math.isfinite(node):
        raise ScenarioError(key_path(path), f"{node} is not a finite number")


MAX_STEPS = 10 ** 9   # macro steps of one run (about 4 hours of master time at 14 us per step)


def _check_run(run):
    """The run numbers the scenario gives; those it leaves out come from the FMUs (cosim.plan) and are checked
    there with check_times."""
    if "step" in run and run["step"] <= 0:
        raise ScenarioError("run.step", f"must be > 0, got {run['step']}")
    if "stop" in run and "step" in run:
        check_times(run.get("start", 0.0), run["stop"], run["step"], run.get("output_interval", run["step"]))


def check_times(start, stop, step, interval):
    """run.stop after run.start, at most MAX_STEPS steps, output_interval a whole number of steps. A stop that
    is not a whole number of steps after the start ends with one shorter step (cosim.plan)."""
    if step <= 0:
        raise ScenarioError("run.step", f"must be > 0, got {step}")
    if stop <= start:
        raise ScenarioError("run.stop", f"must be > run.start ({start}), got {stop}")
    steps = (stop - start) / step
    if not steps <= MAX_STEPS:
        raise ScenarioError("run.step", f"(run.stop - run.start) / run.step = {steps:.3g} steps, more than the "
                                        f"limit {MAX_STEPS:.0e}; raise run.step or shorten the run")
    if interval <= 0 or not is_multiple(interval, step):
        raise ScenarioError("run.output_interval", f"must be an integer multiple of run.step ({step}), got {interval}")


def from_dict(data, base_dir=None, path=None, overrides=None):
    """A Scenario from a dict (overrides applied, then validated)."""
    data = apply_overrides(data, overrides)
    validate_data(data)
    return Scenario(data, path=path, base_dir=base_dir)


def load_scenario(path, overrides=None):
    """Load and validate a scenario YAML file.

    overrides: {dotted key: value} or a list of 'KEY=VALUE' strings (values parsed as YAML), applied before
    validation, e.g. {"run.step": 0.0005, "components.ecu.parameters.mode": "off"}.
    Raises ScenarioError with the key path of the first problem.
    """
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(None, f"scenario file not found: {path}")
    data = parse_yaml(read_text(path, None), path.name)
    return from_dict(data, path=path, overrides=overrides)


def read_text(path, key):
    """The UTF-8 text of a file, or ScenarioError naming `key` and the first bad byte."""
    try:
        return Path(path).read_bytes().decode("utf-8")
    except UnicodeDecodeError as e:
        raise ScenarioError(key, f"{Path(path).name} is not UTF-8 text (byte 0x{e.object[e.start]:02x} at "
                                 f"offset {e.start})") from None
    except OSError as e:
        raise ScenarioError(key, f"cannot read {path}: {e.strerror}") from None
