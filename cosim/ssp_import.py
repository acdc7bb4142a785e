"""Import an SSP 1.0 archive (ours or another tool's) as a Scenario that cosim runs.

load_ssp(path) reads SystemStructure.ssd: FMU components, their parameter bindings (.ssv files or inline
parameter sets, with prefix), connections with LinearTransformation, connector units and the
DefaultExperiment. Everything else in the SSD is reported by name in Scenario.ssp_warnings, never skipped
silently. A LinearTransformation replaces the unit conversion of its connection; without one, connected
units are converted from the FMUs' UnitDefinitions as for any scenario.
SSP 1.0 has no step size: run.step is the smallest DefaultExperiment stepSize of the FMUs (or --set run.step).
"""
import atexit
import shutil
import tempfile
import zipfile
from pathlib import Path

from lxml import etree

from .errors import ScenarioError
from .fmu import read_fmu, type_family
from .scenario import from_dict
from .ssp_export import NS as EXPORT_NS, SSP_TYPE

NS = {**EXPORT_NS, "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping"}
FMU_TYPE = "application/x-fmu-sharedlibrary"
SSV_TYPE = "application/x-ssp-parameter-set"
VALUE_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")
# elements read here; the value is the set of child elements understood (anything else is reported)
UNDERSTOOD = {
    "ssd:SystemStructureDescription": {"ssd:System", "ssd:Units", "ssd:Enumerations", "ssd:DefaultExperiment"},
    "ssd:System": {"ssd:Elements", "ssd:Connections"},
    "ssd:Elements": {"ssd:Component"},
    "ssd:Component": {"ssd:Connectors", "ssd:ParameterBindings"},
    "ssd:Connectors": {"ssd:Connector"},
    "ssd:Connector": {f"ssc:{t}" for t in VALUE_TYPES},
    "ssd:ParameterBindings": {"ssd:ParameterBinding"},
    "ssd:ParameterBinding": {"ssd:ParameterValues"},
    "ssd:ParameterValues": {"ssv:ParameterSet"},
    "ssd:Connections": {"ssd:Connection"},
    "ssd:Connection": {"ssc:LinearTransformation"},
    "ssd:Units": {"ssc:Unit"},
    "ssd:Enumerations": {"ssc:Enumeration"},
}


def _tag(element):
    qname = etree.QName(element)
    prefix = next((p for p, uri in NS.items() if uri == qname.namespace), qname.namespace)
    return f"{prefix}:{qname.localname}"


def _label(element):
    name = element.get("name")
    return _tag(element) + (f" '{name}'" if name else "")


def _unread_children(element, where, warnings):
    """Warn about every child element of `element` that the importer does not apply."""
    allowed = UNDERSTOOD.get(_tag(element), set())
    for child in element:
        if not isinstance(child.tag, str):
            continue            # comments
        if _tag(child) not in allowed:
            warnings.append(f"{where}: {_label(child)} is not supported by the importer and was ignored")


def _parameter_values(parameter_set, prefix, where, warnings):
    """{name: (SSV type, value text)} of an ssv:ParameterSet, names with `prefix` stripped."""
    values = {}
    for p in parameter_set.findall("ssv:Parameters/ssv:Parameter", NS):
        name = p.get("name")
        typed = [c for c in p if isinstance(c.tag, str) and etree.QName(c).localname in VALUE_TYPES]
        if not typed:
            warnings.append(f"{where}: parameter '{name}' has no Real/Integer/Boolean/String/Enumeration value; "
                            f"ignored")
            continue
        if prefix and not name.startswith(prefix):
            warnings.append(f"{where}: parameter '{name}' lacks the binding's prefix '{prefix}'; ignored")
            continue
        values[name[len(prefix):] if prefix else name] = (etree.QName(typed[0]).localname, typed[0].get("value"))
    return values


def _typed(kind, text, where):
    try:
        if kind == "Real":
            return float(text)
        if kind == "Integer":
            return int(text)
        if kind == "Boolean":
            return {"true": True, "false": False, "1": True, "0": False}[text.strip()]
    except (ValueError, KeyError):
        raise ScenarioError(where, f"{kind} value '{text}' is not valid") from None
    return text                 # String, Enumeration item name


def load_ssp(path, overrides=None):
    """A validated Scenario from an .ssp archive; its ssp_warnings list everything not applied."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(None, f"SSP file not found: {path}")
    try:
        archive = zipfile.ZipFile(path)
    except zipfile.BadZipFile:
        raise ScenarioError(None, f"{path.name} is not an SSP archive (not a zip file)") from None
    unzip = Path(tempfile.mkdtemp(prefix="cosim-ssp-import-"))
    atexit.register(shutil.rmtree, unzip, True)
    with archive:
        if "SystemStructure.ssd" not in archive.namelist():
            raise ScenarioError(None, f"{path.name} has no SystemStructure.ssd")
        archive.extractall(unzip)
    try:
        root = etree.parse(str(unzip / "SystemStructure.ssd")).getroot()
    except etree.XMLSyntaxError as e:
        raise ScenarioError("SystemStructure.ssd", f"invalid XML: {e}") from None
    if _tag(root) != "ssd:SystemStructureDescription":
        raise ScenarioError("SystemStructure.ssd", f"root element is {_tag(root)}, not ssd:SystemStructureDescription")
    warnings = []
    _unread_children(root, "SystemStructure.ssd", warnings)
    system = root.find("ssd:System", NS)
    if system is None:
        raise ScenarioError("SystemStructure.ssd", "no ssd:System element: nothing to run")
    where_system = f"System '{system.get('name')}'"
    _unread_children(system, where_system, warnings)

    components, values = {}, {}
    elements = system.find("ssd:Elements", NS)
    for element in (elements if elements is not None else []):
        if not isinstance(element.tag, str):
            continue
        if _tag(element) != "ssd:Component":
            warnings.append(f"{where_system}: {_label(element)} is not supported by the importer and was ignored")
            continue
        name = element.get("name")
        where = f"Component '{name}'"
        kind = element.get("type", FMU_TYPE)
        if kind != FMU_TYPE:
            raise ScenarioError(where, f"type '{kind}' is not supported (only {FMU_TYPE})")
        fmu = (unzip / element.get("source")).resolve()
        if not fmu.is_file():
            raise ScenarioError(f"{where}.source", f"'{element.get('source')}' is not in the archive")
        components[name] = {"fmu": str(fmu)}
        _unread_children(element, where, warnings)
        info = read_fmu(fmu, f"{where}.source")
        for connector in element.findall("ssd:Connectors/ssd:Connector", NS):
            _unread_children(connector, f"{where} connector '{connector.get('name')}'", warnings)
            _check_connector(info, connector, where, warnings)
        values[name] = {}
        for binding in element.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            _unread_children(binding, f"{where} ParameterBinding", warnings)
            prefix = binding.get("prefix", "")
            if binding.get("type", SSV_TYPE) != SSV_TYPE:
                warnings.append(f"{where}: ParameterBinding of type '{binding.get('type')}' is not supported; ignored")
                continue
            if binding.get("source"):
                ssv = unzip / binding.get("source")
                if not ssv.is_file():
                    raise ScenarioError(f"{where} ParameterBinding", f"'{binding.get('source')}' is not in the archive")
                sets = [etree.parse(str(ssv)).getroot()]
            else:
                sets = binding.findall("ssd:ParameterValues/ssv:ParameterSet", NS)
            for parameter_set in sets:
                values[name].update(_parameter_values(parameter_set, prefix, f"{where} ParameterBinding", warnings))

    connections = []
    for i, c in enumerate(system.findall("ssd:Connections/ssd:Connection", NS)):
        where = f"Connection {c.get('startElement')}.{c.get('startConnector')} -> {c.get('endElement')}.{c.get('endConnector')}"
        _unread_children(c, where, warnings)
        if c.get("startElement") is None or c.get("endElement") is None:
            warnings.append(f"{where}: connections to the system's own connectors are not supported; ignored")
            continue
        entry = {"from": f"{c.get('startElement')}.{c.get('startConnector')}",
                 "to": f"{c.get('endElement')}.{c.get('endConnector')}"}
        lt = c.find("ssc:LinearTransformation", NS)
        if lt is not None:
            entry["transformation"] = {"factor": float(lt.get("factor", 1.0)), "offset": float(lt.get("offset", 0.0))}
        connections.append(entry)

    for name, spec in components.items():
        info = read_fmu(spec["fmu"])
        for var, (kind, text) in values[name].items():
            if var not in info.variables:
                raise ScenarioError(f"Component '{name}' ParameterBinding", f"no variable '{var}' in "
                                                                            f"{Path(spec['fmu']).name}")
            causality = info.variables[var].causality
            section = "parameters" if causality in ("parameter", "structuralParameter") else "start"
            spec.setdefault(section, {})[var] = _typed(kind, text, f"Component '{name}' parameter '{var}'")

    run = _run_settings(root, components, warnings)
    data = {"name": system.get("name") or root.get("name") or path.stem,
            "description": f"imported from {path.name}", "components": components, "connections": connections,
            "run": run}
    scenario = from_dict(data, base_dir=unzip, overrides=overrides)
    scenario.ssp_warnings = warnings
    return scenario


def _check_connector(info, connector, where, warnings):
    """Warn when a connector's declared type or unit differs from its FMU variable's."""
    name = connector.get("name")
    if name not in info.variables:
        raise ScenarioError(f"{where} connector '{name}'", f"no variable '{name}' in {info.path.name}")
    typed = [c for c in connector if isinstance(c.tag, str) and etree.QName(c).localname in VALUE_TYPES]
    if not typed:
        return
    declared = etree.QName(typed[0]).localname
    family = type_family(info.variables[name].type)
    if SSP_TYPE.get(family) != declared:
        warnings.append(f"{where} connector '{name}': declared {declared}, the FMU variable is "
                        f"{info.variables[name].type} (the FMU's type is used)")
    unit = typed[0].get("unit")
    if unit and info.unit(name) and unit != info.unit(name):
        warnings.append(f"{where} connector '{name}': unit '{unit}' differs from the FMU's '{info.unit(name)}' "
                        f"(the FMU's unit is used)")


def _run_settings(root, components, warnings):
    """run: start/stop from the DefaultExperiment (else the FMUs'), step from the FMUs' stepSize."""
    experiments = [read_fmu(spec["fmu"]).model_description.defaultExperiment for spec in components.values()]
    experiments = [e for e in experiments if e is not None]
    run = {"algorithm": "jacobi"}
    de = root.find("ssd:DefaultExperiment", NS)
    if de is not None:
        _unread_children(de, "DefaultExperiment", warnings)
        if de.get("startTime") is not None:
            run["start"] = float(de.get("startTime"))
        if de.get("stopTime") is not None:
            run["stop"] = float(de.get("stopTime"))
    if "stop" not in run:
        stops = [float(e.stopTime) for e in experiments if e.stopTime is not None]
        if stops:
            run["stop"] = min(stops)
            warnings.append(f"no DefaultExperiment stopTime in the SSD: run.stop = {run['stop']:g} from the FMUs")
    steps = [float(e.stepSize) for e in experiments if e.stepSize is not None]
    if steps:
        run["step"] = min(steps)
    return run
