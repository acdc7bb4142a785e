"""Behavioural certification of an FMU against a block contract's reference cases.

The cases sit next to the contracts, in cases/<Block>/, in the FMI Cross-Check layout: <case>_in.csv
(time and the contract inputs, interpolated linearly), <case>_ref.csv (time and the expected contract
outputs) and <case>_ref.opt ("key, value" lines: StartTime, StopTime, StepSize, OutputInterval, RelTol,
AbsTol, Parameter.<contract parameter>). Each case runs the FMU alone as a one-component scenario that claims
the block, so the port map and the unit conversion at the boundary apply as in any run. An output passes
when its largest error is within RelTol of its peak in the case plus AbsTol.
"""
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import registry as registries
from .blocks import contract
from .errors import ScenarioError
from .fmu import read_fmu


@dataclass
class CaseResult:
    name: str
    passed: bool
    outputs: list = field(default_factory=list)   # [(port, max error, tolerance, unit)]
    problem: str = ""                             # why the case could not run or compare
    warnings: list = field(default_factory=list)  # the plan's warnings (undeclared dependencies, units)


def cases_dir(block):
    """<contracts folder of the block registry>/cases/<block>."""
    return registries.required("block").contracts_dir / "cases" / block


def read_options(path):
    """{key: value} of a <case>_ref.opt file; numbers as float."""
    options = {}
    for line in Path(path).read_text().splitlines():
        if not line.strip():
            continue
        key, _, value = line.partition(",")
        value = value.strip()
        try:
            options[key.strip()] = float(value)
        except ValueError:
            options[key.strip()] = value
    return options


def read_csv(path):
    """(header, array of rows) of a cases CSV."""
    lines = Path(path).read_text().strip().splitlines()
    return lines[0].split(","), np.array([[float(x) for x in line.split(",")] for line in lines[1:]])


def case_names(block):
    folder = cases_dir(block)
    names = sorted(p.name[:-len("_ref.opt")] for p in folder.glob("*_ref.opt"))
    if not names:
        raise ScenarioError("block", f"block {block} has no reference cases in {folder}")
    return names


def run_case(block, fmu_path, ports, name):
    """Run one reference case on the FMU; a CaseResult."""
    from .master import simulate
    from .plan import build_plan
    from .scenario import from_dict
    folder = cases_dir(block)
    spec = contract(block, "block")
    try:
        options = read_options(folder / f"{name}_ref.opt")
        in_header, in_rows = read_csv(folder / f"{name}_in.csv")
        ref_header, ref = read_csv(folder / f"{name}_ref.csv")
        missing = [k for k in ("StartTime", "StopTime", "StepSize", "RelTol", "AbsTol") if k not in options]
    except (OSError, ValueError) as e:
        return CaseResult(name, False, problem=f"unreadable case files in {folder}: {e}")
    if missing:
        return CaseResult(name, False, problem=f"{name}_ref.opt lacks {', '.join(missing)}")
    units = {p["name"]: p.get("unit", "") for p in spec["outputs"]}
    entry = {"fmu": str(Path(fmu_path).resolve()), "block": block, "ports": dict(ports)}
    parameters = {k.partition(".")[2]: v for k, v in options.items() if k.startswith("Parameter.")}
    if parameters:
        entry["parameters"] = parameters
    variables = read_fmu(fmu_path, "FMU").variables
    inputs = []
    for j, n in enumerate(in_header[1:], start=1):
        if ports.get(n, n) not in variables:
            if np.any(in_rows[:, j] != 0.0):
                return CaseResult(name, False, problem=f"the case drives input '{n}', which the FMU does not have")
            continue  # an optional input the case leaves at zero
        inputs.append({"to": f"dut.{n}", "type": "table", "file": str(folder / f"{name}_in.csv"), "column": n,
                       "interpolation": "linear"})
    outputs = ref_header[1:]
    data = {"name": f"certify {block} {name}", "components": {"dut": entry}, "inputs": inputs,
            "run": {"start": options["StartTime"], "stop": options["StopTime"], "step": options["StepSize"],
                    "output_interval": options.get("OutputInterval", options["StepSize"]),
                    "outputs": [f"dut.{y}" for y in outputs],
                    "input_derivatives": 0}}  # held inputs, as the references were computed
    try:
        plan = build_plan(from_dict(data, base_dir=folder))
    except ScenarioError as e:
        return CaseResult(name, False, problem=str(e))
    result = simulate(plan)
    if result.status != "ok":
        return CaseResult(name, False, problem=f"run {result.status}: {result.error}")
    if result.data.shape[0] != ref.shape[0] or np.max(np.abs(result.time - ref[:, 0])) > 1e-9 * options["StepSize"]:
        return CaseResult(name, False, problem=f"{result.data.shape[0]} rows at other times than the reference's "
                                               f"{ref.shape[0]}")
    rows, passed = [], True
    for j, y in enumerate(outputs):
        error = float(np.max(np.abs(result.values(f"dut.{y}") - ref[:, j + 1])))
        tolerance = options["RelTol"] * float(np.max(np.abs(ref[:, j + 1]))) + options["AbsTol"]
        passed &= error <= tolerance
        rows.append((y, error, tolerance, units.get(y, "")))
    return CaseResult(name, bool(passed), rows, warnings=plan.warnings)


def certify(block, fmu_path, ports=None):
    """Every reference case of `block` on the FMU: a list of CaseResult."""
    from . import coupling
    coupling.check_port_map(ports or {}, contract(block, "block"), "--ports")
    return [run_case(block, fmu_path, ports or {}, name) for name in case_names(block)]


def format_certify(block, fmu_path, results):
    """The certify report as text: per case and output the largest error against the tolerance."""
    lines = []
    for w in dict.fromkeys(w for r in results for w in r.warnings):
        lines.append(f"warning: {w}")
    for r in results:
        lines.append(f"case {r.name}: {'pass' if r.passed else 'FAIL'}" + (f" ({r.problem})" if r.problem else ""))
        width = max((len(y) for y, *_ in r.outputs), default=0)
        for y, error, tolerance, unit in r.outputs:
            verdict = "ok" if error <= tolerance else "FAIL"
            lines.append(f"  {y.ljust(width)}  max error {error:9.3g}  tolerance {tolerance:9.3g}  {unit:6s} {verdict}")
    passed = sum(r.passed for r in results)
    lines.append(f"{Path(fmu_path).name} {'passes' if passed == len(results) else 'FAILS'} {passed} of "
                 f"{len(results)} reference cases of block {block}")
    return "\n".join(lines)
