"""Manipulators: what changes inputs and parameters during a run (timed events, input signals)."""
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
