"""Block port contracts (<contracts_dir>/<Block>.yaml), their profiles, built-block FMU paths and the drop-in check.

Where contracts and built blocks live is the project's business: see cosim.registry.

A contract may declare `profiles`: named sets of ports an FMU of the block may implement (an assist controller
offers the command, a torque observer the estimates too). A profile lists the `outputs` it needs, any `inputs`
it needs beyond the contract's required ones, the profile it `extends`, and the acceptance `requirements`
`certify` checks. A contract without profiles has one, COMPLETE: every output and the required inputs.
"""
import copy
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from . import registry as registries
from .errors import ScenarioError, close_names
from .fmu import fmpy_problems, read_fmu, type_family
from .units import UnitMismatch, conversion


_PARSED = {}  # (path, mtime, size) -> contract dict: YAML parsing dominated a scenario's checks
SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)   # libyaml's parser when PyYAML has it: 7x faster


def _parsed_contracts(base_dir, key):
    """{block name: (the parsed contract, shared: copy before handing it out, and the registry that has it)}
    (each file parsed once per version)."""
    contracts = {}
    for part in registries.required(key, base_dir).parts:
        for path in sorted(Path(part.contracts_dir).glob("*.yaml")):
            stat = path.stat()
            stamp = (str(path), stat.st_mtime_ns, stat.st_size)
            if stamp not in _PARSED:
                with open(path) as f:
                    data = yaml.load(f, Loader=SAFE_LOADER) or {}
                data.setdefault("inputs", [])
                data.setdefault("outputs", [])
                _PARSED[stamp] = data
            name = _PARSED[stamp].get("block", path.stem)
            if name in contracts and contracts[name][1] is not part:
                raise ScenarioError(key, f"block {name} is registered twice: by {contracts[name][1].source} and "
                                         f"by {part.source}")
            contracts[name] = (_PARSED[stamp], part)
    return contracts


def load_contracts(base_dir=None, key="block"):
    """{block name: contract dict} of every *.yaml in the registry's contracts folders (each file parsed once
    per version)."""
    return {name: copy.deepcopy(c) for name, (c, _) in _parsed_contracts(base_dir, key).items()}


def contract(block, key, base_dir=None):
    """The contract of `block`; unknown blocks raise a ScenarioError naming `key`."""
    return copy.deepcopy(_owned(block, key, base_dir)[0])


def owner(block, key, base_dir=None):
    """The registry (one project's or distribution's) that has `block`."""
    return _owned(block, key, base_dir)[1]


def _owned(block, key, base_dir):
    contracts = _parsed_contracts(base_dir, key)
    if block not in contracts:
        known = ", ".join(sorted(contracts)) or "none"
        folders = ", ".join(str(p.contracts_dir) for p in registries.required(key, base_dir).parts)
        raise ScenarioError(key, f"unknown block '{block}' (blocks with a contract in {folders}: {known})")
    return contracts[block]


COMPLETE = "complete"   # the one profile of a contract that declares none


@dataclass
class Profile:
    """One profile of a contract, with what it extends folded in."""
    name: str
    description: str = ""
    inputs: tuple = ()          # input ports an FMU of the profile must have (the contract's required ones first)
    outputs: tuple = ()         # output ports it must have
    requirements: list = field(default_factory=list)   # acceptance requirements: {case, metric, min/max, ...}


def profiles(spec):
    """{name: Profile} of a contract (dict), parents folded in; ScenarioError for a malformed profiles table."""
    block = spec.get("block", "?")
    where = f"contract {block}: profiles"
    required = tuple(p["name"] for p in spec.get("inputs", []) if p.get("required"))
    table = spec.get("profiles")
    if table is None:
        return {COMPLETE: Profile(COMPLETE, "every port of the contract", required,
                                  tuple(p["name"] for p in spec.get("outputs", [])))}
    if not isinstance(table, dict) or not table:
        raise ScenarioError(where, "expected a mapping of profile names to {outputs, inputs, extends, requirements}")
    inputs = {p["name"] for p in spec.get("inputs", [])}
    outputs = {p["name"] for p in spec.get("outputs", [])}
    resolved = {}

    def resolve(name, chain=()):
        if name in resolved:
            return resolved[name]
        if name in chain:
            raise ScenarioError(f"{where}.{name}.extends", f"profiles extend each other in a cycle: "
                                                           f"{' -> '.join(chain + (name,))}")
        entry = table[name] if isinstance(table.get(name), dict) else None
        if entry is None:
            raise ScenarioError(f"{where}.{name}", "expected a mapping {outputs, inputs, extends, requirements}")
        parent = Profile(name)
        if entry.get("extends") is not None:
            if entry["extends"] not in table:
                raise ScenarioError(f"{where}.{name}.extends", f"unknown profile '{entry['extends']}'"
                                    + close_names(str(entry["extends"]), table))
            parent = resolve(entry["extends"], chain + (name,))
        for key, known in (("inputs", inputs), ("outputs", outputs)):
            for port in entry.get(key) or []:
                if port not in known:
                    raise ScenarioError(f"{where}.{name}.{key}", f"'{port}' is not an {key[:-1]} of block {block}"
                                        + close_names(str(port), known))
        own_inputs = [u for u in entry.get("inputs") or [] if u not in required]
        resolved[name] = Profile(
            name, entry.get("description", ""),
            tuple(dict.fromkeys(required + parent.inputs + tuple(own_inputs))),
            tuple(dict.fromkeys(parent.outputs + tuple(entry.get("outputs") or []))),
            list(parent.requirements) + list(entry.get("requirements") or []))
        return resolved[name]
    for name in table:
        resolve(name)
    return {name: resolved[name] for name in table}


def built_block_path(block, backend, fmi_version, key, base_dir=None):
    """Where the project builds `block` for `backend` (None: its default) and `fmi_version` (None: the first)."""
    reg = owner(block, f"{key}.block", base_dir)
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


@dataclass
class BlockCheck:
    """The drop-in check of an FMU against a block contract.

    verdict: 'drop-in' (some profile met), 'unverified' (met, but a port it needs declares no unit) or 'not';
    rows: one dict per contract port (port, direction, variable, present, causality, type, unit, contract_unit,
    status 'ok' / 'unverified' / 'absent' (not needed by every profile) / 'FAIL', problem); notes: lines about
    the coupling (undeclared or forbidden feedthrough); profiles: {name: [what the FMU lacks for it]}, empty
    for a profile it meets; met: the profiles met, in the contract's order.
    """
    verdict: str
    rows: list
    notes: list
    profiles: dict
    declared: bool = True     # False: the contract declares no profiles (its one profile is COMPLETE)
    steps: list = field(default_factory=list)   # what the FMU declares about its step; conflicts; suggestions
    validation: list = field(default_factory=list)   # what fmpy validate says (cosim.fmu.fmpy_problems)

    @property
    def met(self):
        return [name for name, lacks in self.profiles.items() if not lacks]


def check_block(block, fmu_path, ports=None, profile=None):
    """Compare an FMU against a block contract, port by port, profile by profile, and its feedthrough against the
    contract's; a BlockCheck. profile: judge the verdict on that profile only."""
    from . import coupling
    spec = contract(block, "block")
    available = profiles(spec)
    if profile is not None and profile not in available:
        raise ScenarioError("--profile", f"block {block} has no profile '{profile}' (profiles: "
                                         f"{', '.join(available)})" + close_names(profile, available))
    info = read_fmu(fmu_path, "FMU")
    ports = ports or {}
    coupling.check_port_map(ports, spec, "--ports")
    needed_by = {}
    for name, prof in available.items():
        for port in prof.inputs + prof.outputs:
            needed_by.setdefault(port, []).append(name)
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
            elif len(needed_by.get(name, [])) == len(available):
                row["problem"] = "missing"
            elif name in needed_by:
                row.update(status="absent", problem=f"missing; needed by profile {', '.join(needed_by[name])}")
            else:
                row.update(status="ok", problem=f"optional {direction} absent")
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
    broken = [r["port"] for r in rows if r["status"] == "FAIL" and r["present"]]
    if any(n.startswith("FAIL") for n in notes):
        broken.append("feedthrough")
    by_port = {r["port"]: r for r in rows}
    lacks = {}
    for name, prof in available.items():
        missing = [p for p in prof.inputs + prof.outputs if not by_port[p]["present"]]
        lacks[name] = ([f"no {by_port[p]['direction']} {p}" for p in missing]
                       + [f"port {p} fails" for p in broken if p != "feedthrough"]
                       + (["a forbidden feedthrough"] if "feedthrough" in broken else []))
    judged = [profile] if profile else list(available)
    met = [name for name in judged if not lacks[name]]
    if not met:
        verdict = "not"
    elif any(by_port[p]["status"] == "unverified" for name in met for p in
             available[name].inputs + available[name].outputs):
        verdict = "unverified"
    else:
        verdict = "drop-in"
    return BlockCheck(verdict, rows, notes, lacks, declared="profiles" in spec,
                      steps=_step_lines(info, spec, coupling.feedthrough(info, spec, ports)[0]),
                      validation=fmpy_problems(info.path))


def _step_lines(info, spec, feedthrough):
    """What the FMU declares about its communication step, its conflicts with the contract's step and, for a fixed
    step without direct feedthrough, the sampled exchange."""
    from . import rates
    lines = [f"step: {rates.capability(info)}"]
    if spec.get("step"):
        lines += [f"step: {line}" for line in rates.conflicts(info, float(spec["step"]), "the contract's step")]
    suggestion = rates.sampled_suggestion(info, feedthrough)
    return lines + ([suggestion] if suggestion else [])


VERDICTS = {"drop-in": "is a drop-in", "not": "is NOT a drop-in",
            "unverified": "is a drop-in only if its unverified ports are in the contract's units (unverified)"}


def format_check(block, fmu_path, check):
    """The check-block report as text."""
    table = [("port", "dir", "fmu variable", "present", "causality", "type", "unit (contract)", "result")]
    for r in check.rows:
        unit = f"{r['unit'] or '-'} ({r['contract_unit'] or '-'})"
        result = r["status"]
        if r["problem"]:
            result += f": {r['problem']}"
        table.append((r["port"], r["direction"][:3], r["variable"], "yes" if r["present"] else "no",
                      r["causality"] or "-", r["type"] or "-", unit, result))
    widths = [max(len(row[i]) for row in table) for i in range(len(table[0]) - 1)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(row[:-1], widths)) + "  " + row[-1] for row in table]
    lines += list(check.notes)
    lines += list(check.steps)
    lines.append("fmpy validate: no problems" if not check.validation else
                 f"fmpy validate: {len(check.validation)} problem(s): " + "; ".join(check.validation))
    if check.declared:
        width = max(len(name) for name in check.profiles)
        lines.append("profile".ljust(width) + "  result")
        for name, lacks in check.profiles.items():
            lines.append(name.ljust(width) + "  " + ("met" if not lacks else f"not met: {'; '.join(lacks)}"))
    met = f", profile {', '.join(check.met)}" if check.declared and check.verdict != "not" else ""
    lines.append(f"{Path(fmu_path).name} {VERDICTS[check.verdict]} for block {block}{met}")
    return "\n".join(lines)
