"""Block port contracts (<contracts_dir>/<Block>.yaml), built-block FMU paths and the drop-in check.

Where contracts and built blocks live is the project's business: see cosim.registry.
"""
import copy
from pathlib import Path

import yaml

from . import registry as registries
from .errors import ScenarioError
from .fmu import read_fmu, type_family
from .units import UnitMismatch, conversion


_PARSED = {}  # (path, mtime, size) -> contract dict: YAML parsing dominated a scenario's checks
SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)   # libyaml's parser when PyYAML has it: 7x faster


def _parsed_contracts(base_dir, key):
    """{block name: the parsed contract, shared: copy before handing it out} (each file parsed once per version)."""
    contracts = {}
    for path in sorted(registries.required(key, base_dir).contracts_dir.glob("*.yaml")):
        stat = path.stat()
        stamp = (str(path), stat.st_mtime_ns, stat.st_size)
        if stamp not in _PARSED:
            with open(path) as f:
                data = yaml.load(f, Loader=SAFE_LOADER) or {}
            data.setdefault("inputs", [])
            data.setdefault("outputs", [])
            _PARSED[stamp] = data
        contracts[_PARSED[stamp].get("block", path.stem)] = _PARSED[stamp]
    return contracts


def load_contracts(base_dir=None, key="block"):
    """{block name: contract dict} of every *.yaml in the registry's contracts folder (each file parsed once
    per version)."""
    return copy.deepcopy(_parsed_contracts(base_dir, key))


def contract(block, key, base_dir=None):
    """The contract of `block`; unknown blocks raise a ScenarioError naming `key`."""
    contracts = _parsed_contracts(base_dir, key)
    if block not in contracts:
        known = ", ".join(sorted(contracts)) or "none"
        folder = registries.required(key, base_dir).contracts_dir
        raise ScenarioError(key, f"unknown block '{block}' (blocks with a contract in {folder}: {known})")
    return copy.deepcopy(contracts[block])


def built_block_path(block, backend, fmi_version, key, base_dir=None):
    """Where the project builds `block` for `backend` (None: its default) and `fmi_version` (None: the first)."""
    reg = registries.required(key, base_dir)
    backend = backend or reg.default_backend
    if backend not in reg.backends:
        raise ScenarioError(f"{key}.backend", f"unknown backend '{backend}' (backends in {reg.source}: "
                                              f"{', '.join(reg.backends) or 'none'})")
    if fmi_version is not None and fmi_version not in reg.backends[backend].fmi_versions:
        having = [n for n, b in reg.backends.items() if fmi_version in b.fmi_versions]
        raise ScenarioError(f"{key}.fmi_version", f"FMI {fmi_version} builds exist for backend "
                                                  f"{', '.join(having) or 'none'} only, got backend {backend}")
    return reg.built_path(block, backend, fmi_version)


def parse_port_map(text):
    """A port map from a YAML/JSON file name or inline 'a=b,c=d'."""
    if not text:
        return {}
    path = Path(text)
    if path.is_file():
        with open(path) as f:
            data = yaml.safe_load(f) or {}
        if not isinstance(data, dict):
            raise ScenarioError("--ports", f"{path} does not hold a mapping")
        return {str(k): str(v) for k, v in data.items()}
    ports = {}
    for item in text.split(","):
        if "=" not in item:
            raise ScenarioError("--ports", f"expected contract_name=fmu_variable, got '{item}'")
        a, b = item.split("=", 1)
        ports[a.strip()] = b.strip()
    return ports


def check_block(block, fmu_path, ports=None):
    """Compare an FMU against a block contract, port by port, and its feedthrough against the contract's.

    Returns (verdict, rows, notes): verdict 'drop-in', 'unverified' (a mapped port declares no unit) or 'not';
    each row is a dict with port, direction, variable, present, causality, type, unit, contract_unit, status
    ('ok', 'unverified' or 'FAIL') and problem; notes are lines about the coupling (undeclared or forbidden
    feedthrough).
    """
    from . import coupling
    spec = contract(block, "block")
    info = read_fmu(fmu_path, "FMU")
    ports = ports or {}
    coupling.check_port_map(ports, spec, "--ports")
    rows = []
    for direction, entries in (("input", spec["inputs"]), ("output", spec["outputs"])):
        for port in entries:
            name = port["name"]
            var = ports.get(name, name)
            row = dict(port=name, direction=direction, variable=var, present=var in info.variables,
                       causality="", type="", unit="", contract_unit=port.get("unit") or "", status="FAIL",
                       problem="")
            if row["present"]:
                v = info.variables[var]
                row.update(causality=v.causality, type=v.type, unit=info.unit(var) or "")
                problems = []
                if v.causality != direction:
                    problems.append(f"causality {v.causality}, expected {direction}")
                if type_family(v.type) != "float":
                    problems.append(f"type {v.type}, expected Real/Float64")
                try:
                    conversion(row["unit"], row["contract_unit"], info.units)
                except UnitMismatch as e:
                    problems.append(f"unit [{row['unit']}] incompatible with [{row['contract_unit']}] ({e})")
                row["problem"] = "; ".join(problems)
                row["status"] = "FAIL" if problems else "ok"
                if not problems and not row["unit"] and row["contract_unit"]:
                    row.update(status="unverified", problem=f"no unit declared; assumed {row['contract_unit']}")
            elif direction == "input" and not port.get("required", False):
                row.update(status="ok", problem="optional input absent")
            else:
                row["problem"] = "missing"
            rows.append(row)
    notes = []
    _, undeclared, forbidden = coupling.feedthrough(info, spec, ports)
    if undeclared:
        notes.append(f"warning: no output dependencies declared for {', '.join(undeclared)}; the master "
                     f"couples them with the contract's feedthrough ({coupling.describe_allowed(spec, undeclared)})")
    for output, input_ in forbidden:
        loop = coupling.reference_loop(load_contracts(), block, output, input_)
        closes = f"; it would close the loop {' -> '.join(loop)} with no delay in {block}" if loop else ""
        notes.append(f"FAIL: output '{output}' depends directly on input '{input_}', which the contract "
                     f"does not allow ({coupling.describe_allowed(spec, [output])}){closes}")
    if any(r["status"] == "FAIL" for r in rows) or any(n.startswith("FAIL") for n in notes):
        verdict = "not"
    elif any(r["status"] == "unverified" for r in rows):
        verdict = "unverified"
    else:
        verdict = "drop-in"
    return verdict, rows, notes


VERDICTS = {"drop-in": "is a drop-in", "not": "is NOT a drop-in",
            "unverified": "is a drop-in only if its unverified ports are in the contract's units (unverified)"}


def format_check(block, fmu_path, verdict, rows, notes=()):
    """The check-block report as text."""
    table = [("port", "dir", "fmu variable", "present", "causality", "type", "unit (contract)", "result")]
    for r in rows:
        unit = f"{r['unit'] or '-'} ({r['contract_unit'] or '-'})"
        result = r["status"]
        if r["problem"]:
            result += f": {r['problem']}"
        table.append((r["port"], r["direction"][:3], r["variable"], "yes" if r["present"] else "no",
                      r["causality"] or "-", r["type"] or "-", unit, result))
    widths = [max(len(row[i]) for row in table) for i in range(len(table[0]) - 1)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(row[:-1], widths)) + "  " + row[-1] for row in table]
    lines += list(notes)
    lines.append(f"{Path(fmu_path).name} {VERDICTS[verdict]} for block {block}")
    return "\n".join(lines)
