"""Property-based: `python -m cosim validate` on generated input exits 0 or 2, never with a traceback.

Three sources: scenarios generated from the published JSON Schema (cosim/scenario.schema.json, by the small
schema-to-strategy translation below), byte-level mutations of the shipped scenario files, and --set strings
whose keys are the dotted paths the schema describes.
cosim.apps.cli.main runs in this process, so any exception that escapes it fails the test with its traceback.
A fourth test runs 30 short runs with --set strings (exit 0, 1 or 2). The example counts are fixed and
derandomized, so CI runs the same bounded set.
"""
import re
import shutil
import tempfile
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import cosim.apps.cli
from cosim.scenario import schema

SCENARIOS = Path(cosim.apps.cli.__file__).resolve().parents[1] / "scenarios"
SHIPPED = sorted(p for p in SCENARIOS.glob("*.yaml") if p.name not in ("report.yaml", "accuracy.yaml"))   # specs
SCHEMA = schema()
WORK = Path(tempfile.mkdtemp(prefix="cosim-fuzz-"))
shutil.copy(SCENARIOS / "tire_steer_rate.csv", WORK)
FUZZ = settings(max_examples=150, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])


def _shipped_values(pattern):
    """Distinct strings in the shipped scenarios matching `pattern` (to get past the first checks more often)."""
    found = set()
    for p in SHIPPED:
        found.update(re.findall(pattern, p.read_text()))
    return sorted(found)


REFS = _shipped_values(r"\b[a-z_0-9]+\.[a-z_]+[a-z_0-9]*\b")
TEXT = st.text(max_size=12)
NUMBER = st.one_of(st.floats(allow_nan=False, allow_infinity=False), st.integers(-10 ** 6, 10 ** 6),
                   st.sampled_from([0, 1, -1, 0.001, 20.0, 1e-12, 1e300, 2 ** 70]))
HINTS = {  # property name -> values (real names mixed with random ones)
    "block": st.sampled_from(["SteeringColumn", "LuGreTire", "EpsEcu"]) | TEXT,
    "fmu": st.sampled_from(["missing.fmu", "tire_steer_rate.csv", "."]) | TEXT,
    "file": st.sampled_from(["tire_steer_rate.csv", "missing.csv", "."]),
    "function": st.sampled_from(["models.ecu:design_parameters", "models.ecu:no_such_hook",
                                 "no_such_module_13:f"]),   # never a random importable callable
    "ref": st.sampled_from(REFS) | st.from_regex(r"[a-z]{1,6}\.[a-z_]{1,8}", fullmatch=True),
    "stop": st.sampled_from([0.01, 0.5, 20.0]) | NUMBER,
    "step": st.sampled_from([0.001, 0.0005]) | NUMBER,
    "component": st.sampled_from(["column", "ecu", "tire"]) | st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,8}", fullmatch=True),
}


def _resolve(ref):
    node = SCHEMA
    for part in ref.lstrip("#/").split("/"):
        node = node[part]
    return node, ref.rsplit("/", 1)[-1]


def _branch(base, branch):
    """An object schema for one if/then branch of `base` (the branch whose `if` fixes one property to a const)."""
    (key, condition), = branch["if"]["properties"].items()
    then = branch["then"]
    properties = dict(base.get("properties", {}))
    properties.update({k: v for k, v in then.get("properties", {}).items() if v is not True})
    properties[key] = {"enum": condition["enum"]} if "enum" in condition else {"const": condition["const"]}
    return {"type": "object", "properties": properties, "additionalProperties": False,
            "required": sorted(set(base.get("required", [])) | set(then.get("required", [])) | {key})}


def strategy(node, name=None):
    """A hypothesis strategy for values of the JSON Schema `node` (the subset the scenario schema uses)."""
    if node is True or node == {}:
        return st.one_of(TEXT, NUMBER, st.booleans())
    if "$ref" in node:
        target, def_name = _resolve(node["$ref"])
        return strategy(target, def_name if def_name in HINTS else name)
    if name in HINTS and node.get("type") in ("string", "number"):
        return HINTS[name]
    if "const" in node:
        return st.just(node["const"])
    if "enum" in node:
        return st.sampled_from(node["enum"])
    if "oneOf" in node:
        return st.one_of([strategy(s, name) for s in node["oneOf"]])
    if "allOf" in node:
        return st.sampled_from(node["allOf"]).flatmap(lambda b: strategy(_branch(node, b), name))
    kind = node.get("type")
    if isinstance(kind, list):
        return st.one_of([strategy(dict(node, type=k), name) for k in kind])
    if kind == "object":
        return _object(node)
    if kind == "array":
        return st.lists(strategy(node.get("items", True), name), min_size=node.get("minItems", 0),
                        max_size=node.get("maxItems", 3))
    if kind == "number" and ("minimum" in node or "exclusiveMinimum" in node):
        low = node.get("minimum", node.get("exclusiveMinimum"))
        return st.floats(min_value=low, exclude_min="exclusiveMinimum" in node, allow_infinity=False) | NUMBER
    if kind == "number":
        return NUMBER
    if kind == "integer":
        return st.integers(-5, 300)
    if kind == "boolean":
        return st.booleans()
    if kind == "string":
        return st.from_regex(node["pattern"], fullmatch=True) if "pattern" in node else TEXT
    return st.nothing()


def _object(node):
    properties = node.get("properties", {})
    extra = node.get("additionalProperties", True)
    if not properties:   # a map: names -> values
        keys = HINTS["component"] if "propertyNames" in node else TEXT
        values = strategy(extra) if isinstance(extra, dict) else st.one_of(TEXT, NUMBER)
        return st.dictionaries(keys, values, min_size=node.get("minProperties", 0), max_size=3)
    choices = [alt["required"] for alt in node.get("anyOf", []) if "required" in alt] or [[]]

    def build(chosen):
        required = set(node.get("required", [])) | set(chosen)
        return st.fixed_dictionaries({k: strategy(properties[k], k) for k in sorted(required)},
                                     optional={k: strategy(v, k) for k, v in properties.items() if k not in required})
    return st.sampled_from(choices).flatmap(build)


def _validate(text, *sets):
    path = WORK / "scenario.yaml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8", "surrogatepass"))
    code = cosim.apps.cli.main(["validate", str(path), *[a for s in sets for a in ("--set", s)]])
    assert code in (0, 2)


@FUZZ
@given(strategy(SCHEMA))
def test_scenarios_from_the_schema(capsys, data):
    _validate(yaml.safe_dump(data, allow_unicode=True))
    capsys.readouterr()


TOKENS = [": ", "- ", "[", "]", "{", "}", "&a ", "*a", "<<: *a", "!!binary ", "!!set ", "!!python/name:os.system",
          "\t", "? ", "1e999", "-1", "nan", ".inf", "null", "~", "'", '"', "\n", "    ", "0x1F", "2024-01-01",
          "1" + "0" * 40, "3: x", "run: {}", "\ufeff", "\x00"]
MUTATION = st.tuples(st.sampled_from(["insert", "delete", "duplicate_line", "raw_byte"]),
                     st.floats(0, 1), st.sampled_from(TOKENS), st.integers(1, 40))


def _mutate(text, mutations):
    data = text.encode()
    for op, where, token, size in mutations:
        i = int(where * len(data))
        if op == "insert":
            data = data[:i] + token.encode() + data[i:]
        elif op == "delete":
            data = data[:i] + data[i + size:]
        elif op == "duplicate_line":
            start = data.rfind(b"\n", 0, i) + 1
            end = data.find(b"\n", i)
            end = len(data) if end < 0 else end + 1
            data = data[:end] + data[start:end] + data[end:]
        else:
            data = data[:i] + bytes([0x80 + size]) + data[i:]
    return data


@FUZZ
@given(st.sampled_from(SHIPPED), st.lists(MUTATION, min_size=1, max_size=4))
def test_mutations_of_the_shipped_scenarios(capsys, source, mutations):
    _validate(_mutate(source.read_text(), mutations))
    capsys.readouterr()


def schema_keys(node, prefix="", depth=0):
    """Every dotted --set key the JSON Schema describes (maps of names get the shipped component names, lists
    their first and a missing index)."""
    if node is True or depth > 12:
        return []
    if "$ref" in node:
        return schema_keys(_resolve(node["$ref"])[0], prefix, depth + 1)
    keys = [prefix] if prefix else []
    for alternative in node.get("oneOf", []) + node.get("anyOf", []):
        keys += schema_keys(alternative, prefix, depth + 1)
    for branch in node.get("allOf", []):
        keys += schema_keys(branch.get("then", True), prefix, depth + 1)
    for name, sub in node.get("properties", {}).items():
        keys += schema_keys(sub, f"{prefix}.{name}" if prefix else name, depth + 1)
    extra = node.get("additionalProperties")
    if isinstance(extra, dict) and not node.get("properties"):
        for name in ("column", "ecu", "tire", "Jv", "mode", "K[3]"):
            keys += schema_keys(extra, f"{prefix}.{name}", depth + 1)
    if node.get("type") == "array":
        keys += [f"{prefix}[0]", f"{prefix}.9"] + schema_keys(node.get("items", True), f"{prefix}[0]", depth + 1)
    return keys


KEYS = sorted(set(schema_keys(SCHEMA)))
VALUES = st.one_of(st.sampled_from(TOKENS), TEXT, NUMBER.map(repr), st.lists(st.sampled_from(TOKENS), max_size=4)
                   .map("".join))
SET = st.one_of(st.builds(lambda k, v: f"{k}={v}", st.sampled_from(KEYS), VALUES),
                st.builds(lambda k, v: f"{k}={v}", TEXT, VALUES), TEXT)


@FUZZ
@given(st.sampled_from(SHIPPED), st.lists(SET, min_size=1, max_size=3))
def test_set_strings(capsys, source, sets):
    _validate(source.read_text(), *sets)
    capsys.readouterr()


@settings(FUZZ, max_examples=30)
@given(st.sampled_from(SHIPPED), st.lists(st.builds(lambda k, v: f"{k}={v}", st.sampled_from(KEYS), VALUES),
                                          max_size=1))
def test_short_runs_with_set_strings(capsys, source, sets):
    """`run` (0, 1 for a failed run, or 2), 20 steps: the last --set values bound the run."""
    path = WORK / "scenario.yaml"
    path.write_text(source.read_text())
    bounds = ["run.start=0", "run.stop=0.02", "run.step=0.001", "run.output_interval=0.001"]
    argv = ["run", str(path), "--out", str(WORK / "out"), "--quiet", "--no-plots"]
    code = cosim.apps.cli.main(argv + [a for s in list(sets) + bounds for a in ("--set", s)])
    assert code in (0, 1, 2)
    capsys.readouterr()


def teardown_module():
    shutil.rmtree(WORK, ignore_errors=True)
