"""Block port contracts (<contracts_dir>/<Block>.yaml), built-block FMU paths and the drop-in check.

Where contracts and built blocks live is the project's business: see cosim.registry.
"""
from pathlib import Path

import yaml

from . import registry as registries
from .errors import ScenarioError
from .fmu import read_fmu, type_family
from .units import UnitMismatch, conversion


def load_contracts(base_dir=None, key="block"):
    """{block name: contract dict} of every *.yaml in the registry's contracts folder."""
    contracts = {}
    for path in sorted(registries.required(key, base_dir).contracts_dir.glob("*.yaml")):
        with open(path) as f:
            data = yaml.safe_load(f) or {}
        name = data.get("block", path.stem)
        data.setdefault("inputs", [])
        data.setdefault("outputs", [])
        contracts[name] = data
    return contracts


def contract(block, key, base_dir=None):
    """The contract of `block`; unknown blocks raise a ScenarioError naming `key`."""
    contracts = load_contracts(base_dir, key)
    if block not in contracts:
        known = ", ".join(sorted(contracts)) or "none"
        folder = registries.required(key, base_dir).contracts_dir
        raise ScenarioError(key, f"unknown block '{block}' (blocks with a contract in {folder}: {known})")
    return contracts[block]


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
    """Compare an FMU against a block contract, port by port.

    Returns (ok, rows); each row is a dict with port, direction, variable, present, causality, type, unit,
    contract_unit, ok and problem.
    """
    spec = contract(block, "block")
    info = read_fmu(fmu_path, "FMU")
    ports = ports or {}
    rows = []
    for direction, entries in (("input", spec["inputs"]), ("output", spec["outputs"])):
        for port in entries:
            name = port["name"]
            var = ports.get(name, name)
            row = dict(port=name, direction=direction, variable=var, present=var in info.variables,
                       causality="", type="", unit="", contract_unit=port.get("unit") or "", ok=False, problem="")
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
                row["ok"] = not problems
            elif direction == "input" and not port.get("required", False):
                row.update(ok=True, problem="optional input absent")
            else:
                row["problem"] = "missing"
            rows.append(row)
    return all(r["ok"] for r in rows), rows


def format_check(block, fmu_path, ok, rows):
    """The check-block report as text."""
    table = [("port", "dir", "fmu variable", "present", "causality", "type", "unit (contract)", "result")]
    for r in rows:
        unit = f"{r['unit'] or '-'} ({r['contract_unit'] or '-'})"
        result = "ok" if r["ok"] else "FAIL"
        if r["problem"]:
            result += f": {r['problem']}"
        table.append((r["port"], r["direction"][:3], r["variable"], "yes" if r["present"] else "no",
                      r["causality"] or "-", r["type"] or "-", unit, result))
    widths = [max(len(row[i]) for row in table) for i in range(len(table[0]) - 1)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(row[:-1], widths)) + "  " + row[-1] for row in table]
    lines.append(f"{Path(fmu_path).name} {'is' if ok else 'is NOT'} a drop-in for block {block}")
    return "\n".join(lines)
