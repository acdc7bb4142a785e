"""Resolving a Scenario against its FMUs and running every check before a run.

build_plan(scenario) reads the model descriptions, applies the design hook, resolves port maps and variable
names, converts parameter values to their FMI types, works out unit conversions, drivers of each input, events,
the recorded columns and the Gauss-Seidel order. Every problem raises ScenarioError naming the scenario key.
"""
import math
from dataclasses import dataclass, field

from . import interpolation, iteration, rates, step_control
from .algorithms import ALGORITHMS
from .errors import ScenarioError
from .components import RECORDABLE, check_instances, check_isolated, resolve_component, resolve_name, set_value, set_values
from .design import apply_design, design_entries
from .ordering import algorithm_of, model_exchange_partition, sampling_forms, step_order
from .wiring import SIGNAL_TARGETS, check_contract, resolve_connection, resolve_event, resolve_signal
from .observers import record_rows
from . import values as fmi_values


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
    manipulators: list = field(default_factory=list)   # a user's cosim.manipulators.Manipulator instances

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
    components = {name: resolve_component(name, spec, scenario.base_dir, notes)
                  for name, spec in data["components"].items()}
    check_instances(components)
    designed = apply_design(design_entries(data, components, scenario.base_dir), components, scenario.base_dir, notes)
    for (comp, var), (key, value) in designed.items():  # first: explicit parameters below win over the hook
        set_value(components[comp], var, value, key, "parameters")
    for name, spec in data["components"].items():
        set_values(components[name], spec.get("parameters", {}), f"components.{name}.parameters", "parameters")
        set_values(components[name], spec.get("start", {}), f"components.{name}.start", "start")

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
        links.extend(resolve_connection(i, c, components, drivers, clock_links))
    for i, s in enumerate(data.get("inputs", [])):
        links.extend(resolve_signal(i, s, components, drivers, scenario.base_dir))
    for comp in components.values():
        check_contract(comp, drivers, links, components)
    events = [ev for i, e in enumerate(data.get("events", []))
              for ev in resolve_event(i, e, components, start, step, steps, stop_time)]
    for e in events:
        if e.kind == "parameter" and components[e.component].interface == "model_exchange":
            raise ScenarioError(f"{e.key}.set", f"'{e.component}' runs through Model Exchange: events on its "
                                                f"parameters are not supported, only on its inputs")
    events.sort(key=lambda e: e.tick)
    from .clocks import plan_clocks
    clocks = plan_clocks(components, data["components"], clock_links, step)
    _check_clocked(clocks, components, run, last_step, step)

    algorithm = algorithm_of(run)
    # a direct-feedthrough loop is iterated with run.iterate_loops, and under order 3, which iterates every loop
    iterated = "iterate_loops" in run or run.get("input_derivatives") == interpolation.HERMITE
    order, warnings = step_order(components, links, algorithm, iterate=iterated, given=run.get("order"))
    schedule = rates.schedule(components, links, order, algorithm, periods)
    rates.check(schedule, run, steps, step, last_step, clocks,
                [n for n, c in components.items() if c.interface == "model_exchange"])
    sampling = sampling_forms(components, links, order, algorithm, data["components"], scenario.base_dir)
    me_order, model_exchange = model_exchange_partition(components, links, data["components"])
    warnings = notes + warnings
    outputs = _outputs(run.get("outputs"), components, links)
    metrics = _metrics(data.get("metrics", []), components, outputs)
    check_isolated(components, links, outputs)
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

def _outputs(requested, components, links):
    """[(column, component, FMU variable)] to record."""
    columns = []
    if requested is not None:
        for i, text in enumerate(requested):
            comp, var = resolve_name(text, f"run.outputs[{i}]", components)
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
                comp, var = resolve_name(m[field_name], f"{key}.{field_name}", components)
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
