"""One component of a plan: its FMU read, its port map and feedthrough from the contract, and its parameter
and start values checked and typed (cosim.plan builds the plan from them)."""
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path

from . import coupling
from . import registry as registries
from .blocks import built_block_path, contract, owner, profiles
from .errors import ScenarioError, close_names
from .fmu import array_element, element_name, read_fmu, split_element
from .units import UnitMismatch
from . import values as fmi_values


RECORDABLE = {"float", "int", "enum", "bool", "string", "binary", "clock"}   # cosim.values families; a clock: ticks


@dataclass
class Component:
    """One FMU in the scenario."""
    name: str
    path: Path
    info: object                      # fmu.FmuInfo
    block: str = None                 # block whose contract applies, if any
    contract: dict = None
    ports: dict = field(default_factory=dict)       # contract port -> FMU variable
    parameters: dict = field(default_factory=dict)  # FMU variable -> typed value
    start: dict = field(default_factory=dict)
    interface: str = "co_simulation"                # or "model_exchange" (the ME partition), "scheduled_execution"
    feedthrough: dict = field(default_factory=dict)  # FMU output -> FMU inputs it depends on directly
    boundary: dict = field(default_factory=dict)     # FMU variable -> (scale, offset) to the contract unit
    assumed: dict = field(default_factory=dict)      # FMU variable without a unit -> contract unit assumed
    forbidden: list = field(default_factory=list)    # [(output port, input port)] feedthrough the contract forbids
    input_order: int = None   # highest input derivative order its FMU takes (contract/scenario); None: 1
    isolate: bool = False     # run the FMU in a worker process of its own (cosim.isolation)
    origin: dict = field(default_factory=dict)   # where the FMU came from: registry, path, sha256
    clocked: bool = False     # it has FMI 3 clocks (cosim.clocks): Co-Simulation in event mode
    step: float = None        # its own communication step in s (multi-rate, cosim.rates), or None: run.step
    exchange: str = None      # 'sampled': exchanged as under Jacobi inside a Gauss-Seidel system (cosim.rates)
    sampling_parameter: str = None   # the parameter the master sets to start_of_step / end_of_step (_sampling)

    def clock_of(self, var):
        """The clock a clocked variable belongs to (FMI 3 `clocks`), or None."""
        from .clocks import clock_of
        return clock_of(self, array_element(self.info.variables, var)[0])

    def variable(self, port):
        """FMU variable name for a port or variable name (an element of a mapped array port: 'u[2]' -> 'vu[2]')."""
        if port in self.ports:
            return self.ports[port]
        base, index = split_element(port)
        if index is not None and base in self.ports and base not in self.info.variables:
            return element_name(self.ports[base], index)
        return port

    # arrays (FMI 3 Dimension) --------------------------------------------------------------------------------
    def shape(self, var):
        """The current shape of a variable: () for a scalar; an array's dimensions, each its fixed start or the
        value of the structural parameter it names (this scenario's, else its start)."""
        v = self.info.variables[array_element(self.info.variables, var)[0]]
        shape = []
        for d in v.dimensions:
            if d.start is not None:
                shape.append(int(d.start))
                continue
            size = next(p for p in self.info.model_description.modelVariables if p.valueReference == d.valueReference)
            shape.append(int(self.parameters.get(size.name, self.start.get(size.name, int(size.start or 0)))))
        return tuple(shape)

    def size(self, var):
        """The number of values of a variable (1 for a scalar)."""
        return math.prod(self.shape(var))

    def is_array(self, var):
        """Whether `var` names a whole array (not one of its elements, not a scalar)."""
        return bool(self.info.variables[var].dimensions) and array_element(self.info.variables, var)[1] is None

    def elements(self, var):
        """The element names of an array ('y[1]', 'y[2]', ... row-major, 1-based); [var] for a scalar."""
        if not self.is_array(var):
            return [var]
        return [element_name(var, tuple(i + 1 for i in index)) for index in itertools.product(*map(range, self.shape(var)))]

    def flat_index(self, var):
        """(array name, 0-based row-major index) of an element, or (var, None) for a scalar or a whole array."""
        base, index = array_element(self.info.variables, var)
        if index is None:
            return var, None
        flat = 0
        for i, n in zip(index, self.shape(base)):
            flat = flat * n + (i - 1)
        return base, flat

    def kind(self, var):
        """The canonical FMI type of a variable (cosim.values): Float64, Float32, Int8 ... UInt64, Boolean,
        Enumeration (FMI 3) or Enumeration2 (FMI 2), String, Binary, Clock."""
        return fmi_values.canonical(self.info.variables[var], self.info.fmi_version)

    def start_value(self, var):
        """The value an input (or an element of one) starts with: the scenario's start (FMU unit), else the model
        description's (an array's start is its values separated by spaces)."""
        base, i = self.flat_index(var)
        if i is None:
            if var in self.start:
                return self.start[var]
            return fmi_values.start_value(self.info.variables[var], self.kind(var))
        if base in self.start:
            return self.start[base][i]
        text = (self.info.variables[base].start or "").split()
        return fmi_values.parse_start(text[i] if len(text) == self.size(base) else None, self.kind(base))

    def display(self, variable):
        """Name used in columns and messages: the contract port name when mapped, else the FMU variable."""
        base, index = array_element(self.info.variables, variable)
        for port, var in self.ports.items():
            if var == variable:
                return port
            if index is not None and var == base:
                return element_name(port, index)
        return variable

    def fmu_unit(self, var):
        """The FMU's unit of `var`, or the contract unit assumed when the FMU declares none."""
        return self.info.unit(var) or self.assumed.get(var)

    def scenario_unit(self, var):
        """The unit the scenario uses for `var`: the contract's for a contract port, else the FMU's."""
        if var in self.boundary or var in self.assumed:
            return coupling.ports(self.contract)[self.display(var)][1]["unit"]
        return self.info.unit(var)

    def to_fmu(self, var, value):
        """A float value in the scenario unit of `var`, converted to the FMU's unit."""
        scale, offset = self.boundary.get(var, (1.0, 0.0))
        return (value - offset) / scale



def resolve_component(name, spec, base_dir, notes):
    key = f"components.{name}"
    block = spec.get("block")
    interface = spec.get("interface", "co_simulation")
    if "fmu" in spec:
        for option in ("backend", "fmi_version"):
            if option in spec:
                raise ScenarioError(f"{key}.{option}", "only applies to built blocks (block: without fmu:)")
        try:
            path = (Path(base_dir) / spec["fmu"]).resolve()
        except (ValueError, OSError) as e:   # a NUL byte, a path too long, ...
            raise ScenarioError(f"{key}.fmu", f"not a usable file path: {e}") from None
        info = read_fmu(path, f"{key}.fmu", interface)
        block_contract = contract(block, f"{key}.block", base_dir) if block else None
    else:
        path = built_block_path(block, spec.get("backend"), spec.get("fmi_version"), key, base_dir)
        block_contract = contract(block, f"{key}.block", base_dir)
        registries.ensure_built(owner(block, key, base_dir), path, key, block)
        info = read_fmu(path, key, interface)
    comp = Component(interface=interface, name=name, path=path, info=info, block=block, contract=block_contract,
                     ports=dict(spec.get("ports", {})))
    if comp.contract:
        coupling.check_port_map(comp.ports, comp.contract, f"{key}.ports")
    for port, var in comp.ports.items():
        if var not in info.variables:
            raise ScenarioError(f"{key}.ports.{port}", f"no variable '{var}' in {path.name}"
                                + close_names(var, info.variables))
    _coupling(comp, spec.get("feedthrough"), key, notes)
    comp.input_order = _input_order(spec, comp.contract, key)
    comp.isolate = bool(spec.get("isolate", False))
    comp.exchange = spec.get("exchange")
    comp.sampling_parameter = spec.get("sampling_parameter")
    comp.origin = {"registry": owner(block, key, base_dir).source if "fmu" not in spec else "the scenario (fmu:)",
                   "path": str(path), "sha256": _sha256(path)}
    return comp


_DIGESTS = {}   # (path, mtime, size) -> SHA-256 of the file


def _sha256(path):
    import hashlib
    stat = Path(path).stat()
    stamp = (str(path), stat.st_mtime_ns, stat.st_size)
    if stamp not in _DIGESTS:
        _DIGESTS[stamp] = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    return _DIGESTS[stamp]


def check_isolated(components, links, outputs):
    """An isolated component's worker forwards values: not the pointers of Binary variables."""
    for comp in components.values():
        if not comp.isolate:
            continue
        used = ({l.to[1] for l in links if l.to[0] == comp.name} | {l.source[1] for l in links if l.source
                                                                   and l.source[0] == comp.name}
                | {v for _, c, v in outputs if c == comp.name} | set(comp.parameters) | set(comp.start))
        binary = sorted(v for v in used if comp.kind(v) == "Binary")
        if binary:
            raise ScenarioError(f"components.{comp.name}.isolate", f"an isolated component's worker forwards values, "
                                                                   f"not the pointers of Binary variables ({binary[0]}); "
                                                                   f"run {comp.path.name} in the master's process")


def check_instances(components):
    """What the FMUs' interfaces declare about instances: once per process."""
    first = {}
    for comp in components.values():
        md = comp.info.model_description
        element = {"model_exchange": md.modelExchange, "scheduled_execution": getattr(md, "scheduledExecution", None)
                   }.get(comp.interface, md.coSimulation)
        if element.canBeInstantiatedOnlyOncePerProcess:
            if comp.path in first:
                raise ScenarioError(f"components.{comp.name}", f"{comp.path.name} declares "
                                                               f"canBeInstantiatedOnlyOncePerProcess, and components."
                                                               f"{first[comp.path]} already instantiates it")
            first[comp.path] = comp.name


def _input_order(spec, contract_, key):
    """The highest input derivative order the component takes: the scenario's, else its contract's, else None."""
    if "input_derivative_order" in spec:
        value, where = spec["input_derivative_order"], f"{key}.input_derivative_order"
    elif contract_ and "input_derivative_order" in contract_:
        value, where = contract_["input_derivative_order"], f"contract {contract_.get('block')}: input_derivative_order"
    else:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 3:
        raise ScenarioError(where, f"= {value!r}: must be 1, 2 or 3")
    return value


def _coupling(comp, stated, key, notes):
    """The component's direct feedthrough and its unit conversions at the boundary, with their warnings."""
    if stated is not None and comp.contract:
        raise ScenarioError(f"{key}.feedthrough", f"a component with block: takes its feedthrough from the "
                                                  f"contract of {comp.block}; remove feedthrough:")
    resolved = {}
    for y, us in (stated or {}).items():
        where = f"{key}.feedthrough.{y}"
        var = fmu_variable(comp, y, where)
        if comp.info.variables[var].causality != "output":
            raise ScenarioError(where, f"'{y}' is not an output of {comp.path.name}")
        resolved[var] = set()
        for u in us:
            uvar = fmu_variable(comp, u, where)
            if comp.info.variables[uvar].causality != "input":
                raise ScenarioError(where, f"'{u}' is not an input of {comp.path.name}")
            resolved[var].add(uvar)
    comp.feedthrough, undeclared, forbidden = coupling.feedthrough(comp.info, comp.contract, comp.ports, resolved)
    if not comp.contract:
        return
    comp.forbidden = forbidden
    if undeclared:
        notes.append(f"{key}: {comp.path.name} declares no output dependencies for {', '.join(undeclared)}; "
                     f"coupled with the direct feedthrough of contract {comp.block} "
                     f"({coupling.describe_allowed(comp.contract, undeclared)})")
    try:
        comp.boundary, missing = coupling.boundary(comp.info, comp.contract, comp.ports)
    except UnitMismatch as e:
        raise ScenarioError(f"{key}.ports.{e.port}" if e.port in comp.ports else key, str(e)) from None
    for port, unit in missing:
        comp.assumed[comp.variable(port)] = unit
    if missing:
        shown = ", ".join(f"{port} [{unit}]" for port, unit in missing)
        notes.append(f"{key}: {comp.path.name} declares no unit for {len(missing)} contract port(s); assumed the "
                     f"contract's, unverified: {shown}")


def fmu_variable(comp, name, key):
    """FMU variable for a port/variable name of `comp` (an array element 'y[2]', 'A[1,2]' is checked against the
    array's current shape), or ScenarioError with close names (for a contract port the FMU lacks: the profiles
    that need it and those the FMU meets)."""
    var = comp.variable(name)
    if var not in comp.info.variables:
        if comp.contract and name in coupling.ports(comp.contract):
            known = profiles(comp.contract)
            needing = [n for n, p in known.items() if name in p.inputs + p.outputs]
            met = [n for n, p in known.items() if all(comp.variable(q) in comp.info.variables
                                                      for q in p.inputs + p.outputs)]
            raise ScenarioError(key, f"'{name}' is a port of block {comp.block} that {comp.path.name} does not "
                                     f"have" + (f" (needed by profile {', '.join(needing)}; the FMU meets "
                                                f"{', '.join(met) or 'none'})" if needing else "")
                                + ("" if var == name else f" (mapped to '{var}')"))
        raise ScenarioError(key, f"unknown variable '{name}' in component '{comp.name}'"
                            + close_names(name, list(comp.ports) + list(comp.info.variables)))
    base, index = array_element(comp.info.variables, var)
    if index is not None:
        shape = comp.shape(base)
        if len(index) != len(shape) or not all(1 <= i <= n for i, n in zip(index, shape)):
            raise ScenarioError(key, f"'{name}' is not an element of '{base}', an array of shape "
                                     f"{'x'.join(map(str, shape))} here (indices from 1)")
        var = element_name(base, index)
    return var


def resolve_name(text, key, components):
    """'comp.var' -> (Component, FMU variable)."""
    name, _, var = text.partition(".")
    if name not in components:
        hint = close_names(name, components) or f" (components: {', '.join(components)})"
        raise ScenarioError(key, f"unknown component '{name}'{hint}")
    comp = components[name]
    return comp, fmu_variable(comp, var, key)


def typed_value(comp, var, value, key):
    """A scenario value converted to the FMI type of `var` (range-checked: an Int8 takes -128 .. 127)."""
    v = comp.info.variables[var]
    kind = comp.kind(var)
    try:
        return fmi_values.typed(kind, value, comp.info.enumeration_items(var))
    except ValueError as e:
        if fmi_values.family(kind) == "enum":
            items = comp.info.enumeration_items(var)
            raise ScenarioError(key, f"{value!r} is not an item of enumeration {v.declaredType.name} "
                                     f"({', '.join(items)})") from None
        if isinstance(e, fmi_values.WrongType):
            raise ScenarioError(key, f"expected {e.expected} for {v.type} variable '{var}', got {value!r}") from None
        raise ScenarioError(key, f"{e} for {v.type} variable '{var}'") from None


def set_value(comp, var, value, key, kind):
    v = comp.info.variables[var]
    if array_element(comp.info.variables, var)[1] is not None:
        raise ScenarioError(key, f"set the whole array '{split_element(var)[0]}' (a list of its values): FMI sets "
                                 f"an array as a whole")
    if comp.is_array(var):
        getattr(comp, kind)[var] = _array_value(comp, var, value, key)
        return
    if kind == "parameters":
        if v.causality not in ("parameter", "structuralParameter"):
            raise ScenarioError(key, f"'{var}' is not a parameter (causality {v.causality}); "
                                     f"use start: for start values")
    elif v.variability == "constant" or not (v.initial in ("exact", "approx") or v.causality == "input"):
        raise ScenarioError(key, f"cannot set a start value for '{var}' (causality {v.causality}, "
                                 f"initial {v.initial})")
    if v.variability == "constant":
        raise ScenarioError(key, f"'{var}' is a constant")
    value = typed_value(comp, var, value, key)
    value = comp.to_fmu(var, value) if var in comp.boundary else value
    check_bounds(comp, var, value, key)
    getattr(comp, kind)[var] = value


POSITIVE_MIN = math.ulp(0.0)   # a declared min of 5e-324, the smallest double above 0, says "must be > 0"


def check_bounds(comp, var, value, key):
    """A number must lie within the min and max its FMU declares for `var` (value in the FMU's unit; an array
    element's are the array's)."""
    v = comp.info.variables[array_element(comp.info.variables, var)[0]]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or fmi_values.family(comp.kind(v.name)) not in ("float", "int"):
        return
    unit = f" (in the FMU's unit {comp.fmu_unit(var)})" if var in comp.boundary else ""
    for attribute, outside, word in (("min", lambda b: value < b, "below the minimum"),
                                     ("max", lambda b: value > b, "above the maximum")):
        try:
            bound = float(getattr(v, attribute))
        except (TypeError, ValueError):
            continue
        if outside(bound) and attribute == "min" and bound == POSITIVE_MIN:
            raise ScenarioError(key, f"{value!r}{unit} is not > 0, as {comp.path.name} declares for '{var}' "
                                     f"(min = {bound!r}, the smallest double above 0)")
        if outside(bound):
            raise ScenarioError(key, f"{value!r}{unit} is {word} {bound:g} that {comp.path.name} declares for "
                                     f"'{var}'")


def _array_value(comp, var, value, key):
    """The values of an array parameter or start value: a list (nested lists: row-major) of the array's size."""
    flat = list(_flatten(value)) if isinstance(value, list) else None
    size = comp.size(var)
    if flat is None or len(flat) != size:
        raise ScenarioError(key, f"'{var}' is an array of shape {'x'.join(map(str, comp.shape(var)))} here: give a "
                                 f"list of {size} values (nested lists row by row, or flat), got {value!r}")
    typed = [typed_value(comp, var, x, f"{key}[{i}]") for i, x in enumerate(flat)]
    if var in comp.boundary:
        typed = [comp.to_fmu(var, x) for x in typed]
    return typed


def _flatten(value):
    for x in value:
        if isinstance(x, list):
            yield from _flatten(x)
        else:
            yield x


def set_values(comp, values, key, kind):
    # structural parameters first: the sizes of the arrays set after them depend on them
    values = dict(sorted(values.items(), key=lambda item: comp.info.variables.get(comp.variable(item[0])) is None
                         or comp.info.variables[comp.variable(item[0])].causality != "structuralParameter"))
    for name, value in values.items():
        var = fmu_variable(comp, name, f"{key}.{name}")
        set_value(comp, var, value, f"{key}.{name}", kind)
