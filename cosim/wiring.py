"""What drives each input: the scenario's connections, input signals and timed events, checked against the
FMUs' variables, the contracts' feedthrough and the units."""
import math
from dataclasses import dataclass

from . import coupling, graph
from .errors import ScenarioError, close_names
from .components import RECORDABLE, check_bounds, resolve_name, typed_value
from .signals import converted, make_signal, signal_breaks
from .units import UnitMismatch, conversion
from . import values as fmi_values


SIGNAL_TARGETS = {"float", "int", "enum", "bool"}                   # what an input signal may drive


@dataclass
class Link:
    """Something that drives one input: a connection (source) or an input signal (signal)."""
    key: str
    to: tuple                  # (component, FMU variable)
    source: tuple = None       # (component, FMU variable) of a connection
    signal: object = None      # function of the time array, already in the input's unit
    scale: float = 1.0
    offset: float = 0.0
    breaks: tuple = ()         # times where the signal jumps or has a kink
    convert: bool = False      # a declared conversion (convert: true): rounded and range-checked at the input


@dataclass
class Event:
    key: str
    tick: int
    component: str
    variable: str
    value: object
    kind: str                  # 'parameter' or 'input'


def _label(var, text):
    """"'plant.u' (FMU variable 'u_raw')" when a port map renames the variable, else "'plant.u'"."""
    port = text.partition(".")[2]
    return f"'{text}'" + (f" (FMU variable '{var}')" if port != var else "")


def _drive(drivers, comp, var, key, text):
    if (comp.name, var) in drivers:
        raise ScenarioError(f"{key}.to", f"input '{text}' is already driven by {drivers[(comp.name, var)]}")
    drivers[(comp.name, var)] = key


def resolve_connection(i, c, components, drivers, clock_links):
    key = f"connections[{i}]"
    a, y = resolve_name(c["from"], f"{key}.from", components)
    b, u = resolve_name(c["to"], f"{key}.to", components)
    vy, vu = a.info.variables[y], b.info.variables[u]
    if "Clock" in (vy.type, vu.type):   # a clock ticks another: no value flows (cosim.clocks)
        if vy.type != vu.type:
            raise ScenarioError(key, f"type mismatch: '{c['from']}' is {vy.type}, '{c['to']}' is {vu.type}")
        _drive(drivers, b, u, key, c["to"])
        clock_links.append((key, (a.name, y), (b.name, u)))
        return []
    if vy.causality != "output":
        raise ScenarioError(f"{key}.from", f"cannot connect from '{c['from']}': it is {_causality(vy)}, not an output")
    if vu.causality != "input":
        raise ScenarioError(f"{key}.to", f"cannot connect to '{c['to']}': it is {_causality(vu)}, not an input")
    ky, ku = a.kind(y), b.kind(u)
    fy, fu = fmi_values.family(ky), fmi_values.family(ku)
    convert = bool(c.get("convert", False))
    if not fmi_values.holds(ky, ku):
        if not fmi_values.convertible(ky, ku):
            raise ScenarioError(key, f"type mismatch: '{c['from']}' is {vy.type}, '{c['to']}' is {vu.type}")
        if not convert:
            why = (f", which does not hold every {vy.type} value" if fy == fu else "")
            raise ScenarioError(key, f"type mismatch: '{c['from']}' is {vy.type}, '{c['to']}' is {vu.type}{why}; "
                                     f"add convert: true to the connection to convert to the input's type (rounded; "
                                     f"a value outside its range stops the run)")
    scale, offset = 1.0, 0.0
    if "transformation" in c:
        if fu != "float" or fy not in ("float", "int"):
            raise ScenarioError(f"{key}.transformation", f"applies to connections into Real inputs from numbers "
                                                         f"only, '{c['from']}' is {vy.type}, '{c['to']}' is {vu.type}")
        scale, offset = float(c["transformation"].get("factor", 1.0)), float(c["transformation"].get("offset", 0.0))
    elif fy == "float" and fu == "float":
        uy, uu = a.fmu_unit(y), b.fmu_unit(u)
        try:
            scale, offset = conversion(uy, uu, a.info.units, b.info.units)
        except UnitMismatch as e:
            raise ScenarioError(key, f"incompatible units: {_label(y, c['from'])} [{uy}] -> "
                                     f"{_label(u, c['to'])} [{uu}] ({e})") from None
    ys, us = a.elements(y), b.elements(u)   # a whole array connects element by element
    if len(ys) != len(us):
        raise ScenarioError(key, f"'{c['from']}' has {len(ys)} values (shape {_shape_text(a, y)}), '{c['to']}' "
                                 f"{len(us)} (shape {_shape_text(b, u)}); connect arrays of one size, or elements")
    links = []
    for ey, eu in zip(ys, us):
        _drive(drivers, b, eu, key, f"{b.name}.{b.display(eu)}")
        links.append(Link(key=key, to=(b.name, eu), source=(a.name, ey), scale=scale, offset=offset,
                          convert=convert and not fmi_values.holds(ky, ku)))
    return links


def _shape_text(comp, var):
    return "x".join(map(str, comp.shape(var))) or "scalar"


def _causality(v):
    return {"input": "an input", "output": "an output", "parameter": "a parameter",
            "calculatedParameter": "a calculated parameter"}.get(v.causality, f"a {v.causality} variable")


def resolve_signal(i, s, components, drivers, base_dir):
    key = f"inputs[{i}]"
    comp, var = resolve_name(s["to"], f"{key}.to", components)
    v = comp.info.variables[var]
    if v.causality != "input":
        raise ScenarioError(f"{key}.to", f"'{s['to']}' is {_causality(v)}, not an input")
    if fmi_values.family(comp.kind(var)) not in SIGNAL_TARGETS:
        raise ScenarioError(f"{key}.to", f"signals cannot drive {v.type} inputs (a signal is a function of time "
                                         f"into numbers); set {v.type} values with start: or events:")
    scale, offset = 1.0, 0.0
    unit = s.get("unit") or comp.scenario_unit(var)  # signals are in the contract's unit unless they say
    if unit:
        target = comp.fmu_unit(var)
        try:
            scale, offset = conversion(unit, target, None, comp.info.units)
        except UnitMismatch as e:
            raise ScenarioError(f"{key}.unit", f"incompatible units: signal [{unit}] -> "
                                               f"{_label(var, s['to'])} [{target}] ({e})") from None
    function = make_signal(s, key, base_dir)
    breaks = signal_breaks(s, getattr(function, "times", None))
    if scale != 1.0 or offset != 0.0:
        function = converted(function, scale, offset)
    links = []
    for element in comp.elements(var):   # a signal onto a whole array drives every element
        _drive(drivers, comp, element, key, f"{comp.name}.{comp.display(element)}")
        links.append(Link(key=key, to=(comp.name, element), signal=function, breaks=breaks))
    return links


def check_contract(comp, drivers, links, components):
    """Required inputs driven and no feedthrough the contract forbids, for blocks with a contract."""
    if not comp.contract:
        return
    key = f"components.{comp.name}"
    for output, input_ in comp.forbidden:
        loop = _scenario_loop(comp, output, input_, links, components)
        where = f"in this scenario it closes the loop {' -> '.join(loop)}" if loop else "it is on no loop here"
        raise ScenarioError(key, f"not a drop-in for block {comp.block}: {comp.path.name} declares that output "
                                 f"'{output}' depends directly on input '{input_}', which the contract does not "
                                 f"allow ({coupling.describe_allowed(comp.contract, [output])}); {where}")
    ports = [(d, p) for d in ("inputs", "outputs") for p in comp.contract.get(d, [])]
    for direction, port in ports:  # mapping and units first, then drivers
        name = port["name"]
        var = comp.variable(name)
        where = f"{key}.ports.{name}" if name in comp.ports else key
        if var not in comp.info.variables and direction == "inputs" and port.get("required"):
            raise ScenarioError(where, f"FMU {comp.path.name} has no variable '{var}' for required input "
                                       f"'{name}' of block {comp.block}" + close_names(var, comp.info.variables))
    for direction, port in ports:
        name = port["name"]
        var = comp.variable(name)
        mapped = f" (FMU variable '{var}')" if var != name else ""
        if direction == "inputs" and port.get("required") and (comp.name, var) not in drivers:
            raise ScenarioError(key, f"required input '{name}'{mapped} of block {comp.block} is not connected "
                                     f"and has no input signal")


def _scenario_loop(comp, output, input_, links, components):
    """The signal loop comp.input -> comp.output -> ... -> comp.input through the scenario, or None."""
    def node(c, var):
        return f"{c}.{components[c].display(var)}"
    connections = [(node(*l.source), node(*l.to)) for l in links if l.source]
    blocks = {c.name: ([c.display(u) for u in c.info.inputs], [c.display(y) for y in c.info.outputs])
              for c in components.values() if c.name != comp.name}
    path = graph.path(coupling.signal_edges(connections, blocks), f"{comp.name}.{output}", f"{comp.name}.{input_}")
    return [f"{comp.name}.{input_}"] + path if path else None


def resolve_event(i, e, components, start, step, steps, stop):
    key = f"events[{i}]"
    if not start <= e["time"] <= stop + 1e-9 * step:
        raise ScenarioError(f"{key}.time", f"{e['time']} is outside the run ({start:g} .. {stop:g})")
    comp, var = resolve_name(e["set"], f"{key}.set", components)
    v = comp.info.variables[var]
    if v.type == "Clock":
        raise ScenarioError(f"{key}.set", f"'{e['set']}' is a clock: clocks tick, they are not set (connect an output "
                                          f"clock to a triggered input clock)")
    if v.causality == "input":
        kind = "input"
        if fmi_values.family(comp.kind(var)) not in RECORDABLE:
            raise ScenarioError(f"{key}.set", f"events cannot set {v.type} inputs")
    elif v.causality == "structuralParameter":
        raise ScenarioError(f"{key}.set", f"cannot set '{e['set']}' during the run: it is a structural parameter, "
                                          f"set in configuration mode before initialization (components.{comp.name}."
                                          f"parameters)")
    elif v.causality == "parameter" and v.variability == "tunable":
        kind = "parameter"
    elif v.causality in ("parameter", "structuralParameter"):
        raise ScenarioError(f"{key}.set", f"cannot set '{e['set']}' after initialization: it is a {v.variability} "
                                          f"parameter (only tunable parameters and inputs change during a run)")
    else:
        raise ScenarioError(f"{key}.set", f"cannot set '{e['set']}': it is {_causality(v)} "
                                          f"(only tunable parameters and inputs change during a run)")
    tick = max(0, math.ceil((e["time"] - start) / step - 1e-9))
    if comp.is_array(var) and kind == "parameter":
        raise ScenarioError(f"{key}.set", f"events on array parameters are not supported; '{e['set']}' is an array")
    events = []
    for element in comp.elements(var):   # an event on a whole array input sets every element
        value = typed_value(comp, element, e["value"], f"{key}.value")
        if var in comp.boundary:
            value = comp.to_fmu(var, value)  # events are in the contract's unit
        check_bounds(comp, element, value, f"{key}.value")
        events.append(Event(key=key, tick=tick, component=comp.name, variable=element, value=value, kind=kind))
    return events


# --- order, outputs, metrics ----------------------------------------------------------------------------------
