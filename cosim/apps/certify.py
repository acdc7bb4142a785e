"""Behavioural certification of an FMU against a block: the cases of the profiles it meets.

The cases sit next to the contracts, one file each: <contracts>/cases/<Block>/<case>.yaml, holding

    kind: equivalence | acceptance
    profile: <profile>       # the FMUs that meet it run the case (default: the contract's only profile)
    design: <name>           # equivalence only, optional: the design the reference is of
    description: ...
    reference: <case>_ref.csv            # equivalence: time and the expected columns, read at their output times
    tolerance: {relative, absolute, window}
    scenario: {...}          # a scenario whose component `dut` is the FMU under test

`certify` fills `dut` with the FMU, the block and the port map, leaves out the links into optional inputs the
FMU does not have, and runs the scenario like any other: the port map and the unit conversion at the boundary
apply as in any run, and the other components (a reference plant) come from the block registry.

- An equivalence case passes when every reference column matches at every sample:
  |error| <= absolute + relative * max(|reference|, RMS of the reference over `window` seconds around it).
  The tolerance follows the signal: it is never a fraction of the case's peak, so an output that stays 0 for
  half a case, or lags by a step, fails. A case with a `design` runs when the FMU is told which designs it
  implements (`designs`), or when the project's own implementation of the block selects designs by an
  Enumeration parameter (registry implementations.<block>.design_selector) whose items include it.
- An acceptance case passes when every requirement of its profile in the contract holds: each names the
  case, a metric of the case's scenario and its bounds `min` / `max`.
"""
import hashlib
import json
import math
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import yaml

from .. import registry as registries
from ..blocks import SAFE_LOADER, check_block, contract, profiles
from ..errors import ScenarioError
from ..fmu import read_fmu

KINDS = ("equivalence", "acceptance")


@dataclass
class Case:
    name: str
    kind: str
    profile: str
    scenario: dict
    folder: Path
    design: str = None
    description: str = ""
    reference: str = None
    tolerance: dict = None


@dataclass
class Check:
    """One line of a case: an equivalence output (value = worst error / tolerance there) or a requirement."""
    name: str
    passed: bool
    value: float
    bound: str                 # the tolerance or the requirement's bounds, as text
    unit: str = ""
    detail: str = ""           # where the worst error was, or what the requirement means


@dataclass
class CaseResult:
    name: str
    kind: str
    passed: bool
    checks: list = field(default_factory=list)
    problem: str = ""          # why the case could not run or compare
    notes: list = field(default_factory=list)     # links left out (inputs the FMU does not have)
    warnings: list = field(default_factory=list)  # the plan's warnings (undeclared dependencies, units)
    design: str = None
    profile: str = None


@dataclass
class Certificate:
    block: str
    fmu: str
    sha256: str
    profiles: dict             # {profile: [what the FMU lacks]} ([] = met)
    results: list              # [CaseResult] of the cases run
    not_run: list              # [(case, kind, reason)]
    problem: str = ""          # why nothing could run (not a drop-in for any profile)
    declared: bool = True      # False: the contract declares no profiles (its one is blocks.COMPLETE)

    @property
    def passed(self):
        return bool(self.results) and not self.problem and all(r.passed for r in self.results)


def cases_dir(block):
    """<contracts folder of the registry that has the block>/cases/<block>."""
    from ..blocks import owner
    return Path(owner(block, "block").contracts_dir) / "cases" / block


def read_csv(path):
    """(header, array of rows) of a cases CSV."""
    lines = Path(path).read_text().strip().splitlines()
    return lines[0].split(","), np.array([[float(x) for x in line.split(",")] for line in lines[1:]])


def load_cases(block):
    """[Case] of every cases/<block>/*.yaml, equivalence cases first, by name; a malformed case file is a
    ScenarioError naming it."""
    folder = cases_dir(block)
    spec = contract(block, "block")
    known = profiles(spec)
    cases = []
    for path in sorted(folder.glob("*.yaml")):
        where = f"{path}"
        try:
            with open(path) as f:
                data = yaml.load(f, Loader=SAFE_LOADER)
        except (OSError, yaml.YAMLError) as e:
            raise ScenarioError(where, f"unreadable case file: {e}") from None
        if not isinstance(data, dict) or data.get("kind") not in KINDS or not isinstance(data.get("scenario"), dict):
            raise ScenarioError(where, f"expected a mapping with kind ({' or '.join(KINDS)}) and scenario")
        profile = data.get("profile") or (next(iter(known)) if len(known) == 1 else None)
        if profile not in known:
            raise ScenarioError(f"{where}: profile", f"'{profile}' is not a profile of block {block} "
                                                     f"({', '.join(known)})")
        if data["kind"] == "equivalence" and not data.get("reference"):
            raise ScenarioError(where, "an equivalence case needs reference: <file>")
        cases.append(Case(path.stem, data["kind"], profile, data["scenario"], folder, data.get("design"),
                          data.get("description", ""), data.get("reference"),
                          dict(data.get("tolerance") or {})))
    if not cases:
        raise ScenarioError("block", f"block {block} has no certification cases in {folder}")
    return sorted(cases, key=lambda c: (KINDS.index(c.kind), c.name))


def case_names(block):
    return [c.name for c in load_cases(block)]


def sample_tolerance(reference, dt, relative, absolute, window):
    """Per-sample tolerance: absolute + relative * max(|reference|, its RMS over `window` s centred there)."""
    ref = np.asarray(reference, float)
    half = max(0, int(round(window / dt / 2)))
    squares = np.concatenate([[0.0], np.cumsum(ref * ref)])
    i = np.arange(len(ref))
    lo, hi = np.maximum(i - half, 0), np.minimum(i + half + 1, len(ref))
    rms = np.sqrt((squares[hi] - squares[lo]) / (hi - lo))
    return absolute + relative * np.maximum(np.abs(ref), rms)


def _scenario(case, block, fmu_path, ports, parameters, info, spec):
    """The case's scenario with `dut` filled in; (data, notes on the links left out)."""
    data = json.loads(json.dumps(case.scenario))     # a deep copy of plain data
    entry = {"fmu": str(Path(fmu_path).resolve()), "block": block, "ports": dict(ports)}
    if parameters:
        entry["parameters"] = dict(parameters)
    data.setdefault("components", {})["dut"] = entry
    data.setdefault("name", f"certify {block} {case.name}")
    optional = {p["name"] for p in spec["inputs"] if not p.get("required")}
    absent = {u for u in optional if ports.get(u, u) not in info.variables}

    def into_absent(target):
        comp, _, port = target.partition(".")
        return comp == "dut" and port in absent
    notes = sorted({f"dut.{link['to'].partition('.')[2]} (optional input the FMU does not have): not driven"
                    for key in ("connections", "inputs") for link in data.get(key, []) if into_absent(link["to"])})
    for key in ("connections", "inputs"):
        if key in data:
            data[key] = [link for link in data[key] if not into_absent(link["to"])]
    return data, notes


def run_case(case, block, fmu_path, ports, parameters=None):
    """Run one case on the FMU; a CaseResult."""
    from ..master import simulate
    from ..plan import build_plan
    from ..scenario import from_dict
    spec = contract(block, "block")
    result = CaseResult(case.name, case.kind, False, design=case.design, profile=case.profile)
    info = read_fmu(fmu_path, "FMU")
    data, result.notes = _scenario(case, block, fmu_path, ports, parameters, info, spec)
    try:
        plan = build_plan(from_dict(data, base_dir=case.folder))
    except ScenarioError as e:
        result.problem = str(e)
        return result
    result.warnings = plan.warnings
    run = simulate(plan)
    if run.status != "ok":
        result.problem = f"run {run.status}: {run.error}"
        return result
    if case.kind == "equivalence":
        result.checks, result.problem = _compare(case, run, spec)
    else:
        result.checks, result.problem = _requirements(case, run, spec, block)
    result.passed = not result.problem and all(c.passed for c in result.checks)
    return result


def _compare(case, run, spec):
    """Per-sample comparison of the recorded columns with the case's reference."""
    try:
        header, ref = read_csv(case.folder / case.reference)
    except (OSError, ValueError) as e:
        return [], f"unreadable reference {case.reference}: {e}"
    rows = np.minimum(np.searchsorted(run.time, ref[:, 0] - 1e-9), len(run.time) - 1)
    if np.max(np.abs(run.time[rows] - ref[:, 0])) > 1e-9:
        return [], f"the run recorded no rows at some of the reference's {len(ref)} times"
    units = {f"dut.{p['name']}": p.get("unit", "") for p in spec["outputs"]}
    tol = dict({"relative": 1e-6, "absolute": 1e-9, "window": 0.05}, **case.tolerance)
    dt = float(ref[1, 0] - ref[0, 0]) if len(ref) > 1 else 1.0
    checks = []
    for j, column in enumerate(header[1:], start=1):
        if column not in run.columns:
            return checks, f"the FMU gives no {column}"
        error = np.abs(run.values(column)[rows] - ref[:, j])
        bound = sample_tolerance(ref[:, j], dt, tol["relative"], tol["absolute"], tol["window"])
        ratio = error / bound
        worst = int(np.argmax(ratio)) if np.all(np.isfinite(ratio)) else int(np.argmax(~np.isfinite(ratio)))
        checks.append(Check(column.partition(".")[2], bool(np.all(ratio <= 1.0)), float(error[worst]),
                            f"{bound[worst]:.3g}", units.get(column, ""),
                            f"worst at t = {ref[worst, 0]:g} s ({ratio[worst]:.3g} of the tolerance there)"))
    return checks, ""


def _requirements(case, run, spec, block):
    """The requirements of the case's profile (and the profiles it extends) that name this case."""
    wanted = [r for r in profiles(spec)[case.profile].requirements if r.get("case") == case.name]
    if not wanted:
        return [], f"contract {block}: no requirement of profile {case.profile} names case {case.name}"
    checks = []
    for r in wanted:
        name = r.get("metric")
        if name not in run.metrics:
            return checks, f"contract {block}: requirement metric '{name}' is not a metric of case {case.name}"
        value = float(run.metrics[name])
        low, high = r.get("min"), r.get("max")
        ok = math.isfinite(value) and (low is None or value >= low) and (high is None or value <= high)
        bound = " and ".join(b for b in ((f">= {low:g}" if low is not None else ""),
                                         (f"<= {high:g}" if high is not None else "")) if b)
        checks.append(Check(name, ok, value, bound, r.get("unit", ""), r.get("description", "")))
    return checks, ""


def _offered_designs(block, fmu_path):
    """(selector parameter, designs its items offer) of the project's own implementation, or (None, set())."""
    project = registries.registry()
    implementation = project.implementations.get(block) if project else None
    selector = implementation.design_selector if implementation else None
    if not selector:
        return None, set()
    info = read_fmu(fmu_path, "FMU")
    if selector not in info.variables or info.variables[selector].causality != "parameter":
        return selector, set()
    return selector, set(info.enumeration_items(selector))


def certify(block, fmu_path, ports=None, designs=None, parameters=None, runner=None):
    """Every case of `block` the FMU can run: a Certificate.

    ports: contract port -> FMU variable; designs: the designs the FMU implements as configured (run their
    equivalence cases with `parameters` only); parameters: FMU parameters for every case (contract units);
    runner: called as run_case is, to run a case (default run_case; `certify --isolate` runs each out of process)."""
    from .. import coupling
    spec = contract(block, "block")
    ports, parameters = dict(ports or {}), dict(parameters or {})
    coupling.check_port_map(ports, spec, "--ports")
    cases = load_cases(block)
    given = set(designs or ())
    known_designs = {c.design for c in cases if c.design}
    unknown = sorted(given - known_designs)
    if unknown:
        raise ScenarioError("--design", f"block {block} has no equivalence case of design '{unknown[0]}' (designs: "
                                        f"{', '.join(sorted(known_designs)) or 'none'})")
    check = check_block(block, fmu_path, ports)
    digest = hashlib.sha256(Path(fmu_path).read_bytes()).hexdigest()
    cert = Certificate(block, str(fmu_path), digest, check.profiles, [], [], declared=check.declared)
    if not check.met:
        reasons = "; ".join(f"{name}: {', '.join(lacks)}" for name, lacks in check.profiles.items())
        cert.problem = f"{Path(fmu_path).name} meets no profile of block {block} ({reasons})"
        return cert
    selector, offered = (None, set()) if given else _offered_designs(block, fmu_path)
    for case in cases:
        if case.profile not in check.met:
            cert.not_run.append((case.name, case.kind, f"profile {case.profile} not met"))
            continue
        extra = {}
        if case.design and given:
            if case.design not in given:
                cert.not_run.append((case.name, case.kind, f"design {case.design}: not one of --design"))
                continue
        elif case.design:
            if case.design not in offered:
                why = (f"its {selector} has no item {case.design}" if offered else
                       "it names no design (--design NAME runs the case of the design it implements)")
                cert.not_run.append((case.name, case.kind, f"design {case.design}: {why}"))
                continue
            extra = {selector: case.design}
        cert.results.append((runner or run_case)(case, block, fmu_path, ports, dict(parameters, **extra)))
    return cert


def format_certify(cert):
    """The certify report as text."""
    lines = [f"warning: {w}" for w in dict.fromkeys(w for r in cert.results for w in r.warnings)]
    met = [name for name, lacks in cert.profiles.items() if not lacks]
    if cert.declared:
        lines.append("profiles: " + ", ".join(f"{name} ({'met' if not lacks else 'not met'})"
                                              for name, lacks in cert.profiles.items()))
    if cert.problem:
        lines.append(f"error: {cert.problem}")
    for kind in ("equivalence", "acceptance"):
        results = [r for r in cert.results if r.kind == kind]
        if not results:
            continue
        lines.append("equivalence cases (per sample against models/):" if kind == "equivalence" else
                     "acceptance cases (closed loop with the reference plant; the contract's requirements):")
        for r in results:
            tags = ", ".join(t for t in (f"design {r.design}" if r.design else "",
                                         f"profile {r.profile}" if cert.declared else "") if t)
            lines.append(f"case {r.name}{f' ({tags})' if tags else ''}: {'pass' if r.passed else 'FAIL'}"
                         + (f" ({r.problem})" if r.problem else ""))
            lines += [f"  note: {n}" for n in r.notes]
            width = max((len(c.name) for c in r.checks), default=0)
            unit_width = max((len(c.unit) for c in r.checks), default=0)
            for c in r.checks:
                verdict = "ok" if c.passed else "FAIL"
                if kind == "equivalence":
                    lines.append(f"  {c.name.ljust(width)}  max error {c.value:9.3g}  tolerance {c.bound:>9}  "
                                 f"{c.unit:6s} {verdict}  ({c.detail})")
                else:
                    lines.append(f"  {c.name.ljust(width)}  {c.value:9.4g} {c.unit.ljust(unit_width)}  required "
                                 f"{c.bound}  {verdict}")
    for name, _, reason in cert.not_run:
        lines.append(f"not run: case {name} ({reason})")
    passed = sum(r.passed for r in cert.results)
    profile_text = f" (profile {', '.join(met)})" if met and cert.declared else ""
    lines.append(f"{Path(cert.fmu).name} {'passes' if cert.passed else 'FAILS'} {passed} of {len(cert.results)} "
                 f"cases of block {cert.block}{profile_text}")
    return "\n".join(lines)


def write_certificate(cert, out):
    """OUT/certificate.json and OUT/junit.xml (one testsuite per kind of case, one testcase per case)."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ScenarioError("--out", f"{out} exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    data = {"block": cert.block, "fmu": cert.fmu, "sha256": cert.sha256, "passed": cert.passed,
            "problem": cert.problem, "profiles": {k: {"met": not v, "lacks": v} for k, v in cert.profiles.items()},
            "cases": [dict(asdict(r), checks=[asdict(c) for c in r.checks]) for r in cert.results],
            "not_run": [{"case": c, "kind": kind, "reason": why} for c, kind, why in cert.not_run]}
    (out / "certificate.json").write_text(json.dumps(_json_safe(data), indent=2, allow_nan=False) + "\n")
    suites = ET.Element("testsuites", name=f"certify {cert.block} {Path(cert.fmu).name}")
    for kind in KINDS + ("profiles",):
        if kind == "profiles":
            if not cert.problem:
                continue
            suite = ET.SubElement(suites, "testsuite", name=f"{cert.block}.profiles", tests="1", failures="1")
            ET.SubElement(ET.SubElement(suite, "testcase", classname=f"{cert.block}.profiles", name="drop-in"),
                          "failure", message=cert.problem)
            continue
        results = [r for r in cert.results if r.kind == kind]
        skipped = [(c, why) for c, k, why in cert.not_run if k == kind]
        suite = ET.SubElement(suites, "testsuite", name=f"{cert.block}.{kind}", tests=str(len(results) + len(skipped)),
                              failures=str(sum(not r.passed for r in results)), skipped=str(len(skipped)))
        for r in results:
            case = ET.SubElement(suite, "testcase", classname=f"{cert.block}.{kind}", name=r.name)
            text = "\n".join(f"{c.name}: {c.value:.6g} {c.unit} (required {c.bound}): {'ok' if c.passed else 'FAIL'}"
                             for c in r.checks)
            ET.SubElement(case, "system-out").text = text
            if not r.passed:
                ET.SubElement(case, "failure", message=r.problem or "; ".join(
                    f"{c.name} {c.value:.6g} outside {c.bound}" for c in r.checks if not c.passed))
        for name, reason in skipped:
            ET.SubElement(ET.SubElement(suite, "testcase", classname=f"{cert.block}.{kind}", name=name),
                          "skipped", message=reason)
    ET.indent(suites)
    ET.ElementTree(suites).write(out / "junit.xml", encoding="utf-8", xml_declaration=True)
    return [out / "certificate.json", out / "junit.xml"]


def _json_safe(value):
    """Plain data with non-finite floats as None (JSON has no NaN)."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    return value
