"""modelDescription.xml for the EPS blocks, written from their ``Var`` declarations.

pythonfmu's own writer emits no units, no InitialUnknowns and no dependencies; this one writes the
complete FMI 2.0 description: UnitDefinitions in SI base units, a unit and description on every
variable, min/max, Enumeration types, Outputs and InitialUnknowns with dependencies, DefaultExperiment.
"""
from xml.etree.ElementTree import Element, SubElement, indent, tostring

# unit name -> ({base unit: exponent}, factor); every unit any block uses must be here
UNITS = {
    "1": ({}, 1.0),
    "rad": ({"rad": 1}, 1.0),
    "rad/s": ({"rad": 1, "s": -1}, 1.0),
    "rad/s2": ({"rad": 1, "s": -2}, 1.0),
    "m": ({"m": 1}, 1.0),
    "m/s": ({"m": 1, "s": -1}, 1.0),
    "1/s": ({"s": -1}, 1.0),
    "1/s2": ({"s": -2}, 1.0),
    "1/m": ({"m": -1}, 1.0),
    "s/m": ({"s": 1, "m": -1}, 1.0),
    "1/rad": ({"rad": -1}, 1.0),
    "s/rad": ({"s": 1, "rad": -1}, 1.0),
    "N/m": ({"kg": 1, "s": -2}, 1.0),
    "N.m": ({"kg": 1, "m": 2, "s": -2}, 1.0),
    "N.m/s": ({"kg": 1, "m": 2, "s": -3}, 1.0),
    "N.m/s2": ({"kg": 1, "m": 2, "s": -4}, 1.0),
    "N.m/(rad.s)": ({"kg": 1, "m": 2, "s": -3, "rad": -1}, 1.0),
    "kg.m2": ({"kg": 1, "m": 2}, 1.0),
    "N.m/rad": ({"kg": 1, "m": 2, "s": -2, "rad": -1}, 1.0),
    "N.m.s/rad": ({"kg": 1, "m": 2, "s": -1, "rad": -1}, 1.0),
    "rad/(N.m.s)": ({"rad": 1, "kg": -1, "m": -2, "s": 1}, 1.0),
    "rad/(N.m.s2)": ({"rad": 1, "kg": -1, "m": -2}, 1.0),
}
BASE_ORDER = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
LOG_CATEGORIES = {
    "logStatusWarning": "Messages with status fmi2Warning",
    "logStatusError": "Messages with status fmi2Error",
    "logStatusFatal": "Messages with status fmi2Fatal",
    "logAll": "All messages",
}


def _fmt(x):
    return repr(float(x))


def enum_type_name(block, var):
    return f"{block}.{var.name}"


def fmi2_model_description(block, description, variables, guid, default_experiment, generation_tool,
                           version="0.1.0"):
    """The FMI 2.0 co-simulation modelDescription.xml of a pythonfmu FMU; variables in value-reference order.

    needsExecutionTool is false: in FMI 2.0 it means the FMU only talks to a separate tool that computes the
    model (tool coupling). These FMUs compute the model themselves, in an embedded interpreter; libpython, numpy
    and scipy are run-time libraries they link against, which FMI 2.0 has no attribute for (docs/model.md)."""
    cs = {"modelIdentifier": block, "needsExecutionTool": "false", "canHandleVariableCommunicationStepSize": "true",
          "canInterpolateInputs": "false", "canBeInstantiatedOnlyOncePerProcess": "false", **FMU_STATE_2}
    return fmi2_document(block, description, variables, guid, default_experiment, generation_tool,
                         {"CoSimulation": cs}, version=version)


NATIVE_UNITS = {"s": ({"s": 1}, 1.0)}
NATIVE_CAPABILITIES = {"needsExecutionTool": "false", "canBeInstantiatedOnlyOncePerProcess": "false"}
FMU_STATE_2 = {"canNotUseMemoryManagementFunctions": "true", "canGetAndSetFMUstate": "true",
               "canSerializeFMUstate": "true", "providesDirectionalDerivative": "false"}
FMU_STATE_3 = {"canGetAndSetFMUState": "true", "canSerializeFMUState": "true",
               "providesDirectionalDerivatives": "false", "providesAdjointDerivatives": "false",
               "providesPerElementDependencies": "false"}


def _unit_definitions(root, block, units):
    table = {**NATIVE_UNITS, **UNITS}
    node = SubElement(root, "UnitDefinitions")
    for name in sorted(units):
        if name not in table:
            raise ValueError(f"{block}: unit {name!r} is not in fmus.model_description.UNITS")
        exps, factor = table[name]
        u = SubElement(node, "Unit", {"name": name})
        attrs = {b: str(exps[b]) for b in BASE_ORDER if b in exps}
        if factor != 1.0:
            attrs["factor"] = _fmt(factor)
        SubElement(u, "BaseUnit", attrs)


def _log_categories(root):
    cats = SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES.items():
        SubElement(cats, "Category", {"name": name, "description": text})


def _native_structure(variables, states):
    """(state names, derivative names, {output name: sorted dependency names}, initial unknown names)."""
    by_name = {v.name: v for v in variables}
    for state, der, _ in states:
        if state not in by_name or der not in by_name:
            raise ValueError(f"state {state!r} / derivative {der!r} is not a declared variable")
    state_names = [s for s, _, _ in states]
    deps = {v.name: state_names + list(v.depends_on) for v in variables if v.causality == "output"}
    initial = {v.name for v in variables if v.causality == "output"}
    initial |= {n for s, d, _ in states for n in (s, d) if by_name[n].causality in ("output", "local")}
    return state_names, [d for _, d, _ in states], deps, initial


def _type_attributes(block, v, calculated, nominal, derivative_ref):
    """The type-specific attributes of a variable, the same in FMI 2.0 and 3.0: declaredType for an
    Enumeration; unit, min, max, nominal and derivative for a real; start unless calculated."""
    if v.enum:
        out = {"declaredType": enum_type_name(block, v)}
        if not calculated:
            out["start"] = str(v.enum.index(v.start) + 1)
        return out
    out = {"unit": v.unit}
    for key, value in (("min", v.min), ("max", v.max), ("nominal", nominal.get(v.name))):
        if value is not None:
            out[key] = _fmt(value)
    if derivative_ref is not None:
        out["derivative"] = str(derivative_ref)
    if not calculated:
        out["start"] = _fmt(v.start)
    return out


def fmi2_native_model_description(block, description, variables, guid, default_experiment, generation_tool,
                                  states, source_files, version="0.1.0", derivative_order=0):
    """FMI 2.0 modelDescription.xml of a native FMU offering both ModelExchange and CoSimulation;
    derivative_order 1: it interpolates inputs and gives output derivatives of order 1."""
    me = {"modelIdentifier": block, **NATIVE_CAPABILITIES, "completedIntegratorStepNotNeeded": "true", **FMU_STATE_2}
    cs = {"modelIdentifier": block, **NATIVE_CAPABILITIES, "canHandleVariableCommunicationStepSize": "true",
          "canInterpolateInputs": "true" if derivative_order else "false",
          "maxOutputDerivativeOrder": str(derivative_order), "canRunAsynchronuously": "false",
          **FMU_STATE_2}
    return fmi2_document(block, description, variables, guid, default_experiment, generation_tool,
                         {"ModelExchange": me, "CoSimulation": cs}, states, source_files, version)


def fmi2_document(block, description, variables, guid, default_experiment, generation_tool, interfaces,
                  states=(), source_files=(), version="0.1.0"):
    """The one FMI 2.0 writer: interfaces {element name: attributes}; states [(state, derivative, nominal)]
    for Model Exchange; every variable with a unit and a description, Outputs with their direct
    dependencies, Derivatives, InitialUnknowns."""
    root = Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": block, "guid": guid, "description": description,
        "author": "eps-cosim", "version": version, "generationTool": generation_tool,
        "variableNamingConvention": "structured", "numberOfEventIndicators": "0"})
    for tag, attrs in interfaces.items():
        interface = SubElement(root, tag, attrs)
        if source_files:
            files = SubElement(interface, "SourceFiles")
            for name in source_files:
                SubElement(files, "File", {"name": name})
    _unit_definitions(root, block, {v.unit for v in variables if not v.enum})
    enums = [v for v in variables if v.enum]
    if enums:
        types = SubElement(root, "TypeDefinitions")
        for v in enums:
            en = SubElement(SubElement(types, "SimpleType", {"name": enum_type_name(block, v)}), "Enumeration")
            for i, item in enumerate(v.enum):
                SubElement(en, "Item", {"name": item, "value": str(i + 1)})
    _log_categories(root)
    SubElement(root, "DefaultExperiment", {k: _fmt(x) for k, x in default_experiment.items()})
    state_names, der_names, deps, initial = _native_structure(variables, states)
    index = {v.name: vr + 1 for vr, v in enumerate(variables)}
    derivative_of = {d: s for s, d, _ in states}
    nominal = {s: n for s, _, n in states}
    mv = SubElement(root, "ModelVariables")
    for vr, v in enumerate(variables):
        attrs = {"name": v.name, "valueReference": str(vr), "description": v.description,
                 "causality": v.causality, "variability": v.variability}
        if v.causality in ("output", "local"):
            attrs["initial"] = "calculated"
        sv = SubElement(mv, "ScalarVariable", attrs)
        typed = _type_attributes(block, v, "initial" in attrs, nominal,
                                 index[derivative_of[v.name]] if v.name in derivative_of else None)
        SubElement(sv, "Enumeration" if v.enum else "Real", typed)
    ms = SubElement(root, "ModelStructure")
    node = SubElement(ms, "Outputs")
    for v in variables:
        if v.causality == "output":
            d = sorted(index[n] for n in set(deps[v.name]))
            SubElement(node, "Unknown", {"index": str(index[v.name]), "dependencies": " ".join(map(str, d)),
                                         "dependenciesKind": " ".join("dependent" for _ in d)})
    if der_names:
        node = SubElement(ms, "Derivatives")
        for name in der_names:
            SubElement(node, "Unknown", {"index": str(index[name])})
    node = SubElement(ms, "InitialUnknowns")
    for i in sorted(index[n] for n in initial):
        SubElement(node, "Unknown", {"index": str(i)})
    indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="unicode") + "\n"


def fmi3_model_description(block, description, variables, token, default_experiment, generation_tool, states,
                           version="0.1.0", derivative_order=0):
    """FMI 3.0 modelDescription.xml of a native FMU offering both ModelExchange and CoSimulation.

    Value references are the FMI 2 ones (index in ``variables``); the independent variable ``time`` comes
    after them (vr = len(variables)). Enumerations are FMI 3 Enumeration variables (Int64 access)."""
    root = Element("fmiModelDescription", {
        "fmiVersion": "3.0", "modelName": block, "instantiationToken": token, "description": description,
        "author": "eps-cosim", "version": version, "generationTool": generation_tool,
        "variableNamingConvention": "structured"})
    SubElement(root, "ModelExchange", {"modelIdentifier": block, **NATIVE_CAPABILITIES, **FMU_STATE_3,
                                       "needsCompletedIntegratorStep": "false",
                                       "providesEvaluateDiscreteStates": "false"})
    SubElement(root, "CoSimulation", {
        "modelIdentifier": block, **NATIVE_CAPABILITIES, **FMU_STATE_3,
        "canHandleVariableCommunicationStepSize": "true", "maxOutputDerivativeOrder": str(derivative_order),
        "providesIntermediateUpdate": "false", "mightReturnEarlyFromDoStep": "false",
        "canReturnEarlyAfterIntermediateUpdate": "false", "hasEventMode": "true",
        "providesEvaluateDiscreteStates": "false"})
    _unit_definitions(root, block, {v.unit for v in variables if not v.enum} | {"s"})
    enums = [v for v in variables if v.enum]
    if enums:
        types = SubElement(root, "TypeDefinitions")
        for v in enums:
            et = SubElement(types, "EnumerationType", {"name": enum_type_name(block, v)})
            for i, item in enumerate(v.enum):
                SubElement(et, "Item", {"name": item, "value": str(i + 1)})
    _log_categories(root)
    SubElement(root, "DefaultExperiment", {k: _fmt(x) for k, x in default_experiment.items()})
    state_names, der_names, deps, initial = _native_structure(variables, states)
    vr_of = {v.name: vr for vr, v in enumerate(variables)}
    derivative_of = {d: s for s, d, _ in states}
    nominal = {s: n for s, _, n in states}
    mv = SubElement(root, "ModelVariables")
    for vr, v in enumerate(variables):
        attrs = {"name": v.name, "valueReference": str(vr), "description": v.description,
                 "causality": v.causality, "variability": v.variability}
        if v.causality in ("output", "local"):
            attrs["initial"] = "calculated"
        attrs.update(_type_attributes(block, v, "initial" in attrs, nominal,
                                      vr_of[derivative_of[v.name]] if v.name in derivative_of else None))
        SubElement(mv, "Enumeration" if v.enum else "Float64", attrs)
    SubElement(mv, "Float64", {"name": "time", "valueReference": str(len(variables)),
                               "description": "Simulation time", "causality": "independent",
                               "variability": "continuous", "unit": "s"})
    ms = SubElement(root, "ModelStructure")
    for v in variables:
        if v.causality == "output":
            d = sorted(vr_of[n] for n in set(deps[v.name]))
            SubElement(ms, "Output", {"valueReference": str(vr_of[v.name]), "dependencies": " ".join(map(str, d)),
                                      "dependenciesKind": " ".join("dependent" for _ in d)})
    for name in der_names:
        SubElement(ms, "ContinuousStateDerivative", {"valueReference": str(vr_of[name])})
    for vr in sorted(vr_of[n] for n in initial):
        SubElement(ms, "InitialUnknown", {"valueReference": str(vr)})
    indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="unicode") + "\n"


def fmi3_build_description(block, source_files, description=""):
    """sources/buildDescription.xml of an FMI 3.0 source FMU: one C99 source file set, libm."""
    root = Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    bc = SubElement(root, "BuildConfiguration", {"modelIdentifier": block, "description": description})
    fs = SubElement(bc, "SourceFileSet", {"language": "C99"})
    for name in source_files:
        SubElement(fs, "SourceFile", {"name": name})
    SubElement(bc, "Library", {"name": "m", "external": "true", "description": "C math library"})
    indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="unicode") + "\n"


def fmi2_integer_enumerations(xml):
    """The FMI 2.0 modelDescription `xml` with every Enumeration variable declared as an Integer, for importers
    without Enumeration support (libcosim, Ecos): min and max are the smallest and largest item values, the start
    value stays, and the description lists the items ("1 = off, 2 = ..."). The items come from the variable's
    declared type, so new items appear by themselves. The binary needs no change: FMI 2.0 reads and writes an
    Enumeration with fmi2GetInteger/fmi2SetInteger, by the same value reference."""
    from xml.etree.ElementTree import fromstring
    root = fromstring(xml)
    types = root.find("TypeDefinitions")
    items = {}
    for simple in list(types) if types is not None else []:
        enumeration = simple.find("Enumeration")
        if enumeration is not None:
            items[simple.get("name")] = [(i.get("name"), int(i.get("value"))) for i in enumeration]
            types.remove(simple)
    if types is not None and not len(types):
        root.remove(types)
    for variable in root.find("ModelVariables"):
        typed = variable.find("Enumeration")
        if typed is None:
            continue
        declared = items[typed.get("declaredType")]
        values = [value for _, value in declared]
        attrs = {"min": str(min(values)), "max": str(max(values))}
        if typed.get("start") is not None:
            attrs["start"] = typed.get("start")
        typed.tag, typed.attrib = "Integer", attrs
        listed = ", ".join(f"{value} = {name}" for name, value in declared)
        variable.set("description", f"{variable.get('description', '')} (Integer: {listed})".lstrip())
    indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="unicode") + "\n"
