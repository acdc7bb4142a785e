"""Multi-rate co-simulation: each component's communication step, the base tick, and the per-tick schedule.

A component steps at its own rate (`components.X.step`, a whole multiple or divisor of run.step, or the step its
FMU declares it cannot change). Time runs on integer ticks of the base tick, run.step divided by the least common
multiple of the divisors; a component of period p (ticks) steps over [t_a, t_a+p] for every a that is a multiple
of p. A sampled component (`components.X.exchange: sampled`) is exchanged as under Jacobi inside a Gauss-Seidel
system.

The schedule says what happens in tick n (n mod the hyperperiod, the least common multiple of the periods), in
three phases:
- before anyone steps: the sets of inputs that are read at the start of a step (Jacobi and sampled components:
  all their inputs; a Gauss-Seidel component that steps late, below: the inputs it does not take from a
  component earlier in the order);
- in the algorithm's order: each component's remaining set, its doStep and, unless deferred, its get;
- after everyone stepped: the deferred gets (Jacobi and sampled components), so that their outputs reach the
  others from the end of their step, as the values at that communication point.
Under Gauss-Seidel a component of period p > 1 that takes inputs from components earlier in the order steps late:
in the last tick of its interval, after those have reached its end, so it reads them at the end of its step as a
single-rate Gauss-Seidel step would; its other inputs (signals, components after it) were set at the start. A
component that takes nothing from earlier ones steps at the start of its interval, and the components after it
see its new outputs at once. With every period 1 and no sampled component there is no schedule: the plain
algorithms run, unchanged.
"""
import math
from dataclasses import dataclass, field

from .errors import ScenarioError

SET, STEP, GET = "set", "step", "get"
MAX_HYPERPERIOD = 100_000   # ticks in one repetition of the schedule


def is_multiple(value, step):
    """True if value is a positive integer multiple of step within floating-point tolerance."""
    k = value / step
    n = round(k)
    return n >= 1 and abs(k - n) <= 1e-9 * max(1.0, n)


def _ratio(value, step):
    """('multiple', m) or ('divisor', d) when value = m step or step / d, else None."""
    if is_multiple(value, step):
        return "multiple", round(value / step)
    if is_multiple(step, value):
        return "divisor", round(step / value)
    return None


def declared_step(info, interface="co_simulation"):
    """(step in s, how it may be used, why) of what an FMU (cosim.fmu.FmuInfo) declares about its communication
    step, or None. 'exact': it cannot change its step (canHandleVariableCommunicationStepSize false) and names one
    (its DefaultExperiment stepSize); 'multiple': FMI 3 fixedInternalStepSize, communication steps must be whole
    multiples of it."""
    md = info.model_description
    cs = md.coSimulation
    if interface != "co_simulation" or cs is None:
        return None
    fixed = getattr(cs, "fixedInternalStepSize", None)
    if fixed is not None and float(fixed) > 0:
        return float(fixed), "multiple", f"FMI 3 fixedInternalStepSize {float(fixed):g} s"
    de = md.defaultExperiment
    if not cs.canHandleVariableCommunicationStepSize and de is not None and de.stepSize is not None:
        return float(de.stepSize), "exact", (f"canHandleVariableCommunicationStepSize false, DefaultExperiment "
                                             f"stepSize {float(de.stepSize):g} s")
    return None


def resolve(components, specs, run_step):
    """(base tick in s, {component: period in ticks}) for the components' steps; sets comp.step (s) of every
    component that has its own. ScenarioError names a step that is neither a whole multiple nor a whole divisor
    of run.step, and a step that breaks what the FMU declares."""
    ratios = {}
    for name, comp in components.items():
        key = f"components.{name}.step"
        given = specs[name].get("step")
        declared = declared_step(comp.info, comp.interface)
        if given is not None and comp.interface != "co_simulation":
            raise ScenarioError(key, f"applies to co-simulation components; '{name}' runs through {comp.interface}")
        if given is None and declared is None:
            continue
        where = f"{given:g} s" if given is not None else None
        if declared is not None:
            fixed, use, why = declared

            def fits(value):
                ratio = _ratio(value, fixed)
                return ratio is not None and ratio[0] == "multiple" and (use == "multiple" or ratio[1] == 1)
            if given is None:   # the FMU's own step; with a fixed internal step, run.step when it is a multiple
                given = run_step if use == "multiple" and fits(run_step) else fixed
                key = f"components.{name}"
                where = f"{comp.path.name} declares {why}: its step {given:g} s"
            elif not fits(given):
                need = "whole multiples of it" if use == "multiple" else "that step"
                raise ScenarioError(key, f"{given:g} s, but {comp.path.name} declares {why}: it takes {need} only")
        ratio = _ratio(given, run_step)
        if ratio is None:
            raise ScenarioError(key, f"{where} is neither a whole multiple nor a whole divisor of run.step "
                                     f"({run_step:g} s)")
        comp.step = float(given)
        ratios[name] = ratio
    divisors = [d for kind, d in ratios.values() if kind == "divisor"]
    lcm = math.lcm(*divisors) if divisors else 1
    tick = run_step / lcm if lcm > 1 else run_step
    periods = {}
    for name in components:
        kind, k = ratios.get(name, ("multiple", 1))
        periods[name] = k * lcm if kind == "multiple" else lcm // k
    return tick, periods


def capability(info):
    """What an FMU declares about its communication step, in one line."""
    md = info.model_description
    cs = md.coSimulation
    if cs is None:
        return "no Co-Simulation interface: the master integrates it (Model Exchange)"
    can = bool(cs.canHandleVariableCommunicationStepSize)
    parts = [f"{'can' if can else 'cannot'} change its communication step (canHandleVariableCommunicationStepSize "
             f"{'true' if can else 'false'})"]
    fixed = getattr(cs, "fixedInternalStepSize", None)
    if fixed is not None:
        parts.append(f"FMI 3 fixedInternalStepSize {float(fixed):g} s (steps are whole multiples of it)")
    de = md.defaultExperiment
    parts.append(f"DefaultExperiment stepSize {float(de.stepSize):g} s" if de is not None and de.stepSize is not None
                 else "no DefaultExperiment stepSize")
    return ", ".join(parts)


def conflicts(info, step, what, name="<name>"):
    """Lines on how the step an FMU declares meets `step` (s), which is `what` ('the contract's step', 'this
    scenario's step'); [] when they agree."""
    lines = []
    declared = declared_step(info)
    md = info.model_description
    de = md.defaultExperiment
    if declared is not None:
        fixed, use, _ = declared
        ratio = _ratio(step, fixed)
        if use == "exact" and ratio != ("multiple", 1):
            lines.append(f"its fixed step {fixed:g} s is not {what} ({step:g} s): a scenario runs it at {fixed:g} s "
                         f"(multi-rate, components.{name}.step), which must be a whole multiple or divisor of "
                         f"run.step")
        elif use == "multiple" and (ratio is None or ratio[0] != "multiple"):
            lines.append(f"{what} ({step:g} s) is not a whole multiple of its fixedInternalStepSize {fixed:g} s: "
                         f"give components.{name}.step a multiple of it")
    elif de is not None and de.stepSize is not None and float(de.stepSize) < step * (1 - 1e-9):
        lines.append(f"its DefaultExperiment stepSize {float(de.stepSize):g} s is shorter than {what} ({step:g} s): "
                     f"if it needs steps of at most that, give components.{name}.step: {float(de.stepSize):g}")
    return lines


def sampled_suggestion(info, feedthrough, name="<name>"):
    """A line suggesting exchange: sampled for an FMU with a fixed step and no direct feedthrough, or None.
    feedthrough: {output: inputs it depends on directly}."""
    declared = declared_step(info)
    if declared is None or declared[1] != "exact" or any(feedthrough.values()):
        return None
    return (f"suggestion: its step is fixed and no output depends directly on an input, so it samples its inputs "
            f"once per step: if it reads them as the values at the start of its step (the standard reading), mark "
            f"it components.{name}.exchange: sampled in a Gauss-Seidel scenario")


@dataclass
class Schedule:
    """What each tick does, for hyperperiod ticks: ticks[r] is [(call, component, group, back)], call SET / STEP /
    GET, group 'all' / 'start' / 'end' for SET, back the ticks from n back to the start of the step for STEP.
    spans: {component: period in ticks}; groups: {component: {FMU input: 'start' or 'end'}} of the components
    whose inputs are set in two parts; late: the components that step in the last tick of their interval."""
    hyperperiod: int
    ticks: list
    spans: dict
    groups: dict = field(default_factory=dict)
    late: list = field(default_factory=list)
    sampled: list = field(default_factory=list)

    def describe(self, tick):
        """One line: each component's step and how it is exchanged."""
        parts = []
        for name, p in self.spans.items():
            how = " sampled" if name in self.sampled else (" late" if name in self.late else "")
            parts.append(f"{name} {p * tick:g} s{how}")
        return ", ".join(parts)


def schedule(components, links, order, algorithm, periods):
    """The Schedule of a multi-rate or sampled plan, or None when every period is 1 and nothing is sampled
    (Jacobi samples everything anyway); algorithm: its class (cosim.algorithms)."""
    sampled = [n for n in order if n in components and components[n].exchange == "sampled"
               and not algorithm.reads_previous_point]
    if all(periods.get(n, 1) == 1 for n in order) and not sampled:
        return None
    for name, comp in components.items():
        if comp.interface != "co_simulation":
            what = "multi-rate steps" if not sampled else f"components.{sampled[0]}.exchange: sampled"
            raise ScenarioError(f"components.{name}.interface", f"{comp.interface} does not combine with {what} "
                                                                f"(yet)")
    position = {n: i for i, n in enumerate(order)}
    groups, late = {}, []
    for name in order:
        if algorithm.reads_previous_point or name in sampled or periods[name] == 1:
            continue
        inputs = {l.to[1]: l for l in links if l.to[0] == name}
        earlier = {u for u, l in inputs.items() if l.source and position[l.source[0]] < position[name]}
        if not earlier:
            continue
        late.append(name)
        other = {u for u in inputs if u not in earlier}
        if other:   # the inputs read at the start of the step; constant (event) inputs go with them
            groups[name] = {u: ("end" if u in earlier else "start") for u in inputs}
    hyper = math.lcm(*(periods[n] for n in order))
    if hyper > MAX_HYPERPERIOD:
        shown = ", ".join(f"{n} {periods[n]}" for n in order)
        raise ScenarioError("components", f"the components' steps repeat only every {hyper} ticks (periods in ticks: "
                                          f"{shown}), more than the limit {MAX_HYPERPERIOD}: choose steps with a "
                                          f"smaller common multiple")
    ticks = []
    for r in range(hyper):
        before, sweep, after = [], [], []
        for name in order:
            p = periods[name]
            starts, ends = r % p == 0, (r + 1) % p == 0
            if algorithm.reads_previous_point or name in sampled:
                if starts:
                    before.append((SET, name, "all", 0))
                    sweep.append((STEP, name, None, 0))
                if ends:
                    after.append((GET, name, None, 0))
            elif name in late:
                if starts and name in groups:
                    before.append((SET, name, "start", 0))
                if ends:
                    sweep += [(SET, name, "end" if name in groups else "all", 0), (STEP, name, None, p - 1),
                              (GET, name, None, 0)]
            elif starts:
                sweep += [(SET, name, "all", 0), (STEP, name, None, 0), (GET, name, None, 0)]
        ticks.append(before + sweep + after)
    return Schedule(hyperperiod=hyper, ticks=ticks, spans={n: periods[n] for n in order}, groups=groups, late=late,
                    sampled=sampled)


def check(schedule, run, steps, tick, last_step, clocks, model_exchange=()):
    """Refuse what a multi-rate or sampled plan does not run, in one line each. model_exchange: the names of
    the components that run through Model Exchange."""
    if schedule is None:
        return
    what = "multi-rate steps" if any(p != 1 for p in schedule.spans.values()) else \
        f"components.{schedule.sampled[0]}.exchange: sampled"
    for option in ("step_control", "iterate_loops"):
        if run.get(option) is not None:
            raise ScenarioError(f"run.{option}", f"does not combine with {what} (yet)")
    if run.get("input_derivatives"):
        raise ScenarioError("run.input_derivatives", f"does not combine with {what} (yet): the inputs are held")
    if clocks:
        raise ScenarioError("components", f"FMI 3 clocks do not combine with {what} (yet)")
    if model_exchange:
        raise ScenarioError(f"components.{model_exchange[0]}.interface",
                            f"model_exchange does not combine with {what} (yet)")
    if last_step != tick:
        raise ScenarioError("run.stop", f"is not a whole number of steps after run.start; {what} need whole steps")
    for name, p in schedule.spans.items():
        if steps % p:
            raise ScenarioError("run.stop", f"the run is {steps * tick:g} s long, not a whole number of "
                                            f"components.{name}'s step ({p * tick:g} s)")
