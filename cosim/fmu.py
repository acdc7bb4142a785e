"""Reading FMU model descriptions: variables, types, units, enumerations and output dependencies."""
import re
import zipfile
from pathlib import Path

from fmpy import read_model_description
from fmpy.model_description import ValidationError

from .errors import ScenarioError
from .units import unit_definitions

FLOAT_TYPES = {"Real", "Float64", "Float32"}
INT_TYPES = {"Integer", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64"}


def type_family(type_name):
    """'float', 'int', 'enum', 'bool', 'string' or the FMI type name for types the master cannot exchange."""
    if type_name in FLOAT_TYPES:
        return "float"
    if type_name in INT_TYPES:
        return "int"
    return {"Enumeration": "enum", "Boolean": "bool", "String": "string"}.get(type_name, type_name)


ELEMENT = re.compile(r"^(.+)\[\s*(\d+(?:\s*,\s*\d+)*)\s*\]$")


def split_element(name):
    """('y', (2,)) for an array element name 'y[2]' ('A[1,2]': ('A', (1, 2)), 1-based), or (name, None)."""
    match = ELEMENT.match(name)
    if not match:
        return name, None
    return match.group(1), tuple(int(i) for i in match.group(2).split(","))


def element_name(base, index):
    """'A[1,2]' for base 'A' and the 1-based index (1, 2)."""
    return f"{base}[{','.join(str(i) for i in index)}]"


def array_element(variables, name):
    """(array, 1-based index) when `name` is an element of an array variable in `variables` ('y[2]'), else
    (name, None); a variable whose own name has brackets (FMI 2 flat names like 'K[1]') is itself."""
    if dict.__contains__(variables, name):
        return name, None
    base, index = split_element(name)
    if index is not None and dict.__contains__(variables, base) and dict.__getitem__(variables, base).dimensions:
        return base, index
    return name, None


class VariableTable(dict):
    """{name: fmpy ModelVariable}, where an array element's name ('y[2]', 'A[1,2]') gives its array's variable
    (which value reference to call, its type, causality and unit). Whether the index is within the array's
    current size is the component's to check (its sizes may be structural parameters, cosim.plan)."""

    def __missing__(self, name):
        base, index = split_element(name)
        if index is not None and dict.__contains__(self, base) and dict.__getitem__(self, base).dimensions:
            return dict.__getitem__(self, base)
        raise KeyError(name)

    def __contains__(self, name):
        if dict.__contains__(self, name):
            return True
        base, index = split_element(name)
        return index is not None and dict.__contains__(self, base) and bool(dict.__getitem__(self, base).dimensions)

    def get(self, name, default=None):
        try:
            return self[name]
        except KeyError:
            return default


class FmuInfo:
    """What the master needs from one FMU's modelDescription.xml.

    Attributes: path, model_description, fmi_version (2 or 3), variables ({name: fmpy ModelVariable}),
    units ({unit name: units.Unit} from UnitDefinitions).
    """

    def __init__(self, path, model_description):
        self.path = Path(path)
        self.model_description = model_description
        self.fmi_version = model_description.fmiMajorVersion
        self.variables = VariableTable((v.name, v) for v in model_description.modelVariables)
        self.units = unit_definitions(model_description)
        self._inputs = [v.name for v in model_description.modelVariables if v.causality == "input"]
        self._clocks = None
        self.entries = None   # the archive's file names (read_fmu)
        self._dependencies = {}
        for unknown in model_description.outputs:
            deps = unknown.dependencies
            self._dependencies[unknown.variable.name] = None if deps is None else {d.name for d in deps}

    @property
    def inputs(self):
        """Names of the input variables."""
        return list(self._inputs)

    @property
    def outputs(self):
        """Names of the output variables."""
        return [v.name for v in self.model_description.modelVariables if v.causality == "output"]

    def declared_dependencies(self, output):
        """Set of variables `output` declares it depends on directly, or None when it declares nothing."""
        deps = self._dependencies.get(output)
        return None if deps is None else set(deps)

    def unit(self, name):
        """The unit of a variable (its own or its declared type's), or None."""
        v = self.variables[name]
        if v.unit:
            return v.unit
        if v.declaredType is not None and v.declaredType.unit:
            return v.declaredType.unit
        return None

    def enumeration_items(self, name):
        """{item name: integer value} of an Enumeration variable, {} for other types."""
        v = self.variables[name]
        if v.declaredType is None or v.type != "Enumeration":
            return {}
        return {item.name: int(item.value) for item in v.declaredType.items}

    def supports_co_simulation(self):
        return self.model_description.coSimulation is not None

    def clock(self, name):
        """The attributes of FMI 3 Clock variable `name` that fmpy does not keep (intervalVariability,
        intervalDecimal, shiftDecimal, intervalCounter, shiftCounter, resolution, priority, canBeDeactivated),
        as strings; {} for a variable that is not a Clock."""
        if self._clocks is None:
            self._clocks = {}
            try:
                import xml.etree.ElementTree as ET
                with zipfile.ZipFile(self.path) as zf:
                    root = ET.fromstring(zf.read("modelDescription.xml"))
                for element in root.iter("Clock"):
                    self._clocks[element.get("name")] = dict(element.attrib)
            except (OSError, KeyError, zipfile.BadZipFile, ET.ParseError):
                pass
        return self._clocks.get(name, {})


_CACHE = {}


def read_fmu(path, key=None, interface="co_simulation"):
    """FmuInfo of the FMU at `path` (cached by path and mtime); errors name `key`.

    interface: 'co_simulation' or 'model_exchange', the interface the FMU must offer."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(key, f"FMU file not found: {path}")
    stamp = (str(path.resolve()), path.stat().st_mtime_ns)
    info = _CACHE.get(stamp)
    if info is not None:
        return _offers(info, interface, key)
    if not zipfile.is_zipfile(path):  # fmpy would also read a bare modelDescription.xml
        raise ScenarioError(key, f"{path.name} is not an FMU (an FMU is a zip archive)")
    try:
        md = read_model_description(str(path))
    except ValidationError as e:
        problems = getattr(e, "problems", None) or [str(e)]
        raise ScenarioError(key, f"invalid modelDescription.xml in {path.name}: {problems[0]}") from None
    except Exception as e:  # not a zip, no modelDescription.xml, unsupported version, ...
        raise ScenarioError(key, f"cannot read FMU {path.name}: {e}") from None
    if md.fmiMajorVersion not in (2, 3):
        raise ScenarioError(key, f"{path.name} is an FMI {md.fmiVersion} FMU; the master runs FMI 2.0 and 3.0")
    info = FmuInfo(path, md)
    with zipfile.ZipFile(path) as zf:
        info.entries = set(zf.namelist())
    _CACHE[stamp] = info
    return _offers(info, interface, key)


def _offers(info, interface, key):
    """`info`, or a ScenarioError naming `key` when the FMU lacks `interface`."""
    md = info.model_description
    if interface == "model_exchange" and md.modelExchange is None:
        raise ScenarioError(key, f"{info.path.name} has no Model Exchange interface (interface: model_exchange)")
    if interface == "scheduled_execution" and getattr(md, "scheduledExecution", None) is None:
        raise ScenarioError(key, f"{info.path.name} has no Scheduled Execution interface (interface: "
                                 f"scheduled_execution)")
    if interface == "co_simulation" and not info.supports_co_simulation():
        offered = [name for name, element in (("model_exchange", md.modelExchange),
                                              ("scheduled_execution", getattr(md, "scheduledExecution", None)))
                   if element is not None]
        hint = f"; it offers interface: {' or '.join(offered)}" if offered else ""
        raise ScenarioError(key, f"{info.path.name} is not a co-simulation FMU{hint}")
    element = {"model_exchange": md.modelExchange, "scheduled_execution": getattr(md, "scheduledExecution", None)
               }.get(interface, md.coSimulation)
    binary = binary_path(info.fmi_version, element.modelIdentifier)
    if info.entries is not None and binary not in info.entries:
        shipped = sorted({e.split("/")[1] for e in info.entries if e.startswith("binaries/") and e.count("/") >= 2})
        what = (f"binaries for {', '.join(shipped)} only" if shipped else
                "sources only" if any(e.startswith("sources/") for e in info.entries) else "no binaries")
        raise ScenarioError(key, f"{info.path.name} has no binary for this platform ({binary}): it ships {what}; "
                                 f"build the binary first (fmpy.util.compile_platform_binary builds one from sources)")
    return info


def binary_path(fmi_version, identifier):
    """Where an FMU keeps its shared library for this platform."""
    from fmpy import platform, platform_tuple, sharedLibraryExtension
    folder = platform if fmi_version == 2 else platform_tuple
    return f"binaries/{folder}/{identifier}{sharedLibraryExtension}"


def describe(path):
    """Text for `python -m cosim info FMU`: version, capabilities and one line per variable."""
    info = read_fmu(path)
    md = info.model_description
    lines = [f"{info.path.name}: {md.modelName}, FMI {md.fmiVersion}, generated by {md.generationTool or '?'}"]
    if md.description:
        lines.append(f"  {md.description}")
    caps = ["canHandleVariableCommunicationStepSize", "canGetAndSetFMUstate", "canSerializeFMUstate",
            "canInterpolateInputs", "hasEventMode", "needsCompletedIntegratorStep",
            "canBeInstantiatedOnlyOncePerProcess", "needsExecutionTool"]
    for label, element in (("co_simulation", md.coSimulation), ("model_exchange", md.modelExchange),
                           ("scheduled_execution", getattr(md, "scheduledExecution", None))):
        if element is not None:
            on = [c for c in caps if getattr(element, c, False)]
            lines.append(f"  interface {label}: model identifier {element.modelIdentifier}; capabilities: "
                         f"{', '.join(on) if on else 'none'}")
    if md.defaultExperiment is not None:
        d = md.defaultExperiment
        lines.append(f"  default experiment: start={d.startTime} stop={d.stopTime} step={d.stepSize}")
    rows = [("name", "causality", "variability", "type", "unit", "start", "feedthrough")]
    for v in md.modelVariables:
        if v.causality == "output":
            deps = info._dependencies.get(v.name)
            ft = "all inputs (undeclared)" if deps is None else (", ".join(sorted(deps)) or "none")
        else:
            ft = ""
        vtype = v.type if v.declaredType is None or v.type != "Enumeration" else f"Enumeration({v.declaredType.name})"
        if v.dimensions:
            vtype += "[" + ",".join(str(d.start) if d.start is not None else next(
                (p.name for p in md.modelVariables if p.valueReference == d.valueReference), "?") for d in v.dimensions) + "]"
        if v.type == "Clock":
            a = info.clock(v.name)
            vtype += f"({a.get('intervalVariability', v.intervalVariability)}" + (
                f", {a['intervalDecimal']} s" if a.get("intervalDecimal") else "") + ")"
        elif v.clocks:
            vtype += f" @{v.clocks[0].name}"
        rows.append((v.name, v.causality, v.variability or "", vtype, info.unit(v.name) or "",
                     "" if v.start is None else str(v.start), ft))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        lines.append("  " + "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip())
    return "\n".join(lines)


_VALIDATED = {}   # sha256 of an FMU file -> fmpy's problems (validation costs 0.1-0.3 s per FMU)


def fmpy_problems(path):
    """What `fmpy validate` says about the FMU file (fmpy.validation.validate_fmu): a list of problem texts, []
    when none (remembered per file content in this process)."""
    import hashlib
    digest = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    if digest not in _VALIDATED:
        from fmpy.validation import validate_fmu
        try:
            _VALIDATED[digest] = [" ".join(str(p).split()) for p in validate_fmu(str(path))]
        except Exception as e:   # fmpy raises on what it cannot read at all
            _VALIDATED[digest] = [f"fmpy could not validate it: {type(e).__name__}: {' '.join(str(e).split())}"]
    return _VALIDATED[digest]


def fmpy_line(path):
    """'fmpy validate: no problems' or the problems in one line."""
    problems = fmpy_problems(path)
    if not problems:
        return "fmpy validate: no problems"
    return f"fmpy validate: {len(problems)} problem{'s' if len(problems) > 1 else ''}: " + "; ".join(problems)
