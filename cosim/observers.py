"""Observers: what watches a run without changing it (the recorder, the abort check, progress, metrics), and the
hook for a user's own: Observer, added to Plan.observers."""
import sys
from dataclasses import dataclass

import numpy as np

from .metrics import compute_metrics

FINITE = sys.float_info.max  # the bound without run.abort_above: a recorded nan or inf fails the run


def record_rows(steps, every):
    """Rows recorded for `steps` steps recorded every `every` steps (the last step always)."""
    return steps // every + 1 + (1 if steps % every else 0)


class Recorder:
    """Records column j = store[src] * scale + offset (column 0 is time) at ticks 0, every, 2 every, ..., steps."""

    def __init__(self, plan, layout):
        store, src, scale, offset = layout.store, layout.rec_src, layout.rec_scale, layout.rec_offset
        tmp = np.zeros(len(src))
        # one row more than the schedule: the row at the time an FMU ends the simulation (record_at)
        self.rows = rows = np.zeros((record_rows(plan.steps, plan.every) + 1, len(src)))
        self.row = 0
        steps, every = plan.steps, plan.every
        take, multiply, add = np.take, np.multiply, np.add

        # columns held in the wide or object store (cosim.exchange): their exact values, one list per column
        self.typed = {j: [] for j, _, _ in layout.typed_columns}
        typed = [(self.typed[j], where, slot) for j, where, slot in layout.typed_columns]
        wide_value, objects = layout.wide_value, layout.objects

        def record(n, t):
            """Record tick n at time t; returns the next tick to record (-1 after the last)."""
            store[0] = t
            take(store, src, out=tmp, mode="clip")
            multiply(tmp, scale, out=tmp)
            add(tmp, offset, out=rows[self.row])
            self.row += 1
            if typed:
                for values, where, slot in typed:
                    values.append(wide_value(slot) if where == "wide" else objects[slot])
            return -1 if n == steps else min(n + every, steps)
        self.record = record   # a closure: it runs once per recorded tick

        def record_at(t):
            """Record the stores at time t off the schedule (the end of a run an FMU ended): a new last row, or
            in place of the last one when it has the same time."""
            if self.row and rows[self.row - 1, 0] >= t:
                self.row -= 1
                for values, _, _ in typed:
                    del values[self.row:]
            n = self.row
            record(-2, t)   # -2: not a scheduled tick
            return n
        self.record_at = record_at

    def exact(self, columns, kinds):
        """{column name: exact values} of the typed columns: uint64 arrays for UInt64, int64 for the other wide
        types, object arrays of str / bytes for String and Binary. kinds: canonical type per column."""
        out = {}
        for j, values in self.typed.items():
            kind = kinds[j - 1]
            dtype = np.uint64 if kind == "UInt64" else np.int64 if kind in ("Int64", "Enumeration") else object
            out[columns[j - 1]] = np.array(values[:self.row], dtype=dtype)
        return out


@dataclass(frozen=True)
class AboveLimit:
    """How a stepping loop ends when a recorded value left the allowed range (AbortCheck): the index of the
    first offending column, time excluded."""
    column: int


class AbortCheck:
    """The run fails when a recorded value is not finite, or its magnitude exceeds run.abort_above (limit)."""

    def __init__(self, limit=None):
        self.limit = limit
        bound = FINITE if limit is None else limit
        np_abs = np.abs

        def check(row):
            """None, or the AboveLimit of a recorded row."""
            values = np_abs(row[1:])
            if values.max(initial=0.0) <= bound:  # false for nan and inf too
                return None
            return AboveLimit(int(np.argmax(~(values <= bound))))
        self.check = check   # a closure: it runs once per recorded tick

    def message(self, column, value, t):
        where = f"{column} = {value:.6g} at t = {t:.6g}"
        if not np.isfinite(value):
            return f"{where}: not a finite number (the run diverged or an FMU returned it)"
        return f"{where}: magnitude above run.abort_above = {self.limit:g} (the run diverged)"


class Observer:
    """The base of a user's observer: subclass it, override the hooks you need, and add an instance to the plan's
    observers before the run (plan.observers.append(obs); cosim.run(..., observers=[obs]) does it for you).

    The loop calls, in this order:
      started(values, plan): once, after initialization and before the first step; values is a Values;
      stepped(n, t): after every communication step the run takes, n the tick it reached and t its time (under
        run.step_control, after every accepted step; a rejected one is not seen);
      ended(n): once, when the loop ends, n the ticks done (also after a failure or a stop).
    An observer only reads: the results do not change. A plan with observers runs in the Python loop (the
    compiled kernel calls no Python between its steps; `validate` does not see them, they are not in the
    scenario). An exception raised in a hook ends the run with it, like any bug in the caller's code.
    """

    def started(self, values, plan):
        pass

    def stepped(self, n, t):
        pass

    def ended(self, n):
        pass


class Values:
    """What an observer reads during a run: value(component, variable) is the variable's value in the master's
    store now, in the FMU's unit (Plan.boundary gives the recorded unit). After a step the connected outputs are
    current; the other recorded variables are read on recorded ticks only (run.output_interval)."""

    def __init__(self, layout):
        self._layout = layout

    def value(self, component, variable):
        layout = self._layout
        key = (component, variable)
        if key not in layout.slot:
            raise KeyError(f"{component}.{variable} is neither connected nor recorded: the master does not read it")
        where, slot = layout.where[key], layout.slot[key]
        if where == "wide":
            return layout.wide_value(slot)
        if where == "object":
            return layout.objects[slot]
        return float(layout.store[slot])


def after_step(plan, pace=None):
    """One callable(n) the loop (cosim.execution.loop) calls after each advance that reaches tick n: real-time pacing (cosim.pacing), then
    the plan's observers' stepped(n, t); None when there is neither."""
    hooks = [o.stepped for o in plan.observers]
    if not hooks:
        return pace
    t0, h, steps, t_stop = plan.start, plan.step, plan.steps, plan.stop_time

    def after(n):
        if pace is not None:
            pace(n)
        t = t0 + n * h if n != steps else t_stop
        for stepped in hooks:
            stepped(n, t)
    return after


class Progress:
    """Calls progress(fraction, t) about 200 times during a run, and once at its end."""

    def __init__(self, progress, steps):
        self.progress = progress
        self.every = max(1, steps // 200)
        self.next = self.every if progress else -1   # the loop compares n with this

    def at(self, fraction, t):
        self.progress(fraction, t)
        self.next += self.every


def metrics(plan, result):
    """The plan's metrics over a finished result."""
    return compute_metrics(plan.metrics, result)
