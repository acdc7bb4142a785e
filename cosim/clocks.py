"""FMI 3 clocks: which input clock ticks when (the plan), and the scheduler that ticks them (the master).

A component with clocks runs its model partitions at its input clocks' ticks, on the communication grid:
- interface: scheduled_execution: the master activates each partition, fmi3ActivateModelPartition(clock, t),
  in the order of the clocks' priority (smaller first); its output clocks are read after each activation;
- interface: co_simulation (the FMU declares hasEventMode; instantiated with eventModeUsed) or model_exchange:
  at a tick the master enters event mode, sets the clocked inputs and fmi3SetClock, updates the discrete states
  until no update is needed, reads the clocked outputs and the output clocks, and returns to step mode /
  continuous time (Model Exchange: through the partition, cosim.model_exchange).

The tick phase of communication point t_n comes before its row is recorded and before any FMU steps from t_n:
the clocked inputs take the values the others have at t_n (input signals at t_n), the clocked outputs are held
from their last activation, and row t_n shows them after the activations at t_n.

When an input clock ticks: intervalVariability constant (intervalDecimal, or intervalCounter / resolution),
fixed (the scenario's components.X.clocks.<clock>.interval, set with fmi3SetIntervalDecimal in initialization
mode; else the model description's; else the FMU's, fmi3GetIntervalDecimal after initialization), tunable and
changing (the FMU's, read again after each of its events), countdown (the FMU's fmi3GetIntervalDecimal after
each of its events: one tick after that interval), triggered (when a connected output clock ticks, at once).
Every interval and shift must be a whole number of run.step (what the plan knows is checked before the run).
A clock column in results.csv counts the clock's ticks so far.
"""
from ctypes import byref, c_bool, c_double, c_int, c_uint
from dataclasses import dataclass, field


from .errors import Failure, ScenarioError, Status
from .instance import TERMINATED
from .rates import is_multiple

PERIODIC = ("constant", "fixed", "tunable", "changing")
FROM_FMU = ("tunable", "changing")          # intervals the FMU gives, again after each of its events
CHANGED = 2                                 # fmi3IntervalChanged


@dataclass(eq=False)
class Clock:
    """One clock variable of one component."""
    component: str
    name: str
    vr: int
    causality: str                          # input or output
    variability: str                        # intervalVariability
    priority: int = 0
    interval: float = None                  # s; None: the FMU gives it (fixed without one, tunable, changing)
    shift: float = 0.0
    set_interval: bool = False              # the scenario sets this fixed clock (fmi3SetIntervalDecimal)
    triggers: list = field(default_factory=list)   # an output clock: the (component, clock) it ticks


def clock_of(comp, var):
    """The name of the clock a clocked variable belongs to, or None. More than one clock is refused."""
    v = comp.info.variables[var]
    clocks = v.clocks or []
    if len(clocks) > 1:
        raise ScenarioError(f"components.{comp.name}", f"variable '{var}' of {comp.path.name} belongs to "
                                                      f"{len(clocks)} clocks; one clock per variable is supported")
    return clocks[0].name if clocks else None


def _number(text, default=None):
    return float(text) if text not in (None, "") else default


def plan_clocks(components, specs, clock_links, step):
    """{(component, clock): Clock} of every clocked component, checked against the step grid; ScenarioError names
    the key. specs: the components' scenario entries (their `clocks:`); clock_links: [(key, (component, output
    clock), (component, input clock))] from the connections."""
    clocks = {}
    for name, comp in components.items():
        key = f"components.{name}"
        variables = [v for v in comp.info.model_description.modelVariables if v.type == "Clock"]
        given = specs[name].get("clocks", {})
        if not variables:
            if given:
                raise ScenarioError(f"{key}.clocks", f"{comp.path.name} has no clocks")
            continue
        if comp.interface == "co_simulation" and not comp.info.model_description.coSimulation.hasEventMode:
            raise ScenarioError(key, f"{comp.path.name} has clocks, but its CoSimulation does not declare hasEventMode "
                                     f"(clocks tick in event mode); run it as interface: scheduled_execution or "
                                     f"model_exchange if it offers them")
        for v in variables:
            if v.dimensions:
                raise ScenarioError(key, f"clock '{v.name}' of {comp.path.name} is an array of clocks; arrays of "
                                         f"clocks are not supported")
            a = comp.info.clock(v.name)
            variability = a.get("intervalVariability") or v.intervalVariability or "triggered"
            c = Clock(component=name, name=v.name, vr=v.valueReference, causality=v.causality, variability=variability,
                      priority=int(a.get("priority") or 0))
            if v.causality == "input" and variability in ("constant", "fixed"):
                c.interval = _number(a.get("intervalDecimal"))
                if c.interval is None and a.get("intervalCounter") and a.get("resolution"):
                    c.interval = int(a["intervalCounter"]) / int(a["resolution"])
                c.shift = _number(a.get("shiftDecimal"), 0.0)
                if a.get("shiftCounter") and a.get("resolution"):
                    c.shift = int(a["shiftCounter"]) / int(a["resolution"])
            clocks[(name, v.name)] = c
        for clock_name, setting in given.items():
            where = f"{key}.clocks.{clock_name}"
            c = clocks.get((name, clock_name))
            if c is None:
                raise ScenarioError(where, f"{comp.path.name} has no clock '{clock_name}' (clocks: "
                                           f"{', '.join(n for (cn, n) in clocks if cn == name)})")
            if c.causality != "input" or c.variability != "fixed":
                raise ScenarioError(where, f"only the interval of a fixed input clock can be set; '{clock_name}' is an "
                                           f"{c.causality} clock with intervalVariability {c.variability}")
            if "interval" in setting:
                c.interval, c.set_interval = float(setting["interval"]), True
            if "shift" in setting:
                c.shift = float(setting["shift"])
    for key, (a, y), (b, u) in clock_links:
        out, into = clocks.get((a, y)), clocks.get((b, u))
        if out is None or into is None or out.causality != "output" or into.causality != "input":
            raise ScenarioError(key, "a clock connection goes from an output clock to an input clock")
        if into.variability != "triggered":
            raise ScenarioError(f"{key}.to", f"'{b}.{u}' has intervalVariability {into.variability}: only a triggered "
                                            f"input clock ticks when another clock does")
        out.triggers.append((b, u))
    for c in clocks.values():
        _check_grid(c, step)
    return clocks


def _check_grid(c, step):
    where = f"components.{c.component}.clocks.{c.name}"
    for what, value in (("interval", c.interval), ("shift", c.shift)):
        if value is None or (what == "shift" and value == 0.0):
            continue
        if value < 0 or (what == "interval" and value <= 0):
            raise ScenarioError(where, f"{what} {value:g} s: must be > 0" if what == "interval" else
                                f"shift {value:g} s: must be >= 0")
        if not is_multiple(value, step):
            raise ScenarioError(where, f"the clock's {what} is {value:g} s, not a whole number of run.step "
                                       f"({step:g} s): clocks tick on communication points")


def ticks(value, step):
    return int(round(value / step))


# --- the scheduler --------------------------------------------------------------------------------------------

class Unit:
    """One clocked instance: its input clocks by priority, its output clocks, and how it runs a tick."""

    def __init__(self, inst, clocks, layout, kind):
        self.inst, self.name, self.kind, self.layout = inst, inst.name, kind, layout
        self.inputs = sorted((c for c in clocks if c.causality == "input"), key=lambda c: (c.priority, c.vr))
        self.outputs = [c for c in clocks if c.causality == "output"]
        self.in_event_mode = kind == "co_simulation"   # an FMU instantiated with eventModeUsed: after initialization
        self.asked = [c for c in self.inputs if c.variability in FROM_FMU + ("countdown",)
                      or c.variability == "fixed" and c.interval is None]
        h = inst.handle
        self.raw = {n: inst.raw(n) for n in ("fmi3GetClock", "fmi3GetIntervalDecimal")}
        if self.outputs:
            self.out_vr = (c_uint * len(self.outputs))(*[c.vr for c in self.outputs])
            self.out_values = (c_bool * len(self.outputs))()
        self.handle = h

    def set_inputs(self, clock, t):
        setter = self.layout.clocked_setters.get((self.name, clock.name))
        if setter is not None:
            self.inst.check(self.layout.names[(self.name, "set")], setter(t), t)

    def get_outputs(self, clock, t):
        getter = self.layout.clocked_getters.get((self.name, clock.name))
        if getter is not None:
            self.inst.check(self.layout.names[(self.name, "get")], getter(t), t)

    def fired(self, t):
        """The output clocks that ticked (fmi3GetClock), as Clock objects."""
        if not self.outputs:
            return []
        self.inst.check("fmi3GetClock", self.raw["fmi3GetClock"](self.handle, self.out_vr, len(self.outputs),
                                                                 self.out_values), t)
        return [c for c, on in zip(self.outputs, self.out_values) if on]

    def intervals(self, t, clocks=None):
        """{Clock: interval} of the clocks whose interval the FMU reports as changed (fmi3GetIntervalDecimal)."""
        clocks = self.asked if clocks is None else clocks
        if not clocks:
            return {}
        n = len(clocks)
        vr, values, qualifiers = (c_uint * n)(*[c.vr for c in clocks]), (c_double * n)(), (c_int * n)()
        self.inst.check("fmi3GetIntervalDecimal", self.raw["fmi3GetIntervalDecimal"](self.handle, vr, n, values,
                                                                                     qualifiers), t)
        return {c: values[i] for i, c in enumerate(clocks) if qualifiers[i] == CHANGED}


class Scheduler:
    """Ticks the plan's input clocks at their communication points (see the module docstring)."""

    def __init__(self, plan, instances, layout, partition):
        self.plan, self.layout, self.partition = plan, layout, partition
        self.t0, self.h = plan.start, plan.step
        by_component = {}
        for c in plan.clocks.values():
            by_component.setdefault(c.component, []).append(c)
        self.units = {name: Unit(instances[name], clocks, layout, plan.components[name].interface)
                      for name, clocks in by_component.items()}
        self.order = [n for n in plan.components if n in self.units]
        self.due = {}            # (component, clock) -> next tick of a periodic or countdown clock
        self.period = {}         # (component, clock) -> interval in ticks
        self.every_step = any(u.kind == "co_simulation" for u in self.units.values())   # events after doStep
        self.count = {key: layout.clock_slot[key] for key in plan.clocks if key in layout.clock_slot}
        self.next = 0

    def start(self, t):
        """After initialization: the intervals the FMUs give, the first ticks."""
        for unit in self.units.values():
            given = unit.intervals(t, [c for c in unit.asked if c.variability != "countdown"])
            for c in unit.inputs:
                interval = given.get(c, c.interval)
                if c.variability in PERIODIC:
                    if interval is None:
                        raise Failure(None, f"{unit.name}.{c.name}", Status.ERROR, t,
                                      message=f"the FMU gave no interval for {c.variability} clock {c.name}")
                    self._periodic(c, interval, c.shift, 0, t)
        self.next = 0

    def _periodic(self, c, interval, shift, n, t):
        for what, value in (("interval", interval), ("shift", shift)):
            if not is_multiple(value, self.h) and not (what == "shift" and value == 0.0):
                raise Failure(None, f"{c.component}.{c.name}", Status.ERROR, t,
                              message=f"the clock's {what} is {value:g} s, not a whole number of run.step "
                                      f"({self.h:g} s): clocks tick on communication points")
        key = (c.component, c.name)
        self.period[key] = ticks(interval, self.h)
        first = ticks(shift, self.h)
        self.due[key] = first if n <= first else n + (-(n - first)) % self.period[key]

    def _upcoming(self, n):
        pending = [k for k in self.due.values() if k >= n]
        nxt = min(pending) if pending else -1
        if self.every_step:
            nxt = n if nxt < 0 else min(nxt, n)
        return nxt

    def tick(self, n, t):
        """Run the clock ticks due at tick n (time t); None, or the cosim.errors.Failure of a failure."""
        try:
            queue = [self.plan.clocks[key] for key, k in self.due.items() if k == n]
            for key in [key for key, k in self.due.items() if k == n]:
                c = self.plan.clocks[key]
                if c.variability == "countdown":
                    del self.due[key]
                else:
                    self.due[key] = n + self.period[key]
            pending = {name for name, u in self.units.items() if u.kind == "co_simulation"
                       and (u.in_event_mode or u.inst.event_pending)}
            while queue or pending:
                triggered = []
                for name in self.order:
                    mine = [c for c in queue if c.component == name]
                    unit = self.units[name]
                    if not mine and name not in pending:
                        continue
                    pending.discard(name)
                    outcome = self._activate(unit, mine, n, t)
                    if outcome == TERMINATED:
                        return Failure(name if unit.kind != "model_exchange" else "model_exchange",
                                       "fmi3UpdateDiscreteStates", TERMINATED, t)
                    triggered += outcome
                queue = [self.plan.clocks[target] for c in triggered for target in c.triggers]
            for unit in self.units.values():
                if unit.kind == "co_simulation" and unit.in_event_mode:
                    unit.inst.check("fmi3EnterStepMode", unit.inst.raw("fmi3EnterStepMode")(unit.handle), t)
                    unit.in_event_mode = False
                    unit.inst.event_pending = False
        except Failure as f:
            return f
        self.next = self._upcoming(n + 1)
        return None

    def _counted(self, c):
        slot = self.count.get((c.component, c.name))
        if slot is not None:
            self.layout.store[slot] += 1.0

    def _activate(self, unit, clocks, n, t):
        """Run `clocks` (due now) of one unit; the output clocks that ticked, or TERMINATED."""
        inst, layout = unit.inst, self.layout
        fired = []
        if unit.kind == "scheduled_execution":
            activate = inst.raw("fmi3ActivateModelPartition")
            for c in sorted(clocks, key=lambda c: (c.priority, c.vr)):
                unit.set_inputs(c, t)
                inst.check("fmi3ActivateModelPartition", activate(unit.handle, c.vr, t), t)
                self._counted(c)
                unit.get_outputs(c, t)
                fired += self._after_event(unit, n, t)
            return fired
        vrs = (c_uint * max(len(clocks), 1))(*[c.vr for c in clocks])
        on = (c_bool * max(len(clocks), 1))(*([True] * len(clocks)))

        def prepare():   # the clocks first: a clocked input may be set only while its clock is active
            if clocks:
                inst.check("fmi3SetClock", inst.raw("fmi3SetClock")(unit.handle, vrs, len(clocks), on), t)
            for c in clocks:
                unit.set_inputs(c, t)

        def finish():
            for c in clocks:
                self._counted(c)
                unit.get_outputs(c, t)
            fired.extend(self._after_event(unit, n, t))

        if unit.kind == "model_exchange":
            if self.partition.clocked_event(t, prepare, finish):
                self.partition.terminated_at = t
                return TERMINATED
            return fired
        if not unit.in_event_mode:
            inst.check("fmi3EnterEventMode", inst.raw("fmi3EnterEventMode")(unit.handle), t)
            unit.in_event_mode = True
        prepare()
        update = inst.raw("fmi3UpdateDiscreteStates")
        flags, next_time = [c_bool() for _ in range(5)], c_double()
        for _ in range(100):
            inst.check("fmi3UpdateDiscreteStates", update(unit.handle, *map(byref, flags), byref(next_time)), t)
            if flags[1].value:
                inst.terminated_at = t
                return TERMINATED
            if not flags[0].value:
                break
        inst.check(layout.names[(unit.name, "get")], layout.record_getters[unit.name](t), t)
        finish()
        return fired

    def _after_event(self, unit, n, t):
        """After an activation or event of `unit`: its output clocks that ticked (counted), new intervals."""
        fired = unit.fired(t)
        for c in fired:
            self._counted(c)
        for c, interval in unit.intervals(t).items():
            if c.variability == "countdown":
                if not is_multiple(interval, self.h):
                    raise Failure(None, f"{c.component}.{c.name}", Status.ERROR, t,
                                  message=f"the countdown clock's interval is {interval:g} s, not a whole number of "
                                          f"run.step ({self.h:g} s): clocks tick on communication points")
                self.due[(c.component, c.name)] = n + ticks(interval, self.h)
            else:
                self._periodic(c, interval, 0.0, n, t)   # a new interval from this tick on
                self.due[(c.component, c.name)] = n + self.period[(c.component, c.name)]
        return fired


def make_scheduler(plan, instances, layout, partition):
    """The plan's clock scheduler, started, or None without clocks."""
    if not plan.clocks:
        return None
    scheduler = Scheduler(plan, instances, layout, partition)
    scheduler.start(plan.start)
    return scheduler
