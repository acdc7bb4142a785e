"""Resolving a Scenario against its FMUs and running every check before a run.

build_plan(scenario) reads the model descriptions, applies the design hook, resolves port maps and variable
names, converts parameter values to their FMI types, works out unit conversions, drivers of each input, events,
the recorded columns and the Gauss-Seidel order. Every problem raises ScenarioError naming the scenario key.
"""
import importlib
import itertools
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from . import coupling, graph, interpolation, iteration, rates, step_control
from .algorithms import ALGORITHMS
from . import registry as registries
from .blocks import built_block_path, contract, owner, profiles
from .errors import ScenarioError, close_names
from .fmu import array_element, element_name, read_fmu, split_element
from .memo import DesignMemo
from .model_exchange import PARTITION
from .observers import record_rows
from .scenario import DEFAULT_ALGORITHM
from .signals import converted, make_signal, signal_breaks
from .units import UnitMismatch, conversion
from . import values as fmi_values

RECORDABLE = {"float", "int", "enum", "bool", "string", "binary", "clock"}   # cosim.values families; a clock: ticks
SIGNAL_TARGETS = {"float", "int", "enum", "bool"}                   # what an input signal may drive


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
    algorithm: str             # run.algorithm, the name algorithm_class is registered under (cosim.algorithms)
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
    last_step: float = None     # the last step's size: run.step, or shorter when run.stop is off the step grid
    stop_time: float = None     # the time of the last tick: start + steps * step, or run.stop off the grid
    defaults: dict = field(default_factory=dict)   # {run key: where its value came from} for keys the FMUs gave
    clocks: dict = field(default_factory=dict)     # {(component, clock): cosim.clocks.Clock}
    run_step: float = None      # run.step; `step` is the base tick, shorter when a component steps faster
    schedule: object = None     # cosim.rates.Schedule of a multi-rate or sampled plan, else None
    sampling: dict = field(default_factory=dict)   # {component: sampling parameter} the plan set (_sampling)
    algorithm_class: object = None   # the class registered as `algorithm`: what the master asks of the algorithm
    kernel: bool = True         # run.kernel: False keeps the stepping loop in Python (cosim.kernel.path)
    observers: list = field(default_factory=list)   # a user's cosim.observers.Observer instances, called by the loop

    def __post_init__(self):
        if self.algorithm_class is None:
            self.algorithm_class = ALGORITHMS[self.algorithm]
        if self.last_step is None:
            self.last_step = self.step
        if self.stop_time is None:
            self.stop_time = self.start + self.steps * self.step
        if self.run_step is None:
            self.run_step = self.step

    @property
    def stop(self):
        return self.stop_time

    @property
    def short_last_step(self):
        """Whether the last step is shorter than run.step (run.stop is not a whole number of steps)."""
        return self.last_step != self.step

    def boundary(self, component, variable):
        """(scale, offset) from the FMU's unit of a variable to the unit results are recorded in."""
        return self.components[component].boundary.get(variable, (1.0, 0.0))


def build_plan(scenario):
    """Resolve and check `scenario` (a cosim.scenario.Scenario); returns a Plan or raises ScenarioError."""
    data = scenario.data
    notes = []
    components = {name: _component(name, spec, scenario.base_dir, notes)
                  for name, spec in data["components"].items()}
    _check_instances(components)
    designed = _design(_design_entries(data, components, scenario.base_dir), components, scenario.base_dir, notes)
    for (comp, var), (key, value) in designed.items():  # first: explicit parameters below win over the hook
        _set_value(components[comp], var, value, key, "parameters")
    for name, spec in data["components"].items():
        _values(components[name], spec.get("parameters", {}), f"components.{name}.parameters", "parameters")
        _values(components[name], spec.get("start", {}), f"components.{name}.start", "start")

    run = data["run"]
    start, stop, run_step, defaults = _experiment(run, components)
    step, periods = rates.resolve(components, data["components"], run_step)   # step: the base tick
    if step != run_step:
        from .scenario import check_times
        check_times(start, stop, step, run.get("output_interval", run_step))
    steps, last_step, stop_time = _steps(start, stop, step)
    every = round(run.get("output_interval", run_step) / step)
    links, drivers = [], {}
    clock_links = []   # connections of clocks: (key, (component, output clock), (component, input clock))
    for i, c in enumerate(data.get("connections", [])):
        links.extend(_connection(i, c, components, drivers, clock_links))
    for i, s in enumerate(data.get("inputs", [])):
        links.extend(_signal(i, s, components, drivers, scenario.base_dir))
    for comp in components.values():
        _check_contract(comp, drivers, links, components)
    events = [ev for i, e in enumerate(data.get("events", []))
              for ev in _event(i, e, components, start, step, steps, stop_time)]
    for e in events:
        if e.kind == "parameter" and components[e.component].interface == "model_exchange":
            raise ScenarioError(f"{e.key}.set", f"'{e.component}' runs through Model Exchange: events on its "
                                                f"parameters are not supported, only on its inputs")
    events.sort(key=lambda e: e.tick)
    from .clocks import plan_clocks
    clocks = plan_clocks(components, data["components"], clock_links, step)
    _check_clocked(clocks, components, run, last_step, step)

    algorithm = _algorithm(run)
    # a direct-feedthrough loop is iterated with run.iterate_loops, and under order 3, which iterates every loop
    iterated = "iterate_loops" in run or run.get("input_derivatives") == interpolation.HERMITE
    order, warnings = _order(components, links, algorithm, iterate=iterated, given=run.get("order"))
    schedule = rates.schedule(components, links, order, algorithm, periods)
    rates.check(schedule, run, steps, step, last_step, clocks,
                [n for n, c in components.items() if c.interface == "model_exchange"])
    sampling = _sampling(components, links, order, algorithm, data["components"], scenario.base_dir)
    me_order, model_exchange = _model_exchange(components, links, data["components"])
    warnings = notes + warnings
    outputs = _outputs(run.get("outputs"), components, links)
    metrics = _metrics(data.get("metrics", []), components, outputs)
    _check_isolated(components, links, outputs)
    _check_record_size(steps, every, len(outputs))
    _check_wall_time(run, start, start + steps * step, model_exchange)
    control = step_control.settings(run, step, every, components)
    derivative_order = run.get("input_derivatives") or 0
    derivative = _derivative_links(run, components, links, control, algorithm)
    iterate = iteration.settings(run, algorithm, components, links, order,
                                 derivative if derivative_order == interpolation.HERMITE else None)
    _check_last_step(last_step, step, run, components, warnings)
    return Plan(scenario=scenario, components=components, links=links, events=events, start=start, step=step,
                steps=steps, every=every, algorithm=algorithm.name, algorithm_class=algorithm, order=order,
                outputs=outputs, metrics=metrics,
                last_step=last_step, stop_time=stop_time, defaults=defaults, clocks=clocks,
                init_iterations=int(run.get("init_iterations", 100)),
                init_tolerance=float(run.get("init_tolerance", 1e-10)), warnings=warnings,
                abort_above=run.get("abort_above"), real_time=run.get("real_time"), kernel=run.get("kernel", True),
                model_exchange=model_exchange, me_order=me_order, step_control=control,
                iterate_loops=iterate, derivative_links=derivative, input_derivative_order=derivative_order,
                timeout=run.get("timeout"), run_step=run_step, schedule=schedule, sampling=sampling)


def _experiment(run, components):
    """(start, stop, step, {key: where it came from}): the scenario's run.start/stop/step, else the FMUs'
    DefaultExperiment (start and stop: the value every FMU that gives one agrees on; step: the smallest
    stepSize), else start 0 and for the step fmpy's default for the run's length."""
    defaults = {}

    def declared(attribute):
        found = {}
        for comp in components.values():
            de = comp.info.model_description.defaultExperiment
            value = getattr(de, attribute, None) if de is not None else None
            if value is not None:
                found[comp.name] = float(value)
        return found

    def agreed(key, attribute):
        found = declared(attribute)
        if len(set(found.values())) > 1:
            shown = ", ".join(f"{n}: {v:g}" for n, v in found.items())
            raise ScenarioError(f"run.{key}", f"not given, and the FMUs' DefaultExperiment {attribute} differ "
                                              f"({shown}); give run.{key}")
        if found:
            defaults[key] = f"DefaultExperiment {attribute} of {', '.join(found)}"
            return next(iter(found.values()))
        return None

    start = float(run["start"]) if "start" in run else (agreed("start", "startTime") or 0.0)
    if "stop" in run:
        stop = float(run["stop"])
    else:
        stop = agreed("stop", "stopTime")
        if stop is None:
            raise ScenarioError("run.stop", "not given, and no FMU declares a DefaultExperiment stopTime")
    if "step" in run:
        step = float(run["step"])
    else:
        found = declared("stepSize")
        if found:
            step = min(found.values())
            defaults["step"] = "smallest DefaultExperiment stepSize (" + ", ".join(
                f"{n}: {v:g}" for n, v in found.items()) + ")"
        else:
            me_only = all(c.interface == "model_exchange" for c in components.values())
            step = _default_step(stop - start, me_only) if stop > start else 1.0
            defaults["step"] = "no FMU declares a DefaultExperiment stepSize: fmpy's default for the run's length"
    from .scenario import check_times
    check_times(start, stop, step, run.get("output_interval", step))
    return start, stop, step, defaults


def _default_step(length, model_exchange):
    """fmpy.simulate_fmu's output interval for a run of this length: for Model Exchange 10^(round(log10 length)
    - 3), doubled until at most 1000 steps; for Co-Simulation fmpy.util.auto_interval (500 to 1000 steps)."""
    if model_exchange:
        step = 10.0 ** (round(math.log10(length)) - 3)
        while length / step > 1000:
            step *= 2
        return step
    from fmpy.util import auto_interval
    return float(auto_interval(length))


def _steps(start, stop, step):
    """(steps, last step's size, time of the last tick). The last step is shorter than `step` when the stop is
    not a whole number of steps after the start (within 1e-9 of a step it is taken as whole)."""
    k = (stop - start) / step
    n = round(k)
    if n >= 1 and abs(k - n) <= 1e-9 * max(1.0, n):
        return n, step, start + n * step
    steps = math.ceil(k)
    return steps, stop - (start + (steps - 1) * step), stop


def _check_clocked(clocks, components, run, last_step, step):
    """Mark the clocked components (their clocked outputs change at clock ticks only: no direct feedthrough in
    the steps); refuse what does not combine with clocks, in one line each."""
    clocked = sorted({c.component for c in clocks.values()})
    for name in clocked:
        comp = components[name]
        comp.clocked = True
        for y in comp.info.outputs:
            if comp.interface == "scheduled_execution" or comp.clock_of(y) is not None:
                comp.feedthrough[y] = set()

    if not clocked:
        for name, comp in components.items():
            if comp.interface == "scheduled_execution":
                raise ScenarioError(f"components.{name}.interface", f"scheduled_execution runs model partitions at "
                                                                   f"clock ticks; {comp.path.name} has no clocks")
        return
    for option in ("step_control", "iterate_loops", "input_derivatives"):
        if run.get(option):
            raise ScenarioError(f"run.{option}", f"does not combine with FMI 3 clocks ({', '.join(clocked)}): clocks "
                                                 f"tick on the fixed communication grid")
    for name in clocked:
        if components[name].isolate:
            raise ScenarioError(f"components.{name}.isolate", "an isolated component's worker forwards plain FMI "
                                                              "calls; clocked FMUs run in the master's process only")
    if last_step != step:
        raise ScenarioError("run.stop", f"is not a whole number of run.step after run.start; clocks ({', '.join(clocked)}) "
                                        f"tick on the fixed communication grid")


def _check_last_step(last_step, step, run, components, warnings):
    """Refuse what does not take a shorter last step; warn about FMUs that may not take it."""
    if last_step == step:
        return
    for option in ("step_control", "iterate_loops"):
        if option in run:
            raise ScenarioError("run.stop", f"is not a whole number of run.step after run.start (the last step would "
                                            f"be {last_step:g} s); run.{option} needs a whole number of steps")
    if run.get("input_derivatives"):
        raise ScenarioError("run.stop", f"is not a whole number of run.step after run.start (the last step would be "
                                        f"{last_step:g} s); run.input_derivatives needs a whole number of steps")
    for comp in components.values():
        cs = comp.info.model_description.coSimulation
        if comp.interface == "co_simulation" and cs is not None and not cs.canHandleVariableCommunicationStepSize:
            warnings.append(f"components.{comp.name}: {comp.path.name} does not declare "
                            f"canHandleVariableCommunicationStepSize; its last step is {last_step:g} s, not "
                            f"run.step ({step:g} s)")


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
        if not algorithm.iterable:
            raise ScenarioError(key, f"= 3 iterates Gauss-Seidel steps; run.algorithm is {algorithm.name}")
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


def _check_isolated(components, links, outputs):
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


def _check_instances(components):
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


def _resolve(text, key, components):
    """'comp.var' -> (Component, FMU variable)."""
    name, _, var = text.partition(".")
    if name not in components:
        hint = close_names(name, components) or f" (components: {', '.join(components)})"
        raise ScenarioError(key, f"unknown component '{name}'{hint}")
    comp = components[name]
    return comp, _variable(comp, var, key)


def _typed(comp, var, value, key):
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


def _set_value(comp, var, value, key, kind):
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
    value = _typed(comp, var, value, key)
    value = comp.to_fmu(var, value) if var in comp.boundary else value
    _check_bounds(comp, var, value, key)
    getattr(comp, kind)[var] = value


POSITIVE_MIN = math.ulp(0.0)   # a declared min of 5e-324, the smallest double above 0, says "must be > 0"


def _check_bounds(comp, var, value, key):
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
    typed = [_typed(comp, var, x, f"{key}[{i}]") for i, x in enumerate(flat)]
    if var in comp.boundary:
        typed = [comp.to_fmu(var, x) for x in typed]
    return typed


def _flatten(value):
    for x in value:
        if isinstance(x, list):
            yield from _flatten(x)
        else:
            yield x


def _values(comp, values, key, kind):
    # structural parameters first: the sizes of the arrays set after them depend on them
    values = dict(sorted(values.items(), key=lambda item: comp.info.variables.get(comp.variable(item[0])) is None
                         or comp.info.variables[comp.variable(item[0])].causality != "structuralParameter"))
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


def _connection(i, c, components, drivers, clock_links):
    key = f"connections[{i}]"
    a, y = _resolve(c["from"], f"{key}.from", components)
    b, u = _resolve(c["to"], f"{key}.to", components)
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


def _signal(i, s, components, drivers, base_dir):
    key = f"inputs[{i}]"
    comp, var = _resolve(s["to"], f"{key}.to", components)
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


def _event(i, e, components, start, step, steps, stop):
    key = f"events[{i}]"
    if not start <= e["time"] <= stop + 1e-9 * step:
        raise ScenarioError(f"{key}.time", f"{e['time']} is outside the run ({start:g} .. {stop:g})")
    comp, var = _resolve(e["set"], f"{key}.set", components)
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
        value = _typed(comp, element, e["value"], f"{key}.value")
        if var in comp.boundary:
            value = comp.to_fmu(var, value)  # events are in the contract's unit
        _check_bounds(comp, element, value, f"{key}.value")
        events.append(Event(key=key, tick=tick, component=comp.name, variable=element, value=value, kind=kind))
    return events


# --- order, outputs, metrics ----------------------------------------------------------------------------------

def _algorithm(run):
    """The algorithm class run.algorithm names (cosim.algorithms.ALGORITHMS)."""
    name = run.get("algorithm", DEFAULT_ALGORITHM)
    if name not in ALGORITHMS:   # the schema refuses it first; a plan built from unchecked data lands here
        raise ScenarioError("run.algorithm", f"{name!r} is not one of {', '.join(ALGORITHMS)}")
    return ALGORITHMS[name]


def _order(components, links, algorithm, iterate=False, given=None):
    """(slave order, warnings); a direct-feedthrough loop is an error for an algorithm in which slaves use the
    outputs of those before them in the step (gauss_seidel), unless it is iterated; algorithm: its class.
    given: run.order, the scenario's order of the co-simulation components (checked and used as it is).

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
        if not algorithm.reads_previous_point and not iterate:
            raise ScenarioError("connections", f"{message}; declare output dependencies in the FMUs "
                                               f"(missing ones mean 'depends on all inputs'), state them with "
                                               f"components.<name>.feedthrough, solve the loop at every step "
                                               f"with run.iterate_loops, or use run.algorithm: jacobi")
        if algorithm.reads_previous_point and not iterate:
            warnings.append(message + " (jacobi delays every connection by one step)")
    if given is not None:
        return _given_order(given, names, me), warnings
    if algorithm.reads_previous_point:
        return names, warnings
    return graph.gauss_seidel_order(names, edges, feedthrough), warnings


def _given_order(given, names, me):
    """run.order: every co-simulation component once (the Model Exchange partition steps where it would)."""
    for i, name in enumerate(given):
        if name in me:
            raise ScenarioError(f"run.order[{i}]", f"'{name}' runs through Model Exchange: the partition is ordered "
                                                   f"by the master; list the co-simulation components only")
        if name not in names:
            raise ScenarioError(f"run.order[{i}]", f"unknown component '{name}'" + close_names(name, names))
    missing = [n for n in names if n not in given and n != PARTITION]
    if missing:
        raise ScenarioError("run.order", f"lists {len(given)} components but not {', '.join(missing)}: give every "
                                         f"co-simulation component once")
    order = list(given)
    if PARTITION in names:
        order.insert(names.index(PARTITION), PARTITION)
    return order


SAMPLING = ("start_of_step", "end_of_step")   # the items of an implementation's sampling parameter


def _sampling(components, links, order, algorithm, specs, base_dir):
    """Set the sampling parameter of a component (one with the items of SAMPLING): the scenario's
    components.X.sampling_parameter, else the one the block registry names for its implementation. end_of_step
    when the component is stepped after every component that drives the inputs it samples, those no output
    depends on directly (Gauss-Seidel, not marked sampled), so they are the values at the end of the step;
    start_of_step otherwise (Jacobi, exchange: sampled, or such a source stepped after it). A value the scenario
    gives wins. Returns {component: the parameter it set}."""
    project = registries.registry(base_dir)
    position = {name: i for i, name in enumerate(order)}
    chosen = {}
    for comp in components.values():
        implementation = project.implementations.get(comp.block) if comp.block and project else None
        var = comp.sampling_parameter or (implementation.sampling_parameter if implementation else None)
        if comp.sampling_parameter:
            key = f"components.{comp.name}.sampling_parameter"
            var = _variable(comp, var, key)
            items = comp.info.enumeration_items(var) if comp.info.variables[var].causality == "parameter" else {}
            if not set(SAMPLING) <= set(items or {}):
                raise ScenarioError(key, f"'{comp.sampling_parameter}' is not an Enumeration parameter with the "
                                         f"items {' and '.join(SAMPLING)} in {comp.path.name}")
        if not var or var not in comp.info.variables or comp.interface != "co_simulation":
            continue
        items = comp.info.enumeration_items(var)
        if not set(SAMPLING) <= set(items) or var in specs[comp.name].get("parameters", {}):
            continue
        feeding = set().union(*comp.feedthrough.values()) if comp.feedthrough else set()
        sources = {l.source[0] for l in links if l.source and l.to[0] == comp.name and l.to[1] not in feeding}
        slave = {n: (PARTITION if c.interface == "model_exchange" else n) for n, c in components.items()}
        after = not algorithm.reads_previous_point and comp.exchange != "sampled" and bool(sources) and all(
            position[slave[s]] < position[comp.name] for s in sources)
        comp.parameters[var] = items[SAMPLING[1] if after else SAMPLING[0]]
        chosen[comp.name] = var
    return chosen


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
    tolerances = [float(components[n].info.model_description.defaultExperiment.tolerance) for n in me
                  if components[n].info.model_description.defaultExperiment is not None
                  and components[n].info.model_description.defaultExperiment.tolerance is not None]
    rtol = chosen.get("rtol", min(tolerances) if tolerances else 1e-6)   # the FMUs' DefaultExperiment tolerance
    settings = {"solver": chosen.get("method", "cvode"), "rtol": float(rtol),
                "atol": float(chosen["atol"]) if "atol" in chosen else None,   # None: rtol x each state's nominal
                "loop_iterations": int(chosen.get("loop_iterations", 50)), "max_step": chosen.get("max_step"),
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
            if fmi_values.family(comp.kind(var)) not in RECORDABLE:
                raise ScenarioError(f"run.outputs[{i}]", f"{comp.info.variables[var].type} variables cannot be recorded")
            columns += [(f"{comp.name}.{comp.display(e)}", comp.name, e) for e in comp.elements(var)]
    else:
        driven = {l.to for l in links}
        for comp in components.values():
            for v in comp.info.model_description.modelVariables:
                if getattr(v, "alias", None) is not None:   # an FMI 3 alias: its variable has the column
                    continue
                for e in comp.elements(v.name):         # an array: one column per element
                    wanted = v.causality == "output" or (comp.name, e) in driven
                    if wanted and fmi_values.family(comp.kind(e)) in RECORDABLE:
                        columns.append((f"{comp.name}.{comp.display(e)}", comp.name, e))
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
                if comp.is_array(var):
                    raise ScenarioError(f"{key}.{field_name}", f"'{m[field_name]}' is an array: a metric takes one "
                                                               f"element, like {comp.elements(var)[0]}")
                if fmi_values.family(comp.kind(var)) not in SIGNAL_TARGETS:
                    raise ScenarioError(f"{key}.{field_name}", f"metrics take numbers; '{m[field_name]}' is "
                                                               f"{comp.info.variables[var].type}")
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
