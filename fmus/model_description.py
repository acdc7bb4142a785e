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
    "1/m": ({"m": -1}, 1.0),
    "s/m": ({"s": 1, "m": -1}, 1.0),
    "1/rad": ({"rad": -1}, 1.0),
    "s/rad": ({"s": 1, "rad": -1}, 1.0),
    "N/m": ({"kg": 1, "s": -2}, 1.0),
    "N.m": ({"kg": 1, "m": 2, "s": -2}, 1.0),
    "kg.m2": ({"kg": 1, "m": 2}, 1.0),
    "N.m/rad": ({"kg": 1, "m": 2, "s": -2, "rad": -1}, 1.0),
    "N.m.s/rad": ({"kg": 1, "m": 2, "s": -1, "rad": -1}, 1.0),
    "s": ({"s": 1}, 1.0),
    "rad/(N.m)": ({"rad": 1, "kg": -1, "m": -2, "s": 2}, 1.0),
    "rad/(N.m.s)": ({"rad": 1, "kg": -1, "m": -2, "s": 1}, 1.0),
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
    """The FMI 2.0 co-simulation modelDescription.xml text; variables in value-reference order."""
    root = Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": block, "guid": guid, "description": description,
        "author": "eps-cosim", "version": version, "generationTool": generation_tool,
        "variableNamingConvention": "structured", "numberOfEventIndicators": "0"})
    SubElement(root, "CoSimulation", {
        "modelIdentifier": block, "needsExecutionTool": "true",
        "canHandleVariableCommunicationStepSize": "true", "canInterpolateInputs": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false", "canNotUseMemoryManagementFunctions": "true",
        "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
        "providesDirectionalDerivative": "false"})
    units = SubElement(root, "UnitDefinitions")
    for name in sorted({v.unit for v in variables}):
        if name not in UNITS:
            raise ValueError(f"{block}.{next(v.name for v in variables if v.unit == name)}: unit {name!r} "
                             "is not in fmus.model_description.UNITS")
        exps, factor = UNITS[name]
        u = SubElement(units, "Unit", {"name": name})
        attrs = {b: str(exps[b]) for b in BASE_ORDER if b in exps}
        if factor != 1.0:
            attrs["factor"] = _fmt(factor)
        SubElement(u, "BaseUnit", attrs)
    enums = [v for v in variables if v.enum]
    if enums:
        types = SubElement(root, "TypeDefinitions")
        for v in enums:
            st = SubElement(types, "SimpleType", {"name": enum_type_name(block, v)})
            en = SubElement(st, "Enumeration")
            for i, item in enumerate(v.enum):
                SubElement(en, "Item", {"name": item, "value": str(i + 1)})
    cats = SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES.items():
        SubElement(cats, "Category", {"name": name, "description": text})
    SubElement(root, "DefaultExperiment", {k: _fmt(x) for k, x in default_experiment.items()})
    mv = SubElement(root, "ModelVariables")
    index = {}
    for vr, v in enumerate(variables):
        index[v.name] = vr + 1
        attrs = {"name": v.name, "valueReference": str(vr), "description": v.description,
                 "causality": v.causality, "variability": v.variability}
        if v.causality == "output":
            attrs["initial"] = "calculated"
        sv = SubElement(mv, "ScalarVariable", attrs)
        if v.enum:
            e = {"declaredType": enum_type_name(block, v)}
            if v.causality != "output":
                e["start"] = str(v.enum.index(v.start) + 1)
            SubElement(sv, "Enumeration", e)
        else:
            r = {"unit": v.unit}
            if v.min is not None:
                r["min"] = _fmt(v.min)
            if v.max is not None:
                r["max"] = _fmt(v.max)
            if v.causality != "output":
                r["start"] = _fmt(v.start)
            SubElement(sv, "Real", r)
    ms = SubElement(root, "ModelStructure")
    outputs = [v for v in variables if v.causality == "output"]
    node = SubElement(ms, "Outputs")
    for v in outputs:  # direct feedthrough only; "" = none
        deps = " ".join(str(index[d]) for d in v.depends_on)
        attrs = {"index": str(index[v.name]), "dependencies": deps}
        if deps:
            attrs["dependenciesKind"] = " ".join("dependent" for _ in v.depends_on)
        SubElement(node, "Unknown", attrs)
    node = SubElement(ms, "InitialUnknowns")
    for v in outputs:  # at initialization an output may depend on any parameter or input
        SubElement(node, "Unknown", {"index": str(index[v.name])})
    indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="unicode") + "\n"
