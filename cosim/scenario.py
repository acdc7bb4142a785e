"""Loading scenario YAML files: YAML 1.2 style scalars, --set overrides, JSON Schema validation, basic checks.

A Scenario is the validated data plus where it came from; cosim.plan resolves it against the FMUs.
"""
import copy
import json
import math
import re
from pathlib import Path

import jsonschema
import yaml

from .errors import ScenarioError, key_path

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


def parse_yaml(text):
    """Parse YAML text with the scenario rules (YAML 1.2 booleans, exponent floats)."""
    return yaml.load(text, Loader=_Loader)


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
    return key.strip(), parse_yaml(value) if value.strip() else ""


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


_VALIDATOR = None


def schema():
    """The published scenario JSON Schema as a dict."""
    with open(SCHEMA_PATH) as f:
        return json.load(f)


def _validator():
    global _VALIDATOR
    if _VALIDATOR is None:
        _VALIDATOR = jsonschema.Draft202012Validator(schema())
    return _VALIDATOR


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
    errors = [_deepest(e) for e in _validator().iter_errors(data)]
    if errors:
        first = max(errors, key=lambda e: len(e.absolute_path))  # deepest first: it says most
        raise ScenarioError(*_schema_message(first))
    _check_finite(data, [])
    _check_run(data["run"])


def _check_finite(node, path):
    if isinstance(node, dict):
        for k, v in node.items():
            _check_finite(v, path + [k])
    elif isinstance(node, list):
        for i, v in enumerate(node):
            _check_finite(v, path + [i])
    elif isinstance(node, float) and not math.isfinite(node):
        raise ScenarioError(key_path(path), f"{node} is not a finite number")


def is_multiple(value, step):
    """True if value is a positive integer multiple of step within floating-point tolerance."""
    k = value / step
    n = round(k)
    return n >= 1 and abs(k - n) <= 1e-9 * max(1.0, n)


def _check_run(run):
    start = run.get("start", 0.0)
    stop, step = run["stop"], run["step"]
    if step <= 0:
        raise ScenarioError("run.step", f"must be > 0, got {step}")
    if stop <= start:
        raise ScenarioError("run.stop", f"must be > run.start ({start}), got {stop}")
    if not is_multiple(stop - start, step):
        raise ScenarioError("run.stop", f"run.stop - run.start ({stop - start:g}) must be an integer multiple "
                                        f"of run.step ({step})")
    interval = run.get("output_interval", step)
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
    try:
        data = parse_yaml(path.read_text())
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        raise ScenarioError(None, f"{path.name}: invalid YAML{where}: {getattr(e, 'problem', None) or e}") from None
    return from_dict(data, path=path, overrides=overrides)
