"""Manipulators: what changes inputs and parameters during a run: the plan's timed events and input signals, and a
user's Manipulator (registered on the plan, called before each step)."""
import numpy as np

from .errors import Failure

SIGNAL_CHUNK = 4096       # input signals are evaluated for this many ticks at a time


def fill_signals(layout, plan, first, chunk):
    """Evaluate every input signal for ticks first .. first + len(chunk) - 1 into chunk (rows = ticks)."""
    count = min(chunk.shape[0], plan.steps + 1 - first)
    t = plan.start + np.arange(first, first + count) * plan.step
    if first + count - 1 == plan.steps:
        t[-1] = plan.stop_time   # the last tick: run.stop, also when it is off the step grid
    for j, l in enumerate(layout.signals):
        chunk[:count, j] = l.signal(t)


def signals_into_store(layout, plan, n):
    """Write every input signal's value at tick n into its store slot (one tick, not a chunk)."""
    tick = np.zeros((1, len(layout.signals)))
    fill_signals(layout, plan, n, tick)
    layout.store[layout.signal_first:layout.signal_first + len(layout.signals)] = tick[0]


class Signals:
    """Writes every input signal's value at tick n into its store slot; evaluated SIGNAL_CHUNK ticks at a time.

    at(n) is a closure over local state: it runs once per step.
    """

    def __init__(self, plan, layout):
        count = len(layout.signals)
        view = layout.store[layout.signal_first:layout.signal_first + count]
        chunk = np.zeros((SIGNAL_CHUNK, count))
        first, end = 0, 0        # first and end tick of the evaluated chunk
        copyto = np.copyto

        def at(n):
            nonlocal first, end
            if n >= end:
                first, end = n, n + SIGNAL_CHUNK
                fill_signals(layout, plan, n, chunk)
            copyto(view, chunk[n - first])
        self.at = at


class TimedEvents:
    """Applies the plan's events in tick order: tunable parameters through the FMU, inputs through the store."""

    def __init__(self, plan, instances, layout):
        self.events, self.instances, self.layout, self.plan = plan.events, instances, layout, plan
        self.index = 0
        self.next = self.events[0].tick if self.events else -1   # the loop compares n with this

    def apply(self, n):
        """Apply every event due at tick n; None or the cosim.errors.Failure of a failed set."""
        while n == self.next:
            e = self.events[self.index]
            if e.kind == "parameter":
                try:
                    self.instances[e.component].set_values({e.variable: e.value}, self.plan.start + n * self.plan.step)
                except Failure as f:
                    return f
            else:
                self.layout.override_input(e.component, e.variable, e.value)
            self.index += 1
            self.next = self.events[self.index].tick if self.index < len(self.events) else -1
        return None


class Manipulator:
    """The base of a user's manipulator: what changes inputs during a run. Subclass it, list the inputs it may set
    in `inputs` ("component.variable"), override the hooks you need, and add an instance to the plan's
    manipulators before the run (plan.manipulators.append(m); cosim.run(..., manipulators=[m]) does it for you).

    The loop calls, in this order:
      started(inputs, plan): once, after initialization and before the first step; inputs is an Inputs;
      before_step(n, t): at every tick n the run steps from (t its time), after the tick's timed events and input
        signals and before its row is recorded (under run.step_control, before every accepted step);
      ended(n): once, when the loop ends, n the ticks done.
    A value set holds from then on, as an input event's does, in the FMU's unit and type. Each declared input is
    checked before the run: an input of a Co-Simulation component (a Model Exchange partition does not see a jump
    set between its steps: use an input event there). A plan with manipulators runs in the Python loop. An
    exception raised in a hook ends the run with it, like any bug in the caller's code.
    """
    inputs = ()

    def started(self, inputs, plan):
        pass

    def before_step(self, n, t):
        pass

    def ended(self, n):
        pass


class Inputs:
    """What a manipulator sets during a run: set(component, variable, value) overrides one of its declared inputs
    from now on; value(component, variable) reads the store as cosim.observers.Values does."""

    def __init__(self, layout, allowed, values):
        self._layout, self._allowed, self.value = layout, set(allowed), values.value

    def set(self, component, variable, value):
        if (component, variable) not in self._allowed:
            raise KeyError(f"{component}.{variable} is not among the manipulator's declared inputs "
                           f"({', '.join(f'{c}.{v}' for c, v in sorted(self._allowed)) or 'none'})")
        if isinstance(value, float) and not np.isfinite(value):
            raise ValueError(f"{component}.{variable}: {value} is not a finite number")
        self._layout.override_input(component, variable, value)


def manipulated(plan):
    """The (component, variable) of every input the plan's manipulators declare, checked; raises
    cosim.errors.ScenarioError naming the manipulator and the input that is not one it may set."""
    from .errors import ScenarioError
    found = []
    for i, m in enumerate(plan.manipulators):
        key = f"manipulators[{i}] ({type(m).__name__}).inputs"
        for target in m.inputs:
            component, _, variable = str(target).partition(".")
            comp = plan.components.get(component)
            if comp is None:
                raise ScenarioError(key, f"{target!r}: no component {component!r} (components: "
                                         f"{', '.join(plan.components)})")
            v = comp.info.variables.get(variable)
            if v is None or v.causality != "input":
                what = "no such variable" if v is None else f"its causality is {v.causality}, not input"
                raise ScenarioError(key, f"{target!r}: {what}")
            if component in plan.me_order:
                raise ScenarioError(key, f"{target!r}: {component} is a Model Exchange component; its partition "
                                         f"does not see a jump set between steps (use an input event)")
            found.append((component, variable))
    return found


def before_step(plan):
    """One callable(n, t) calling the plan's manipulators' before_step, or None when there are none."""
    hooks = [m.before_step for m in plan.manipulators]
    if not hooks:
        return None

    def before(n, t):
        for hook in hooks:
            hook(n, t)
    return before
