"""Resolving a Scenario against its FMUs and running every check before a run.

build_plan(scenario) reads the model descriptions, applies the design hook, resolves port maps and variable
names, converts parameter values to their FMI types, works out unit conversions, drivers of each input, events,
the recorded columns and the Gauss-Seidel order. Every problem raises ScenarioError naming the scenario key.
"""
import importlib
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from . import coupling, graph, interpolation
from . import registry as registries
from .blocks import built_block_path, contract, profiles
from .errors import ScenarioError, close_names
from .fmu import read_fmu, type_family
from .memo import DesignMemo
from .model_exchange import PARTITION
from .scenario import DEFAULT_ALGORITHM
from .signals import make_signal, signal_breaks
from .units import UnitMismatch, conversion

EXCHANGEABLE = {"float", "int", "enum", "bool"}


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
    interface: str = "co_simulation"                # or "model_exchange": integrated in the ME partition
    feedthrough: dict = field(default_factory=dict)  # FMU output -> FMU inputs it depends on directly
    boundary: dict = field(default_factory=dict)     # FMU variable -> (scale, offset) to the contract unit
    assumed: dict = field(default_factory=dict)      # FMU variable without a unit -> contract unit assumed
    forbidden: list = field(default_factory=list)    # [(output port, input port)] feedthrough the contract forbids
    input_order: int = None   # highest input derivative order its FMU takes (contract/scenario); None: 1
    isolate: bool = False     # run the FMU in a worker process of its own (cosim.isolation)

    def variable(self, port):
        """FMU variable name for a port or variable name."""
        return self.ports.get(port, port)

    def display(self, variable):
        """Name used in columns and messages: the contract port name when mapped, else the FMU variable."""
        for port, var in self.ports.items():
            if var == variable:
                return port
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


@dataclass
class Event:
    key: str
    tick: int
    component: str
    variable: str
    value: object
    kind: str                  # 'parameter' or 'input'


@dataclass
class Plan:
    """Everything the master needs, resolved and checked."""
    scenario: object
    components: dict
    links: list
    events: list
    start: float
    step: float
    steps: int
    every: int                 # record every `every` steps
    algorithm: str
    order: list
    outputs: list              # [(column name, component, FMU variable)]
    metrics: list              # metric specs with 'of'/'ref' as column names
    init_iterations: int = 100
    init_tolerance: float = 1e-10
    abort_above: float = None   # stop the run when a recorded value's magnitude exceeds this (or is NaN)
    real_time: float = None     # pace the loop to this many times wall-clock time (None: flat out)
    warnings: list = field(default_factory=list)
    model_exchange: dict = None  # ME partition settings (solver, rtol, atol, loop_iterations); None without ME
    me_order: list = field(default_factory=list)     # ME components in feedthrough order
    step_control: object = None  # cosim.step_control.StepControl, or None for fixed steps
    iterate_loops: object = None  # cosim.iteration.IterateLoops, or None: algebraic loops are refused
    derivative_links: list = field(default_factory=list)  # links whose input gets derivatives
    input_derivative_order: int = 0   # run.input_derivatives: 0, 1 or 3 (cosim.interpolation)
    timeout: float = None        # run.timeout: wall seconds before the run stops at a step boundary (cosim.stopping)

    @property
    def stop(self):
        return self.start + self.steps * self.step

    def boundary(self, component, variable):
        """(scale, offset) from the FMU's unit of a variable to the unit results are recorded in."""
        return self.components[component].boundary.get(variable, (1.0, 0.0))


def build_plan(scenario):
    """Resolve and check `scenario` (a cosim.scenario.Scenario); returns a Plan or raises ScenarioError."""
    data = scenario.data
    notes = []
    components = {name: _component(name, spec, scenario.base_dir, notes)
                  for name, spec in data["components"].items()}
    designed = _design(_design_entries(data, components, scenario.base_dir), components, scenario.base_dir, notes)
    for (comp, var), (key, value) in designed.items():  # first: explicit parameters below win over the hook
        _set_value(components[comp], var, value, key, "parameters")
    for name, spec in data["components"].items():
        _values(components[name], spec.get("parameters", {}), f"components.{name}.parameters", "parameters")
        _values(components[name], spec.get("start", {}), f"components.{name}.start", "start")

    run = data["run"]
    start = float(run.get("start", 0.0))
    step = float(run["step"])
    steps = round((run["stop"] - start) / step)
    every = round(run.get("output_interval", step) / step)
    links, drivers = [], {}
    for i, c in enumerate(data.get("connections", [])):
        links.append(_connection(i, c, components, drivers))
    for i, s in enumerate(data.get("inputs", [])):
        links.append(_signal(i, s, components, drivers, scenario.base_dir))
    for comp in components.values():
        _check_contract(comp, drivers, links, components)
    events = [_event(i, e, components, start, step, steps) for i, e in enumerate(data.get("events", []))]
    for e in events:
        if e.kind == "parameter" and components[e.component].interface == "model_exchange":
            raise ScenarioError(f"{e.key}.set", f"'{e.component}' runs through Model Exchange: events on its "
                                                f"parameters are not supported, only on its inputs")
    events.sort(key=lambda e: e.tick)

    algorithm = run.get("algorithm", DEFAULT_ALGORITHM)
    # a direct-feedthrough loop is iterated with run.iterate_loops, and under order 3, which iterates every loop
    iterated = "iterate_loops" in run or run.get("input_derivatives") == interpolation.HERMITE
    order, warnings = _order(components, links, algorithm, iterate=iterated)
    me_order, model_exchange = _model_exchange(components, links, data["components"])
    warnings = notes + warnings
    outputs = _outputs(run.get("outputs"), components, links)
    metrics = _metrics(data.get("metrics", []), components, outputs)
    _check_record_size(steps, every, len(outputs))
    _check_wall_time(run, start, start + steps * step, model_exchange)
    from . import iteration, step_control   # here: they import the observers, which import this module
    control = step_control.settings(run, step, every, components)
    derivative_order = run.get("input_derivatives") or 0
    derivative = _derivative_links(run, components, links, control, algorithm)
    iterate = iteration.settings(run, algorithm, components, links, order,
                                 derivative if derivative_order == interpolation.HERMITE else None)
    return Plan(scenario=scenario, components=components, links=links, events=events, start=start, step=step,
                steps=steps, every=every, algorithm=algorithm, order=order, outputs=outputs, metrics=metrics,
                init_iterations=int(run.get("init_iterations", 100)),
                init_tolerance=float(run.get("init_tolerance", 1e-10)), warnings=warnings,
                abort_above=run.get("abort_above"), real_time=run.get("real_time"),
                model_exchange=model_exchange, me_order=me_order, step_control=control,
                iterate_loops=iterate, derivative_links=derivative, input_derivative_order=derivative_order,
                timeout=run.get("timeout"))


def _derivative_links(run, components, links, step_controlled, algorithm):
    """The links whose input gets derivatives (cosim.interpolation). Order 1 does not combine with step control
    or iterated coupling, whose steps hold the inputs; order 3 iterates Gauss-Seidel steps."""
    setting = run.get("input_derivatives")
    key = "run.input_derivatives"
    if setting == 1 and (step_controlled or "iterate_loops" in run):
        raise ScenarioError(key, "= 1 does not combine with run.step_control or run.iterate_loops (their steps "
                                 "hold the inputs); use 0, or 3 (iterated cubic interpolation)")
    if setting == interpolation.HERMITE:
        if step_controlled:
            raise ScenarioError(key, "= 3 does not combine with run.step_control: it iterates fixed steps")
        if algorithm != "gauss_seidel":
            raise ScenarioError(key, f"= 3 iterates Gauss-Seidel steps; run.algorithm is {algorithm}")
    return interpolation.derivative_links(setting, components, links)


MAX_RECORD_VALUES = 10 ** 8   # rows x columns of the recorded table (800 MB of float64)
MAX_PACED_SECONDS = 1e7       # wall time of a run.real_time run (about 116 days)
MAX_SOLVER_STEPS = 10 ** 9    # (run.stop - run.start) / solver.max_step of the Model Exchange partition


def _check_wall_time(run, start, stop, model_exchange):
    """Pacing and the ME solver's max_step must leave a run that ends: both are bounded."""
    factor = run.get("real_time")
    if factor is not None and not (stop - start) / factor <= MAX_PACED_SECONDS:
        raise ScenarioError("run.real_time", f"a factor of {factor:g} paces the {stop - start:g} s run over "
                                             f"{(stop - start) / factor:.3g} s of wall time, more than the limit "
                                             f"{MAX_PACED_SECONDS:.0e} s (about 116 days)")
    max_step = (model_exchange or {}).get("max_step")
    if max_step is not None and not (stop - start) / max_step <= MAX_SOLVER_STEPS:
        raise ScenarioError(model_exchange["key"] + ".max_step",
                            f"(run.stop - run.start) / max_step = {(stop - start) / max_step:.3g} solver steps at "
                            f"least, more than the limit {MAX_SOLVER_STEPS:.0e}; raise max_step")


def record_rows(steps, every):
    """Rows recorded for `steps` steps recorded every `every` steps (the last step always)."""
    return steps // every + 1 + (1 if steps % every else 0)


def _check_record_size(steps, every, columns):
    rows = record_rows(steps, every)
    if rows * (columns + 1) > MAX_RECORD_VALUES:
        raise ScenarioError("run", f"recording {rows} rows x {columns + 1} columns = {rows * (columns + 1):.3g} "
                                   f"values, more than the limit {MAX_RECORD_VALUES:.0e} (800 MB); raise "
                                   f"run.output_interval, shorten the run or list fewer run.outputs")


# --- components ---------------------------------------------------------------------------------------------

def _component(name, spec, base_dir, notes):
    key = f"components.{name}"
    block = spec.get("block")
    interface = spec.get("interface", "co_simulation")
    if "fmu" in spec:
        for option in ("backend", "fmi_version"):
            if option in spec:
                raise ScenarioError(f"{key}.{option}", "only applies to built blocks (block: without fmu:)")
        path = (Path(base_dir) / spec["fmu"]).resolve()
        info = read_fmu(path, f"{key}.fmu", interface)
        block_contract = contract(block, f"{key}.block", base_dir) if block else None
    else:
        path = built_block_path(block, spec.get("backend"), spec.get("fmi_version"), key, base_dir)
        block_contract = contract(block, f"{key}.block", base_dir)
        if not path.is_file():
            build = registries.required(key, base_dir).build_command
            raise ScenarioError(key, f"built block {block} not found at {path}" + (f"; run `{build}`" if build else ""))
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
    return comp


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
        var = _variable(comp, y, where)
        if comp.info.variables[var].causality != "output":
            raise ScenarioError(where, f"'{y}' is not an output of {comp.path.name}")
        resolved[var] = set()
        for u in us:
            uvar = _variable(comp, u, where)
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


def _variable(comp, name, key):
    """FMU variable for a port/variable name of `comp`, or ScenarioError with close names (for a contract port
    the FMU lacks: the profiles that need it and those the FMU meets)."""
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
    return var


def _resolve(text, key, components):
    """'comp.var' -> (Component, FMU variable)."""
    name, _, var = text.partition(".")
    if name not in components:
        hint = close_names(name, components) or f" (components: {', '.join(components)})"
        raise ScenarioError(key, f"unknown component '{name}'{hint}")
    comp = components[name]
    return comp, _variable(comp, var, key)


def _typed(comp, var, value, key):
    """A scenario value converted to the FMI type of `var`."""
    v = comp.info.variables[var]
    family = type_family(v.type)
    is_number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if family == "float" and is_number:
        return float(value)
    if family == "int" and (isinstance(value, int) and not isinstance(value, bool)
                            or isinstance(value, float) and value.is_integer()):
        return int(value)
    if family == "bool" and isinstance(value, bool):
        return value
    if family == "string" and isinstance(value, (str, int, float)):
        return str(value)
    if family == "enum":
        items = comp.info.enumeration_items(var)
        if isinstance(value, str) and value in items:
            return items[value]
        if isinstance(value, int) and not isinstance(value, bool) and (value in items.values() or not items):
            return value
        raise ScenarioError(key, f"{value!r} is not an item of enumeration {v.declaredType.name} "
                                 f"({', '.join(items)})")
    expected = {"float": "a number", "int": "an integer", "bool": "true or false", "string": "a string"}
    raise ScenarioError(key, f"expected {expected.get(family, family)} for {v.type} variable '{var}', "
                             f"got {value!r}")


def _set_value(comp, var, value, key, kind):
    v = comp.info.variables[var]
    if kind == "parameters":
        if v.causality not in ("parameter", "structuralParameter"):
            raise ScenarioError(key, f"'{var}' is not a parameter (causality {v.causality}); "
                                     f"use start: for start values")
    elif v.variability == "constant" or not (v.initial in ("exact", "approx") or v.causality == "input"):
        raise ScenarioError(key, f"cannot set a start value for '{var}' (causality {v.causality}, "
                                 f"initial {v.initial})")
    if v.variability == "constant":
        raise ScenarioError(key, f"'{var}' is a constant")
    value = _typed(comp, var, value, key)
    value = comp.to_fmu(var, value) if var in comp.boundary else value
    _check_bounds(comp, var, value, key)
    getattr(comp, kind)[var] = value


POSITIVE_MIN = math.ulp(0.0)   # a declared min of 5e-324, the smallest double above 0, says "must be > 0"


def _check_bounds(comp, var, value, key):
    """A number must lie within the min and max its FMU declares for `var` (value in the FMU's unit)."""
    v = comp.info.variables[var]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or type_family(v.type) not in ("float", "int"):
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


def _values(comp, values, key, kind):
    for name, value in values.items():
        var = _variable(comp, name, f"{key}.{name}")
        _set_value(comp, var, value, f"{key}.{name}", kind)


def _design_entries(data, components, base_dir):
    """[(key, component name, function, args)] of every design hook: the top-level `design:` entries (with
    apply_to), then each component's own `design:`, whose function defaults to the one the block registry
    declares for the component's block."""
    spec = data.get("design")
    specs = [] if not spec else spec if isinstance(spec, list) else [spec]
    entries = []
    for i, d in enumerate(specs):
        key = f"design[{i}]" if isinstance(spec, list) else "design"
        if d["apply_to"] not in components:
            raise ScenarioError(f"{key}.apply_to", f"unknown component '{d['apply_to']}'"
                                + close_names(d["apply_to"], components))
        entries.append((key, d["apply_to"], d["function"], d.get("args", {})))
    for name, comp_spec in data["components"].items():
        if "design" not in comp_spec:
            continue
        d, key, block = comp_spec["design"], f"components.{name}.design", components[name].block
        function = d.get("function")
        if function is None:
            project = registries.registry(base_dir) if block else None
            implementation = project.implementations.get(block) if project else None
            function = implementation.design_hook if implementation else None
            if function is None:
                whose = f"for block {block} " if block else ""
                raise ScenarioError(f"{key}.function", f"required: the block registry declares no design hook "
                                                       f"{whose}(implementations.<block>.design_hook)")
        entries.append((key, name, function, d.get("args", {})))
    return entries


def _design(entries, components, base_dir, notes):
    """Call the design hooks; returns {(component, FMU variable): (key, value)}. On a block component, a hook
    none of whose parameters the FMU has designs another implementation of the block (the one a swapped-out
    entry named): not applied, with a note. Elsewhere every returned name must be a parameter."""
    result = {}
    for key, name, function, args in entries:
        comp = components[name]
        values, memo = _hook_values(function, args, key, base_dir)
        if not isinstance(values, Mapping):
            raise ScenarioError(f"{key}.function", f"{function} returned {type(values).__name__}, "
                                                   f"expected a dict {{parameter: value}}")
        if comp.block and values and not any(comp.variable(n) in comp.info.variables
                                             for n in values if isinstance(n, str)):
            shown = ", ".join(list(values)[:3]) + (", ..." if len(values) > 3 else "")
            notes.append(f"{key}: {function} sets {len(values)} parameters ({shown}), none of which "
                         f"{comp.path.name} has: the design is for another implementation; not applied")
            continue
        checked = {}
        for name_, value in values.items():   # the same checks for a result from the memo
            where = f"{key}.function (returned '{name_}')"
            if not isinstance(name_, str):
                raise ScenarioError(where, f"parameter names must be strings, got {type(name_).__name__}")
            if hasattr(value, "item") and getattr(value, "size", 1) == 1:  # a numpy scalar or 1-element array
                value = value.item()
            if not isinstance(value, (bool, int, float, str)):
                raise ScenarioError(where, f"expected a number, string or boolean, got {type(value).__name__}"
                                           + (f" of shape {value.shape}" if hasattr(value, "shape") else ""))
            if isinstance(value, float) and not math.isfinite(value):
                raise ScenarioError(where, f"{value} is not a finite number")
            var = _variable(comp, name_, where)
            result[(comp.name, var)] = (where, value)
            checked[name_] = value
        if memo is not None:
            memo.store(checked)
    return result


def _hook_values(function_name, args, key, base_dir):
    """(the hook's result, the DesignMemo to store it in, or None when it came from the memo)."""
    module_name, func_name = function_name.split(":")
    project = registries.registry(base_dir)
    paths = [str(p) for p in (project.python_path if project else [])] + [str(base_dir)]
    added = [p for p in dict.fromkeys(paths) if p not in sys.path]
    sys.path[:0] = added
    try:
        memo = DesignMemo(function_name, args)   # the source is found where the import would look
        values = memo.load()
        if values is not None:
            return values, None
        try:
            module = importlib.import_module(module_name)
        except Exception as e:
            raise ScenarioError(f"{key}.function", f"cannot import '{module_name}': {e}") from None
        function = getattr(module, func_name, None)
        if not callable(function):
            raise ScenarioError(f"{key}.function", f"'{module_name}' has no callable '{func_name}'")
        try:
            return function(**args), memo
        except ScenarioError:
            raise
        except (Exception, SystemExit) as e:  # a hook calling sys.exit() must not end the run silently
            raise ScenarioError(f"{key}.function", f"{function_name} raised {type(e).__name__}: {e}") from None
    finally:
        for p in added:
            sys.path.remove(p)


# --- connections, signals, events -----------------------------------------------------------------------------

def _label(var, text):
    """"'plant.u' (FMU variable 'u_raw')" when a port map renames the variable, else "'plant.u'"."""
    port = text.partition(".")[2]
    return f"'{text}'" + (f" (FMU variable '{var}')" if port != var else "")


def _drive(drivers, comp, var, key, text):
    if (comp.name, var) in drivers:
        raise ScenarioError(f"{key}.to", f"input '{text}' is already driven by {drivers[(comp.name, var)]}")
    drivers[(comp.name, var)] = key


def _connection(i, c, components, drivers):
    key = f"connections[{i}]"
    a, y = _resolve(c["from"], f"{key}.from", components)
    b, u = _resolve(c["to"], f"{key}.to", components)
    vy, vu = a.info.variables[y], b.info.variables[u]
    if vy.causality != "output":
        raise ScenarioError(f"{key}.from", f"cannot connect from '{c['from']}': it is {_causality(vy)}, not an output")
    if vu.causality != "input":
        raise ScenarioError(f"{key}.to", f"cannot connect to '{c['to']}': it is {_causality(vu)}, not an input")
    fy, fu = type_family(vy.type), type_family(vu.type)
    if fy != fu:
        raise ScenarioError(key, f"type mismatch: '{c['from']}' is {vy.type}, '{c['to']}' is {vu.type}")
    if fy not in EXCHANGEABLE:
        raise ScenarioError(key, f"{vy.type} connections are not supported")
    scale, offset = 1.0, 0.0
    if "transformation" in c:
        if fy != "float":
            raise ScenarioError(f"{key}.transformation", f"applies to Real connections only, '{c['from']}' is {vy.type}")
        scale, offset = float(c["transformation"].get("factor", 1.0)), float(c["transformation"].get("offset", 0.0))
    elif fy == "float":
        uy, uu = a.fmu_unit(y), b.fmu_unit(u)
        try:
            scale, offset = conversion(uy, uu, a.info.units, b.info.units)
        except UnitMismatch as e:
            raise ScenarioError(key, f"incompatible units: {_label(y, c['from'])} [{uy}] -> "
                                     f"{_label(u, c['to'])} [{uu}] ({e})") from None
    _drive(drivers, b, u, key, c["to"])
    return Link(key=key, to=(b.name, u), source=(a.name, y), scale=scale, offset=offset)


def _causality(v):
    return {"input": "an input", "output": "an output", "parameter": "a parameter",
            "calculatedParameter": "a calculated parameter"}.get(v.causality, f"a {v.causality} variable")


def _signal(i, s, components, drivers, base_dir):
    key = f"inputs[{i}]"
    comp, var = _resolve(s["to"], f"{key}.to", components)
    v = comp.info.variables[var]
    if v.causality != "input":
        raise ScenarioError(f"{key}.to", f"'{s['to']}' is {_causality(v)}, not an input")
    if type_family(v.type) not in EXCHANGEABLE:
        raise ScenarioError(f"{key}.to", f"signals cannot drive {v.type} inputs")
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
    _drive(drivers, comp, var, key, s["to"])
    if scale != 1.0 or offset != 0.0:
        raw = function
        function = lambda t: scale * raw(t) + offset  # noqa: E731 (converted once per chunk, not per step)
    return Link(key=key, to=(comp.name, var), signal=function, breaks=breaks)


def _check_contract(comp, drivers, links, components):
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


def _event(i, e, components, start, step, steps):
    key = f"events[{i}]"
    stop = start + steps * step
    if not start <= e["time"] <= stop + 1e-9 * step:
        raise ScenarioError(f"{key}.time", f"{e['time']} is outside the run ({start:g} .. {stop:g})")
    comp, var = _resolve(e["set"], f"{key}.set", components)
    v = comp.info.variables[var]
    if v.causality == "input":
        kind = "input"
        if type_family(v.type) not in EXCHANGEABLE:
            raise ScenarioError(f"{key}.set", f"events cannot set {v.type} inputs")
    elif v.causality in ("parameter", "structuralParameter") and v.variability == "tunable":
        kind = "parameter"
    elif v.causality in ("parameter", "structuralParameter"):
        raise ScenarioError(f"{key}.set", f"cannot set '{e['set']}' after initialization: it is a {v.variability} "
                                          f"parameter (only tunable parameters and inputs change during a run)")
    else:
        raise ScenarioError(f"{key}.set", f"cannot set '{e['set']}': it is {_causality(v)} "
                                          f"(only tunable parameters and inputs change during a run)")
    tick = max(0, math.ceil((e["time"] - start) / step - 1e-9))
    value = _typed(comp, var, e["value"], f"{key}.value")
    if var in comp.boundary:
        value = comp.to_fmu(var, value)  # events are in the contract's unit
    _check_bounds(comp, var, value, f"{key}.value")
    return Event(key=key, tick=tick, component=comp.name, variable=var, value=value, kind=kind)


# --- order, outputs, metrics ----------------------------------------------------------------------------------

def _order(components, links, algorithm, iterate=False):
    """(slave order, warnings); a direct-feedthrough loop is an error for gauss_seidel unless it is iterated.

    The Model Exchange components count as one slave, the partition (cosim.model_exchange.PARTITION), whose
    outputs at the end of a step depend on its inputs over the step only: no direct feedthrough.
    """
    me = {n for n, c in components.items() if c.interface == "model_exchange"}
    slave = {n: (PARTITION if n in me else n) for n in components}
    names = list(dict.fromkeys(slave[n] for n in components))
    edges = [(slave[l.source[0]], l.source[1], slave[l.to[0]], l.to[1]) for l in links
             if l.source and not (l.source[0] in me and l.to[0] in me)]
    feedthrough = {c.name: c.feedthrough for c in components.values() if c.name not in me}
    loop = graph.algebraic_loop(edges, feedthrough)
    warnings = []
    if loop:
        shown = graph.format_loop(f"{n.partition('.')[0]}.{components[n.partition('.')[0]].display(n.partition('.')[2])}"
                                  for n in loop)
        message = f"algebraic loop through direct feedthrough: {shown}"
        if algorithm == "gauss_seidel" and not iterate:
            raise ScenarioError("connections", f"{message}; declare output dependencies in the FMUs "
                                               f"(missing ones mean 'depends on all inputs'), state them with "
                                               f"components.<name>.feedthrough, solve the loop at every step "
                                               f"with run.iterate_loops, or use run.algorithm: jacobi")
        if algorithm == "jacobi":
            warnings.append(message + " (jacobi delays every connection by one step)")
    if algorithm == "jacobi":
        return names, warnings
    return graph.gauss_seidel_order(names, edges, feedthrough), warnings


def _model_exchange(components, links, specs):
    """(ME components in feedthrough order, partition settings) or ([], None) without ME components."""
    me = [n for n, c in components.items() if c.interface == "model_exchange"]
    given = {}
    for name, spec in specs.items():
        if "solver" in spec and name not in me:
            raise ScenarioError(f"components.{name}.solver", "applies to interface: model_exchange only")
        if "solver" in spec:
            given[name] = spec["solver"]
    if not me:
        return [], None
    chosen = next(iter(given.values()), {})
    for name, solver in given.items():
        if solver != chosen:
            first = next(iter(given))
            raise ScenarioError(f"components.{name}.solver", f"differs from components.{first}.solver: all Model "
                                                             f"Exchange components are integrated by one solver")
    edges = [(l.source[0], l.source[1], l.to[0], l.to[1]) for l in links
             if l.source and l.source[0] in me and l.to[0] in me]
    feedthrough = {n: components[n].feedthrough for n in me}
    order = graph.gauss_seidel_order(me, edges, feedthrough)
    settings = {"solver": chosen.get("method", "cvode"), "rtol": float(chosen.get("rtol", 1e-6)),
                "atol": float(chosen.get("atol", 1e-10)), "loop_iterations": int(chosen.get("loop_iterations", 50)),
                "max_step": chosen.get("max_step"),
                "key": f"components.{next(iter(given))}.solver" if given else "components"}
    key = f"components.{next(iter(given))}.solver.method" if given else "components"
    with_indicators = [n for n in me if components[n].info.model_description.numberOfEventIndicators]
    if settings["solver"] != "cvode" and with_indicators:
        count = components[with_indicators[0]].info.model_description.numberOfEventIndicators
        raise ScenarioError(key, f"solver {settings['solver']} does not handle event indicators (component "
                                 f"{with_indicators[0]} has {count}); use method: cvode")
    return order, settings


def _outputs(requested, components, links):
    """[(column, component, FMU variable)] to record."""
    columns = []
    if requested is not None:
        for i, text in enumerate(requested):
            comp, var = _resolve(text, f"run.outputs[{i}]", components)
            if type_family(comp.info.variables[var].type) not in EXCHANGEABLE:
                raise ScenarioError(f"run.outputs[{i}]", f"{comp.info.variables[var].type} variables cannot be recorded")
            columns.append((f"{comp.name}.{comp.display(var)}", comp.name, var))
    else:
        driven = {l.to for l in links}
        for comp in components.values():
            for v in comp.info.model_description.modelVariables:
                wanted = v.causality == "output" or (comp.name, v.name) in driven
                if wanted and type_family(v.type) in EXCHANGEABLE:
                    columns.append((f"{comp.name}.{comp.display(v.name)}", comp.name, v.name))
    seen, unique = set(), []
    for c in columns:
        if c[0] not in seen:
            seen.add(c[0])
            unique.append(c)
    return unique


def _metrics(specs, components, outputs):
    """Metric specs with variables resolved to column names; unrecorded variables are added to `outputs`."""
    resolved = []
    names = set()
    for i, m in enumerate(specs):
        key = f"metrics[{i}]"
        if m["name"] in names:
            raise ScenarioError(f"{key}.name", f"duplicate metric name '{m['name']}'")
        names.add(m["name"])
        m = dict(m)
        for field_name in ("of", "ref"):
            if field_name in m:
                comp, var = _resolve(m[field_name], f"{key}.{field_name}", components)
                column = f"{comp.name}.{comp.display(var)}"
                if column not in {c[0] for c in outputs}:
                    outputs.append((column, comp.name, var))
                m[field_name] = column
        window = m.get("window")
        if window and window[1] <= window[0]:
            raise ScenarioError(f"{key}.window", f"end must be > start, got {window}")
        band = m.get("band")
        if band and band[1] <= band[0]:
            raise ScenarioError(f"{key}.band", f"upper frequency must be > lower, got {band}")
        resolved.append(m)
    return resolved
