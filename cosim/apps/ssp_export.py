"""Export a scenario as an SSP 1.0 archive that other co-simulation tools run standalone.

export_ssp(plan, out) writes out (.ssp, a zip):
  SystemStructure.ssd         components, typed connectors with units, connections (a LinearTransformation
                              where the units differ), Enumerations, Units, DefaultExperiment (start, stop;
                              SSP 1.0 has no step size there, so the step is in the log)
  resources/<FMU file>        every component's FMU
  resources/<component>.ssv   one parameter set per component: its parameters and start values, the design
                              hook's output included, and the inputs held constant by `constant` signals
  resources/signals.fmu       the other input signals, sampled at every macro step into a generic table
                              FMU (cosim/apps/signal_source.c, linear between samples); absent when not needed
  resources/export.log        what was exported and what SSP 1.0 cannot say (timed events)
The SSD is validated against the SSP 1.0 schema shipped with fmpy before the archive is written.

What SSP 1.0 has no place for, but this master needs to reproduce the run, goes into an annotation of ours on the
DefaultExperiment (type ANNOTATION, namespace NS['cosim']; cosim.apps.ssp_import applies it): the algorithm, run.step,
output interval, abort bound, input derivatives, initialization, iterated loops and step control, the recorded
variables, and per component its order, its own step, its exchange and its sampling parameter. The signal source
is ordered last, so that its values reach the receivers in the tick they do in the scenario's run. A sampling
parameter the plan derived is not written into the .ssv: another tool gets the FMU's default (the standard
reading of a step), and our import derives it again from the annotation's algorithm. Other tools ignore the
annotation and run the system with Jacobi: a short Jacobi run at export time checks that it does not diverge at
the exported step, and the log warns and names a step that works when it does.
"""
import hashlib
import os
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement, indent, tostring

import numpy as np

from ..errors import ScenarioError
from ..fmu import type_family
from ..units import BASE_NAMES, resolve
from .ssp_annotation import ANNOTATION, SSP_TYPE, number, qualified, write_annotation

JACOBI_CHECK_SECONDS = 1.0              # simulated time of the export's Jacobi check
JACOBI_GROWTH = 10.0                    # a column this many times larger than in the scenario's own run: diverged
SOURCE_NAME = "signals"                 # element name and FMU file stem of the generated signal source
SOURCE_C = Path(__file__).resolve().parent / "signal_source.c"
ZIP_DATE = (2020, 1, 1, 0, 0, 0)


def _xml(root):
    indent(root)
    return ('<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="unicode") + "\n").encode()


# --- parameter sets ----------------------------------------------------------------------------------------

def _ssv_value(comp, var, value):
    """(SSV type element, value text) of a typed scenario value."""
    family = type_family(comp.info.variables[var].type)
    if family == "enum":
        names = {v: k for k, v in comp.info.enumeration_items(var).items()}
        return "Enumeration", names.get(value, str(value))
    if family == "bool":
        return "Boolean", "true" if value else "false"
    if family == "float":
        return "Real", number(value)
    return SSP_TYPE[family], str(value)


def _parameter_set(name, values):
    """An .ssv document: values is [(variable, SSV type, value text)]."""
    root = Element(qualified("ssv", "ParameterSet"), {"version": "1.0", "name": name})
    params = SubElement(root, qualified("ssv", "Parameters"))
    for var, kind, text in values:
        SubElement(SubElement(params, qualified("ssv", "Parameter"), {"name": var}), qualified("ssv", kind), {"value": text})
    return _xml(root)


# --- the signal source FMU ---------------------------------------------------------------------------------

def _compile_source(directory):
    """Compile the generic table FMU binary into `directory`; returns its path."""
    import fmpy
    include = Path(fmpy.__file__).parent / "c-code"
    binary = Path(directory) / f"{SOURCE_NAME}.so"
    cmd = [os.environ.get("CC", "cc"), "-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden",
           "-Wall", "-Wextra", "-Werror", f"-I{include}", str(SOURCE_C), "-o", str(binary), "-lm"]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True)
    except FileNotFoundError:
        raise ScenarioError("inputs", f"exporting input signals needs a C compiler ({cmd[0]} not found; set CC)") \
            from None
    if done.returncode != 0:
        lines = [line for line in (done.stderr or done.stdout).strip().splitlines() if line.strip()][:3]
        raise ScenarioError("inputs", f"exporting input signals: compiling {SOURCE_C.name} with {cmd[0]} failed "
                                      f"(exit {done.returncode})" + (": " + " | ".join(lines) if lines else "")
                                      + "; set CC to a working C compiler")
    return binary


def _unit_element(parent, name, unit, unit_tag="Unit", base_tag="BaseUnit"):
    """A unit definition in SI base units (FMI UnitDefinitions and SSP Units have the same shape)."""
    attrs = {b: str(e) for b, e in zip(BASE_NAMES, unit.exponents) if e}
    if unit.factor != 1.0:
        attrs["factor"] = number(unit.factor)
    if unit.offset != 0.0:
        attrs["offset"] = number(unit.offset)
    SubElement(SubElement(parent, unit_tag, {"name": name}), base_tag, attrs)


def _source_fmu(outputs, table, start, stop, step, directory):
    """The signal-source FMU bytes: outputs [(name, unit name, Unit or None, description)], table rows t, y..."""
    text = f"{table.shape[0]} {table.shape[1] - 1}\n" + "\n".join(" ".join(repr(float(x)) for x in row)
                                                                  for row in table) + "\n"
    guid = "{" + str(uuid.UUID(hashlib.md5(text.encode() + repr(outputs).encode()).hexdigest())) + "}"
    root = Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": SOURCE_NAME, "guid": guid,
        "description": "input signals of the scenario, sampled at every macro step (linear between samples)",
        "generationTool": "cosim export-ssp", "variableNamingConvention": "flat", "numberOfEventIndicators": "0"})
    SubElement(root, "CoSimulation", {"modelIdentifier": SOURCE_NAME, "needsExecutionTool": "false",
                                      "canHandleVariableCommunicationStepSize": "true",
                                      "canGetAndSetFMUstate": "true",
                                      "canBeInstantiatedOnlyOncePerProcess": "false",
                                      "canNotUseMemoryManagementFunctions": "true"})
    units = {u: d for _, u, d, _ in outputs if d is not None}
    if units:
        defs = SubElement(root, "UnitDefinitions")
        for name, unit in units.items():
            _unit_element(defs, name, unit)
    SubElement(root, "DefaultExperiment", {"startTime": number(start), "stopTime": number(stop),
                                           "stepSize": number(step)})
    mv = SubElement(root, "ModelVariables")
    for vr, (name, unit, _, description) in enumerate(outputs):
        sv = SubElement(mv, "ScalarVariable", {"name": name, "valueReference": str(vr), "description": description,
                                               "causality": "output", "variability": "continuous",
                                               "initial": "calculated"})
        SubElement(sv, "Real", {"unit": unit} if unit else {})
    ms = SubElement(root, "ModelStructure")
    node = SubElement(ms, "Outputs")
    for i in range(len(outputs)):
        SubElement(node, "Unknown", {"index": str(i + 1), "dependencies": ""})
    node = SubElement(ms, "InitialUnknowns")
    for i in range(len(outputs)):
        SubElement(node, "Unknown", {"index": str(i + 1), "dependencies": ""})
    binary = _compile_source(directory)
    path = Path(directory) / f"{SOURCE_NAME}.fmu"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for arcname, data in (("modelDescription.xml", _xml(root)),
                              (f"binaries/linux64/{SOURCE_NAME}.so", binary.read_bytes()),
                              ("resources/signals.txt", text.encode()),
                              (f"sources/{SOURCE_C.name}", SOURCE_C.read_bytes())):
            info = zipfile.ZipInfo(arcname, ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, data)
    return path


# --- the SSD ---------------------------------------------------------------------------------------------

def _connector(parent, name, kind, family, unit=None, enum_type=None):
    attrs = {"name": name, "kind": kind}
    c = SubElement(parent, qualified("ssd", "Connector"), attrs)
    type_attrs = {"unit": unit} if unit and family == "float" else {}
    if family == "enum":
        type_attrs = {"name": enum_type}
    SubElement(c, qualified("ssc", SSP_TYPE[family]), type_attrs)


def validate_ssd(xml_bytes):
    """Validate SystemStructure.ssd text against the SSP 1.0 schema shipped with fmpy (fmpy.ssp.ssd)."""
    from lxml import etree
    from fmpy.ssp.ssd import validate_tree
    validate_tree(etree.fromstring(xml_bytes), "SystemStructureDescription.xsd")


def _signals(plan, log):
    """Split the input signals: (held {(component, input): value} of constant signals, sampled [(Link, spec)],
    the tick times, the sampled values per signal). Input events on a sampled signal go into its samples
    (a constant signal with an event is sampled); every other event is logged as not exported."""
    specs = plan.scenario.data.get("inputs", [])
    evented = {(e.component, e.variable) for e in plan.events if e.kind == "input"}
    held, sampled = {}, []
    for link in plan.links:
        if link.signal is None:
            continue
        spec = specs[int(link.key.split("[")[1].rstrip("]"))]
        if spec["type"] == "constant" and link.to not in evented:
            held[link.to] = float(link.signal(np.array([plan.start]))[0])
        else:
            sampled.append((link, spec))
    ticks = plan.start + np.arange(plan.steps + 1) * plan.step
    columns = [np.array(link.signal(ticks), dtype=float) for link, _ in sampled]
    for e in plan.events:
        where = [i for i, (link, _) in enumerate(sampled) if link.to == (e.component, e.variable)]
        if where:
            columns[where[0]][e.tick:] = float(e.value)
            log.append(f"{e.key}: {e.component}.{e.variable} = {e.value} from t = {ticks[e.tick]:g} s is "
                       f"part of the signal source's table")
        else:
            shown = _ssv_value(plan.components[e.component], e.variable, e.value)[1]
            log.append(f"NOT EXPORTED {e.key}: setting {e.component}.{e.variable} = {shown} at "
                       f"t = {ticks[e.tick]:g} s (SSP 1.0 has no timed events; the tool keeps the initial value)")
    return held, sampled, ticks, columns


def _refuse_what_ssp_cannot_say(plan):
    """SSP 1.0 connectors are scalars of the FMI 2 types, and it has no clocks: refuse those plans in one line."""
    if plan.clocks:
        raise ScenarioError("export-ssp", f"SSP 1.0 has no clocks; components "
                                          f"{', '.join(sorted({c.component for c in plan.clocks.values()}))} are clocked")
    used = {l.to for l in plan.links} | {l.source for l in plan.links if l.source} | {(c, v) for _, c, v in plan.outputs}
    for c, v in sorted(used):
        var = plan.components[c].info.variables[v]
        if var.dimensions:
            raise ScenarioError("export-ssp", f"SSP 1.0 connectors are scalars; '{c}.{v}' is an element of an array")
        if var.type == "Binary":
            raise ScenarioError("export-ssp", f"SSP 1.0 has no Binary connectors; '{c}.{v}' is Binary")


def _check_out(out):
    """`out` must be a file name in an existing, writable folder (or one that can be made)."""
    if out.is_dir():
        raise ScenarioError("--out", f"{out} is a folder; give the name of the .ssp file to write")
    parent = out.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise ScenarioError("--out", f"cannot write {out}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ScenarioError("--out", f"cannot write {out}: {parent} is not writable")


def _short_run(scenario, seconds, changes):
    """A Result of `scenario` cut to its first `seconds`, with the run keys in `changes` (None deletes one), or
    None when such a plan cannot be built."""
    import copy
    from .. import master
    from ..plan import build_plan
    from ..scenario import from_dict
    data = copy.deepcopy(scenario.data)
    run = data.setdefault("run", {})
    start = run.get("start", 0.0)
    if "stop" in run:
        run["stop"] = min(run["stop"], start + seconds)
    for key, value in changes.items():
        if value is None:
            run.pop(key, None)
        else:
            run[key] = value
    data["metrics"] = []
    for key in ("real_time", "timeout"):
        run.pop(key, None)
    try:
        return master.simulate(build_plan(from_dict(data, base_dir=scenario.base_dir)))
    except ScenarioError:
        return None


def jacobi_check(plan, seconds=JACOBI_CHECK_SECONDS):
    """What a tool that runs the SSP with Jacobi at its step gets over the first `seconds`: None when that runs
    like the scenario, else a warning naming the divergence and a step that works (halving, at most 4 times)."""
    scenario = plan.scenario
    if plan.algorithm == "jacobi":
        return None
    jacobi = {"algorithm": "jacobi", "iterate_loops": None, "step_control": None, "input_derivatives": None,
              "order": None}
    own = _short_run(scenario, seconds, {"input_derivatives": None})
    if own is None or own.status != "ok":
        return None

    def diverged(result):
        if result is None:
            return "its plan cannot be built"
        if result.status != "ok":
            return result.error
        for j, column in enumerate(own.columns):
            if column in result.columns:
                theirs = np.nanmax(np.abs(result.values(column).astype(float)))
                ours = np.nanmax(np.abs(own.values(column).astype(float)))
                if theirs > JACOBI_GROWTH * ours + 1e-300 and theirs > 1e-12:
                    return f"{column} reaches {theirs:.3g} against {ours:.3g} with {plan.algorithm}"
        return None
    why = diverged(_short_run(scenario, seconds, jacobi))
    if why is None:
        return None
    step, works = plan.run_step, None
    for _ in range(4):
        step /= 2
        if diverged(_short_run(scenario, seconds, dict(jacobi, step=step, output_interval=step))) is None:
            works = step
            break
    advice = (f"it runs at run.step {works:g} s (export with --set run.step={works:g} for those tools)" if works
              else f"no step down to {step:g} s runs it")
    return (f"warning: under Jacobi, as libcosim, Ecos and fmpy.ssp run an SSP, this system diverges at run.step "
            f"{plan.run_step:g} s in a {seconds:g} s run ({why}); {advice}; `cosim run` of the archive follows "
            f"its annotation ({plan.algorithm})")


def _component_elements(plan, elements, held, sampled, log):
    """One ssd:Component per FMU, with its connectors and parameter binding. Returns (files {arcname: FMU path},
    parameter sets {arcname: .ssv bytes}, enumerations {type: items}, units {name: definition})."""
    connected_in = {l.to for l in plan.links if l.source}
    connected_out = {l.source for l in plan.links if l.source}
    connected_out |= {(c, v) for _, c, v in plan.outputs
                      if plan.components[c].info.variables[v].causality == "output"}   # recorded outputs too
    files, parameter_sets, enumerations, units = {}, {}, {}, {}
    for name, comp in plan.components.items():
        source = f"resources/{comp.path.name}"
        if source in files and files[source] != comp.path:
            source = f"resources/{name}_{comp.path.name}"
        files[source] = comp.path
        element = SubElement(elements, qualified("ssd", "Component"),
                             {"name": name, "type": "application/x-fmu-sharedlibrary", "source": source})
        connectors = SubElement(element, qualified("ssd", "Connectors"))
        values = dict(comp.start)
        values.update(comp.parameters)
        if name in plan.sampling:   # derived from the exchange: another tool gets the FMU's default
            derived = plan.sampling[name]
            del values[derived]
            log.append(f"{name}.{derived}: the value the master derives from the exchange is not in "
                       f"resources/{name}.ssv (another tool gets the FMU's default); the annotation names the "
                       f"parameter, and `cosim run` of the archive derives it again")
        for (c, v), value in held.items():
            if c == name:
                values[v] = value
        for v in comp.info.model_description.modelVariables:
            key = (name, v.name)
            wired = key in connected_in or key in connected_out or any(l.to == key for l, _ in sampled)
            if not (wired or v.name in values and v.causality != "input"):
                continue            # an input held by the parameter set is no connector: nothing drives it
            family = type_family(v.type)
            if family not in SSP_TYPE or family == "enum" and not wired:
                continue            # no Enumeration parameter connectors: libcosim's SSP parser aborts on them
            unit = comp.info.unit(v.name)
            if unit and family == "float":
                units[unit] = resolve(unit, comp.info.units)
            enum_type = None
            if family == "enum":
                enum_type = v.declaredType.name
                enumerations[enum_type] = comp.info.enumeration_items(v.name)
            kind = v.causality if v.causality in ("input", "output", "parameter", "calculatedParameter") else \
                "parameter"
            _connector(connectors, v.name, kind, family, unit, enum_type)
        for v, x in list(values.items()):
            if type_family(comp.info.variables[v].type) == "enum" and comp.info.variables[v].start is not None \
                    and int(comp.info.variables[v].start) == x:
                del values[v]       # libcosim's parser aborts on ssv:Enumeration; the FMU's default needs none
                log.append(f"{name}.{v}: enumeration value {_ssv_value(comp, v, x)[1]} is the FMU's start value; "
                           f"left out of resources/{name}.ssv")
        if values:
            ssv = f"resources/{name}.ssv"
            parameter_sets[ssv] = _parameter_set(plan.scenario.name,
                                                 [(v, *_ssv_value(comp, v, x)) for v, x in values.items()])
            bindings = SubElement(element, qualified("ssd", "ParameterBindings"))
            SubElement(bindings, qualified("ssd", "ParameterBinding"), {"source": ssv})
        if len(connectors) == 0:
            element.remove(connectors)
    for (c, v), value in held.items():
        log.append(f"{c}.{v}: constant signal {value:g} is a start value in resources/{c}.ssv")
    return files, parameter_sets, enumerations, units


def _source_element(plan, elements, connections, sampled, ticks, columns, work, log):
    """The signal source's ssd:Component and its connections; its FMU is built in `work`. Returns
    (arcname, FMU path)."""
    outputs = []
    source_connectors = Element(qualified("ssd", "Connectors"))
    for link, spec in sampled:
        comp = plan.components[link.to[0]]
        unit = comp.info.unit(link.to[1])
        label = f"{link.to[0]}_{link.to[1]}"
        outputs.append((label, unit, resolve(unit, comp.info.units) if unit else None,
                        f"{link.key}: {spec['type']} signal into {link.to[0]}.{link.to[1]}"))
        _connector(source_connectors, label, "output", "float", unit)
        SubElement(connections, qualified("ssd", "Connection"),
                   {"startElement": SOURCE_NAME, "startConnector": label,
                    "endElement": link.to[0], "endConnector": link.to[1]})
        log.append(f"{link.key}: {spec['type']} signal into {link.to[0]}.{link.to[1]} sampled every "
                   f"{plan.step:g} s in resources/{SOURCE_NAME}.fmu (output '{label}')")
    table = np.column_stack([ticks] + columns)
    path = _source_fmu(outputs, table, plan.start, plan.stop, plan.step, work)
    arcname = f"resources/{SOURCE_NAME}.fmu"
    element = SubElement(elements, qualified("ssd", "Component"),
                         {"name": SOURCE_NAME, "type": "application/x-fmu-sharedlibrary", "source": arcname})
    element.append(source_connectors)
    return arcname, path


def _connection_elements(plan, connections, log):
    """One ssd:Connection per scenario connection, with a LinearTransformation where the units differ."""
    for link in plan.links:
        if link.source is None:
            continue
        conn = SubElement(connections, qualified("ssd", "Connection"),
                          {"startElement": link.source[0], "startConnector": link.source[1],
                           "endElement": link.to[0], "endConnector": link.to[1]})
        if link.scale != 1.0 or link.offset != 0.0:
            SubElement(conn, qualified("ssc", "LinearTransformation"),
                       {"factor": number(link.scale), "offset": number(link.offset)})
            log.append(f"{link.key}: {link.source[0]}.{link.source[1]} -> {link.to[0]}.{link.to[1]} converts "
                       f"units: LinearTransformation factor {link.scale:.12g}, offset {link.offset:.12g}")


def _definitions(root, enumerations, units):
    """The ssd:Enumerations and ssd:Units of the system (the units that have a definition)."""
    if enumerations:
        enums = SubElement(root, qualified("ssd", "Enumerations"))
        for enum_name, items in enumerations.items():
            en = SubElement(enums, qualified("ssc", "Enumeration"), {"name": enum_name})
            for item, value in items.items():
                SubElement(en, qualified("ssc", "Item"), {"name": item, "value": str(value)})
    defined = {u: d for u, d in units.items() if d is not None}
    if defined:
        node = SubElement(root, qualified("ssd", "Units"))
        for unit_name, unit in defined.items():
            _unit_element(node, unit_name, unit, qualified("ssc", "Unit"), qualified("ssc", "BaseUnit"))


def _write_archive(out, ssd, parameter_sets, files, log):
    """The zip beside `out`, renamed onto it: a failed write leaves no half archive."""
    partial = None
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        partial = out.parent / f".{out.name}.tmp-{os.getpid()}"
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("SystemStructure.ssd", ssd)
            for arcname, data in parameter_sets.items():
                zf.writestr(arcname, data)
            for arcname, path in files.items():
                zf.write(path, arcname)
            zf.writestr("resources/export.log", "\n".join(log) + "\n")
        os.replace(partial, out)
        partial = None
    except OSError as e:
        raise ScenarioError("--out", f"cannot write {out}: {e.strerror or e}") from None
    finally:
        if partial is not None and partial.exists():
            partial.unlink()


def export_ssp(plan, out, check_jacobi=True):
    """Write the SSP archive of a checked Plan to `out`; returns the export log (list of lines). The archive is
    written beside `out` and renamed onto it, so a failed export leaves no half archive. check_jacobi: run the
    short Jacobi check (jacobi_check) and log its warning."""
    out = Path(out)
    _refuse_what_ssp_cannot_say(plan)
    _check_out(out)
    scenario = plan.scenario
    log = [f"scenario {scenario.name}: {len(plan.components)} components, stop {plan.stop:g} s, "
           f"step {plan.run_step:g} s ({plan.algorithm}; the SSP leaves the master algorithm to the tool, our "
           f"annotation {ANNOTATION} records it)"]
    held, sampled, ticks, columns = _signals(plan, log)
    root = Element(qualified("ssd", "SystemStructureDescription"), {"version": "1.0", "name": scenario.name})
    system = SubElement(root, qualified("ssd", "System"), {"name": scenario.name})
    elements = SubElement(system, qualified("ssd", "Elements"))
    files, parameter_sets, enumerations, units = _component_elements(plan, elements, held, sampled, log)
    connections = SubElement(system, qualified("ssd", "Connections"))
    work = Path(tempfile.mkdtemp(prefix="cosim-ssp-"))
    try:
        if sampled:
            arcname, path = _source_element(plan, elements, connections, sampled, ticks, columns, work, log)
            files[arcname] = path
        _connection_elements(plan, connections, log)
        if len(connections) == 0:
            system.remove(connections)
        _definitions(root, enumerations, units)
        experiment = SubElement(root, qualified("ssd", "DefaultExperiment"), {"startTime": number(plan.start),
                                                                              "stopTime": number(plan.stop)})
        experiment.append(write_annotation(plan, SOURCE_NAME if sampled else None))
        ssd = _xml(root)
        validate_ssd(ssd)
        log.append("SystemStructure.ssd validates against the SSP 1.0 schema (fmpy/ssp/schema)")
        warning = jacobi_check(plan) if check_jacobi else None
        if warning:
            log.append(warning)
        _write_archive(out, ssd, parameter_sets, files, log)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return log
