"""Import an SSP 1.0 archive (ours or another tool's) as a Scenario that cosim runs.

load_ssp(path) reads SystemStructure.ssd: FMU components, their parameter bindings (.ssv files or inline
parameter sets, with prefix), connections with LinearTransformation, connector units and the
DefaultExperiment. Everything else in the SSD is reported by name in Scenario.ssp_warnings, never skipped
silently; Scenario.ssp_notes says how the import chose what the archive leaves open (the algorithm). A LinearTransformation replaces the unit conversion of its connection; without one, connected
units are converted from the FMUs' UnitDefinitions as for any scenario.
SSP 1.0 has no step size: run.step is the smallest DefaultExperiment stepSize of the FMUs (or --set run.step).
An archive exported by cosim carries the master settings in an annotation of ours on the DefaultExperiment
(cosim.apps.ssp_export: algorithm, steps, order, exchange, loops, recorded variables), which is applied, so the import
reproduces the scenario's run; another tool's archive runs with Jacobi, as libcosim, Ecos and fmpy.ssp run it, and
a warning says so.

An archive is untrusted input. Only the entries the SSD references are read: the FMUs are unpacked into a
temporary folder that remove_unpacked() deletes (the command line calls it on every exit, Ctrl-C included; an
atexit hook covers other processes), the .ssv files are parsed in memory. Every reference must name a regular
file inside the archive (no absolute path, no '..', no URI scheme, no symbolic link). The limits below are
checked before anything is unpacked, and the XML parser resolves no entity and loads no DTD.
"""
import atexit
import posixpath
import shutil
import stat
import tempfile
import zipfile
from pathlib import Path
from urllib.parse import unquote

from lxml import etree

from ..errors import ScenarioError
from ..fmu import read_fmu, type_family
from ..scenario import from_dict
from .ssp_annotation import ANNOTATION, NS, SSP_TYPE, label_of, parse_number, read_annotation, tag_of

FMU_TYPE = "application/x-fmu-sharedlibrary"
SSV_TYPE = "application/x-ssp-parameter-set"
SSD_NAME = "SystemStructure.ssd"
VALUE_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")

MAX_ENTRIES = 10_000                 # entries in the archive's directory
MAX_UNPACKED_BYTES = 2 * 1024 ** 3   # the referenced entries together, uncompressed (FMUs, .ssv files, the SSD)
MAX_XML_BYTES = 64 * 1024 ** 2       # one XML document (the SSD or a .ssv), uncompressed
MAX_RATIO = 200                      # uncompressed / compressed size of a referenced entry above RATIO_FLOOR
RATIO_FLOOR = 1024 ** 2              # entries smaller than this may compress better (a short XML file does)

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
    "ssd:DefaultExperiment": {"ssd:Annotations"},
    "ssd:Annotations": {"ssc:Annotation"},
}
IMPLEMENTATIONS = {None: "co_simulation", "any": "co_simulation", "CoSimulation": "co_simulation",
                   "ModelExchange": "model_exchange"}

_UNPACKED = []   # temporary folders of this process's imports


@atexit.register
def remove_unpacked():
    """Delete the folders every load_ssp of this process unpacked (python -m cosim calls it before os._exit)."""
    while _UNPACKED:
        shutil.rmtree(_UNPACKED.pop(), ignore_errors=True)


def _unread_children(element, where, warnings):
    """Warn about every child element of `element` that the importer does not apply."""
    allowed = UNDERSTOOD.get(tag_of(element), set())
    for child in element:
        if not isinstance(child.tag, str):
            continue            # comments, processing instructions
        if tag_of(child) not in allowed:
            warnings.append(f"{where}: {label_of(child)} is not supported by the importer and was ignored")


# --- the archive ---------------------------------------------------------------------------------------------

class Archive:
    """The zip directory of an .ssp, checked against the limits; entries are read only through it."""

    def __init__(self, path):
        self.path = Path(path)
        self.name = self.path.name
        try:
            self.zip = zipfile.ZipFile(self.path)
            infos = self.zip.infolist()
        except zipfile.BadZipFile:
            raise ScenarioError(None, f"{self.name} is not an SSP archive (not a zip file)") from None
        except Exception as e:    # truncated directories, bad offsets, ...
            raise ScenarioError(None, f"{self.name} is not a readable zip archive ({_reason(e)})") from None
        if len(infos) > MAX_ENTRIES:
            self.zip.close()
            raise ScenarioError(None, f"{self.name} holds {len(infos)} entries, more than the limit {MAX_ENTRIES} "
                                      f"(MAX_ENTRIES)")
        self.entries = {}
        self.duplicates = set()
        for info in infos:
            if info.filename in self.entries:
                self.duplicates.add(info.filename)
            self.entries[info.filename] = info
        self.unpacked = 0

    def close(self):
        self.zip.close()

    def reference(self, source, key):
        """The entry name a `source` attribute refers to (relative to the archive root, where the SSD is)."""
        if source is None or not source.strip():
            raise ScenarioError(key, "has no source")
        text = unquote(source.strip())
        if "#" in text or ":" in text.split("/")[0] or text.startswith(("/", "\\")) or "\\" in text:
            raise ScenarioError(key, f"source '{source}' is not a relative path inside the archive (no URI "
                                     f"scheme, fragment, absolute path or backslash)")
        name = posixpath.normpath(text)
        if name == ".." or name.startswith("../") or name in (".", ""):
            raise ScenarioError(key, f"source '{source}' points outside the archive")
        if name in self.duplicates:
            raise ScenarioError(key, f"source '{source}': the archive holds several entries named '{name}'")
        info = self.entries.get(name)
        if info is None and (name + "/" in self.entries or any(n.startswith(name + "/") for n in self.entries)):
            raise ScenarioError(key, f"'{source}' is a folder in the archive, not a file")
        if info is None:
            raise ScenarioError(key, f"'{source}' is not in the archive")
        if info.is_dir():
            raise ScenarioError(key, f"'{source}' is a folder in the archive, not a file")
        if stat.S_ISLNK(info.external_attr >> 16):
            raise ScenarioError(key, f"'{source}' is a symbolic link in the archive; links are not followed")
        return name

    def _check_size(self, info, key, limit=None):
        if limit is not None and info.file_size > limit:
            raise ScenarioError(key, f"'{info.filename}' unpacks to {info.file_size} bytes, more than the limit "
                                     f"{limit} for an XML document (MAX_XML_BYTES)")
        if info.file_size > RATIO_FLOOR and info.file_size > MAX_RATIO * max(info.compress_size, 1):
            raise ScenarioError(key, f"'{info.filename}' is compressed {info.file_size / max(info.compress_size, 1):.0f}"
                                     f":1, more than the limit {MAX_RATIO}:1 (MAX_RATIO; a zip bomb?)")
        if self.unpacked + info.file_size > MAX_UNPACKED_BYTES:
            raise ScenarioError(key, f"the referenced entries unpack to more than {MAX_UNPACKED_BYTES} bytes "
                                     f"(MAX_UNPACKED_BYTES); '{info.filename}' alone is {info.file_size}")
        self.unpacked += info.file_size

    def _open(self, name, key):
        try:
            return self.zip.open(name)
        except Exception as e:        # encrypted, unknown compression method, bad local header
            raise ScenarioError(key, f"cannot unpack '{name}' ({_reason(e)})") from None

    def read(self, name, key):
        """The bytes of an entry, an XML document: at most MAX_XML_BYTES."""
        info = self.entries[name]
        self._check_size(info, key, MAX_XML_BYTES)
        with self._open(name, key) as f:
            try:
                return f.read()
            except Exception as e:    # bad CRC, truncated or corrupt data
                raise ScenarioError(key, f"cannot unpack '{name}' ({_reason(e)})") from None

    def unpack(self, name, target, key):
        """Copy an entry to the file `target`, streamed."""
        info = self.entries[name]
        self._check_size(info, key)
        with self._open(name, key) as src, open(target, "wb") as dst:
            try:
                shutil.copyfileobj(src, dst, 1024 ** 2)
            except ScenarioError:
                raise
            except Exception as e:
                raise ScenarioError(key, f"cannot unpack '{name}' ({_reason(e)})") from None
        return target


def _one_line(text):
    return " ".join(str(text).split())


def _reason(error):
    return f"{type(error).__name__}: {_one_line(error)}" if str(error) else type(error).__name__


def _doctype_first(data):
    """True when the prolog of `data` (after the declaration, comments and processing instructions) holds a
    DOCTYPE: refused before the parser sees its entity declarations."""
    i = 3 if data.startswith(b"\xef\xbb\xbf") else 0
    while True:
        while i < len(data) and data[i:i + 1].isspace():
            i += 1
        for opening, closing in ((b"<?", b"?>"), (b"<!--", b"-->")):
            if data.startswith(opening, i):
                end = data.find(closing, i)
                if end < 0:
                    return False
                i = end + len(closing)
                break
        else:
            return data.startswith(b"<!DOCTYPE", i)


def parse_xml(data, what):
    """An XML document from untrusted bytes: no DOCTYPE (so no entity and no DTD), no network; errors name `what`."""
    if _doctype_first(data):
        raise ScenarioError(what, "has a DOCTYPE declaration; DTDs and entities are not allowed in SSP files")
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False, huge_tree=False,
                             remove_comments=False)
    try:
        root = etree.fromstring(data, parser)
    except etree.XMLSyntaxError as e:      # libxml2's messages may span lines (lxml 5: "... !\nBytes: 0xA0")
        raise ScenarioError(what, f"invalid XML: {_one_line(e)}") from None
    except Exception as e:
        raise ScenarioError(what, f"invalid XML ({_reason(e)})") from None
    if root is None:
        raise ScenarioError(what, "invalid XML: no root element")
    if root.getroottree().docinfo.doctype:
        raise ScenarioError(what, "has a DOCTYPE declaration; DTDs and entities are not allowed in SSP files")
    return root


# --- values ----------------------------------------------------------------------------------------------------

def _parameter_values(parameter_set, prefix, where, warnings):
    """{name: (SSV type, value text)} of an ssv:ParameterSet, names with `prefix` stripped."""
    values = {}
    for p in parameter_set.findall("ssv:Parameters/ssv:Parameter", NS):
        name = p.get("name")
        if not name:
            raise ScenarioError(where, "an ssv:Parameter has no name")
        typed = [c for c in p if isinstance(c.tag, str) and etree.QName(c).namespace == NS["ssv"]
                 and etree.QName(c).localname in VALUE_TYPES]
        if not typed:
            warnings.append(f"{where}: parameter '{name}' has no Real/Integer/Boolean/String/Enumeration value; "
                            f"ignored")
            continue
        if prefix and not name.startswith(prefix):
            warnings.append(f"{where}: parameter '{name}' lacks the binding's prefix '{prefix}'; ignored")
            continue
        if typed[0].get("value") is None:
            raise ScenarioError(where, f"parameter '{name}' has no value attribute")
        values[name[len(prefix):] if prefix else name] = (etree.QName(typed[0]).localname, typed[0].get("value"))
    return values


def _parameter_set(root, what):
    """`root` when it is an ssv:ParameterSet, else an error naming what it is."""
    if not isinstance(root.tag, str) or tag_of(root) != "ssv:ParameterSet":
        raise ScenarioError(what, f"root element is {tag_of(root) if isinstance(root.tag, str) else root.tag}, not "
                                  f"ssv:ParameterSet ({NS['ssv']}): its parameters cannot be applied")
    return root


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


# --- the import ----------------------------------------------------------------------------------------------------

def load_ssp(path, overrides=None):
    """A validated Scenario from an .ssp archive; its ssp_warnings list everything not applied."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(None, f"SSP file not found: {path}")
    archive = Archive(path)
    unzip = Path(tempfile.mkdtemp(prefix="cosim-ssp-import-"))
    _UNPACKED.append(unzip)
    try:
        return _load(archive, unzip, overrides)
    except BaseException:
        shutil.rmtree(unzip, ignore_errors=True)   # nothing of a refused import stays behind
        if unzip in _UNPACKED:
            _UNPACKED.remove(unzip)
        raise
    finally:
        archive.close()


def _load(archive, unzip, overrides):
    if SSD_NAME in archive.duplicates:
        raise ScenarioError(None, f"{archive.name} holds several entries named {SSD_NAME}")
    if SSD_NAME not in archive.entries:
        raise ScenarioError(None, f"{archive.name} has no {SSD_NAME}")
    root = parse_xml(archive.read(SSD_NAME, SSD_NAME), SSD_NAME)
    if tag_of(root) != "ssd:SystemStructureDescription":
        raise ScenarioError(SSD_NAME, f"root element is {tag_of(root)}, not ssd:SystemStructureDescription")
    warnings = []
    _unread_children(root, SSD_NAME, warnings)
    system = root.find("ssd:System", NS)
    if system is None:
        raise ScenarioError(SSD_NAME, "no ssd:System element: nothing to run")
    where_system = f"System '{system.get('name')}'"
    _unread_children(system, where_system, warnings)

    components, values, infos = {}, {}, {}
    elements = system.find("ssd:Elements", NS)
    for index, element in enumerate(elements if elements is not None else []):
        if not isinstance(element.tag, str):
            continue
        if tag_of(element) != "ssd:Component":
            warnings.append(f"{where_system}: {label_of(element)} is not supported by the importer and was ignored")
            continue
        name = element.get("name")
        where = f"Component '{name}'"
        if not name:
            raise ScenarioError(f"{where_system} Elements[{index}]", "a Component has no name")
        if name in components:
            raise ScenarioError(where, "two components have this name")
        kind = element.get("type", FMU_TYPE)
        if kind != FMU_TYPE:
            raise ScenarioError(where, f"type '{kind}' is not supported (only {FMU_TYPE})")
        implementation = element.get("implementation")
        if implementation not in IMPLEMENTATIONS:
            raise ScenarioError(f"{where}.implementation", f"'{implementation}' is not one of any, CoSimulation, "
                                                           f"ModelExchange")
        entry = archive.reference(element.get("source"), f"{where}.source")
        folder = unzip / str(len(components))
        folder.mkdir()
        fmu = archive.unpack(entry, folder / _file_name(entry), f"{where}.source")
        interface = IMPLEMENTATIONS[implementation]
        components[name] = {"fmu": str(fmu)}
        if interface == "model_exchange":
            components[name]["interface"] = interface
        _unread_children(element, where, warnings)
        info = infos[name] = read_fmu(fmu, f"{where}.source", interface)
        for connector in element.findall("ssd:Connectors/ssd:Connector", NS):
            _unread_children(connector, f"{where} connector '{connector.get('name')}'", warnings)
            _check_connector(info, connector, where, warnings)
        values[name] = {}
        for binding in element.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            key = f"{where} ParameterBinding"
            _unread_children(binding, key, warnings)
            prefix = binding.get("prefix", "")
            if binding.get("type", SSV_TYPE) != SSV_TYPE:
                warnings.append(f"{where}: ParameterBinding of type '{binding.get('type')}' is not supported; ignored")
                continue
            if binding.get("source") is not None:
                ssv = archive.reference(binding.get("source"), f"{key}.source")
                sets = [_parameter_set(parse_xml(archive.read(ssv, f"{key}.source"), ssv), ssv)]
            else:
                sets = [_parameter_set(s, key) for s in binding.findall("ssd:ParameterValues/*", NS)
                        if isinstance(s.tag, str)]
            for parameter_set in sets:
                values[name].update(_parameter_values(parameter_set, prefix, key, warnings))

    connections = []
    for c in system.findall("ssd:Connections/ssd:Connection", NS):
        ends = [c.get(a) for a in ("startElement", "startConnector", "endElement", "endConnector")]
        where = f"Connection {ends[0]}.{ends[1]} -> {ends[2]}.{ends[3]}"
        _unread_children(c, where, warnings)
        if ends[0] is None or ends[2] is None:
            warnings.append(f"{where}: connections to the system's own connectors are not supported; ignored")
            continue
        for element, connector in (ends[:2], ends[2:]):
            if element not in components:
                raise ScenarioError(where, f"'{element}' is not a component of the system")
            if not connector or connector not in infos[element].variables:
                raise ScenarioError(where, f"no variable '{connector}' in component '{element}' "
                                           f"({infos[element].path.name})")
        entry = {"from": f"{ends[0]}.{ends[1]}", "to": f"{ends[2]}.{ends[3]}"}
        lt = c.find("ssc:LinearTransformation", NS)
        if lt is not None:
            entry["transformation"] = {"factor": parse_number(lt.get("factor", 1.0), f"{where} LinearTransformation.factor"),
                                       "offset": parse_number(lt.get("offset", 0.0), f"{where} LinearTransformation.offset")}
        connections.append(entry)

    for name, spec in components.items():
        info = infos[name]
        for var, (kind, text) in values[name].items():
            if var not in info.variables:
                raise ScenarioError(f"Component '{name}' ParameterBinding", f"no variable '{var}' in "
                                                                            f"{info.path.name}")
            causality = info.variables[var].causality
            section = "parameters" if causality in ("parameter", "structuralParameter") else "start"
            spec.setdefault(section, {})[var] = _typed(kind, text, f"Component '{name}' parameter '{var}'")

    notes = []
    run, extras = _run_settings(root, infos, warnings, notes)
    for name, extra in extras.items():
        components[name].update(extra)
    data = {"name": system.get("name") or root.get("name") or archive.path.stem,
            "description": f"imported from {archive.name}", "components": components, "connections": connections,
            "run": run}
    scenario = from_dict(data, base_dir=unzip, overrides=overrides)
    scenario.ssp_warnings = warnings
    scenario.ssp_notes = notes
    return scenario


def _file_name(entry):
    """A short safe file name for an unpacked entry (its own base name when it is one)."""
    base = posixpath.basename(entry)
    safe = "".join(ch if ch.isalnum() or ch in "._-" else "_" for ch in base).lstrip(".")
    return safe[-100:] if safe else "component.fmu"


def _check_connector(info, connector, where, warnings):
    """A connector must name an FMU variable of its direction; a declared type or unit that differs is a warning."""
    name = connector.get("name")
    if name is None:
        raise ScenarioError(where, "a Connector has no name")
    key = f"{where} connector '{name}'"
    if name not in info.variables:
        raise ScenarioError(key, f"no variable '{name}' in {info.path.name}")
    causality = info.variables[name].causality
    kind = connector.get("kind")
    if kind is not None and kind != causality:
        if kind == "inout":
            warnings.append(f"{key}: kind inout, the FMU variable is an {causality} (the FMU's causality is used)")
        elif kind in ("input", "output") or causality in ("input", "output"):
            raise ScenarioError(key, f"declared kind {kind}, but the FMU variable is {causality} in {info.path.name}")
    typed = [c for c in connector if isinstance(c.tag, str) and etree.QName(c).localname in VALUE_TYPES]
    if not typed:
        return
    declared = etree.QName(typed[0]).localname
    family = type_family(info.variables[name].type)
    if SSP_TYPE.get(family) != declared:
        warnings.append(f"{key}: declared {declared}, the FMU variable is {info.variables[name].type} (the FMU's "
                        f"type is used)")
    unit = typed[0].get("unit")
    if unit and info.unit(name) and unit != info.unit(name):
        warnings.append(f"{key}: unit '{unit}' differs from the FMU's '{info.unit(name)}' (the FMU's unit is used)")


def _run_settings(root, infos, warnings, notes):
    """(run, {component: extra keys}): start/stop from the DefaultExperiment (else the FMUs'), step from the FMUs'
    stepSize; the rest from our annotation (_master) when the archive has one, else Jacobi (said in `notes`)."""
    experiments = [(name, info.model_description.defaultExperiment) for name, info in infos.items()]
    experiments = [(name, e) for name, e in experiments if e is not None]
    run = {"algorithm": "jacobi"}
    extras, master = {}, None
    de = root.find("ssd:DefaultExperiment", NS)
    if de is not None:
        _unread_children(de, "DefaultExperiment", warnings)
        for attribute, key in (("startTime", "start"), ("stopTime", "stop")):
            if de.get(attribute) is not None:
                run[key] = parse_number(de.get(attribute), f"DefaultExperiment.{attribute}")
        for annotation in de.findall("ssd:Annotations/ssc:Annotation", NS):
            if annotation.get("type") != ANNOTATION:
                warnings.append(f"DefaultExperiment: Annotation of type '{annotation.get('type')}' is not "
                                f"supported by the importer and was ignored")
            elif master is not None:
                raise ScenarioError(f"DefaultExperiment Annotation '{ANNOTATION}'", "given twice")
            else:
                master = annotation
    if master is not None:
        extras = read_annotation(master, run, infos, warnings)
    else:
        notes.append(f"{SSD_NAME} has no {ANNOTATION} annotation (not exported by cosim): run with "
                     f"run.algorithm jacobi, as libcosim, Ecos and fmpy.ssp run it (--set run.algorithm=gauss_seidel "
                     f"to change)")
    if "stop" not in run:
        stops = [parse_number(e.stopTime, f"Component '{n}' FMU DefaultExperiment.stopTime") for n, e in experiments
                 if e.stopTime is not None]
        if stops:
            run["stop"] = min(stops)
            warnings.append(f"no DefaultExperiment stopTime in the SSD: run.stop = {run['stop']:g} from the FMUs")
    steps = [parse_number(e.stepSize, f"Component '{n}' FMU DefaultExperiment.stepSize") for n, e in experiments
             if e.stepSize is not None]
    if steps and "step" not in run:
        run["step"] = min(steps)
    return run, extras


