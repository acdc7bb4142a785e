"""Step control with rollback: macro steps sized by a local error estimate, rejected steps undone.

run.step_control: {tolerance, min_step, max_step}. run.step is the grid: every macro step is a whole number of
run.step ticks between min_step and max_step, and ends on the next recorded tick or event tick when it would
cross one, so outputs land on the output_interval grid and nothing recorded is interpolated.

The error estimate is the input mismatch: after a step, every connected Float input is compared with the value
its source now has. Inputs are held over a step, so that mismatch is what the step got wrong; a step whose
largest |now - held| / (tolerance * (1 + |held|)) exceeds 1 is rejected. A rejected step, or one an FMU
discards, restores every FMU with get/set FMU state and the master's store, and is retried smaller.
"""
from ctypes import byref, c_double, c_void_p
from dataclasses import dataclass

import numpy as np

from .errors import ScenarioError
from .manipulators import signals_into_store

SAFETY = 0.9            # aim below the tolerance
GROW, SHRINK = 2.0, 0.2  # largest growth and shrink factor of the step from one step to the next


@dataclass
class StepControl:
    tolerance: float
    min_ticks: int       # min_step / run.step
    max_ticks: int       # max_step / run.step


def settings(run, step, every, components):
    """StepControl from run.step_control, or None without it; ScenarioError for bad values or FMUs."""
    spec = run.get("step_control")
    if spec is None:
        return None
    key = "run.step_control"
    tolerance = spec["tolerance"]
    if not tolerance > 0:
        raise ScenarioError(f"{key}.tolerance", f"{tolerance} must be > 0")
    ticks = {}
    for name, default in (("min_step", step), ("max_step", every * step)):
        value = float(spec.get(name, default))
        n = round(value / step)
        if n < 1 or abs(n * step - value) > 1e-9 * max(1.0, value):
            raise ScenarioError(f"{key}.{name}", f"{value:g} must be a whole multiple of run.step = {step:g} "
                                                 f"(the grid the steps land on)")
        ticks[name] = n
    if ticks["min_step"] > ticks["max_step"]:
        raise ScenarioError(f"{key}.min_step", f"{ticks['min_step'] * step:g} is above max_step = "
                                               f"{ticks['max_step'] * step:g}")
    if ticks["max_step"] > every:
        raise ScenarioError(f"{key}.max_step", f"{ticks['max_step'] * step:g} is above run.output_interval = "
                                               f"{every * step:g}: every step ends on a recorded tick")
    for name, comp in components.items():
        if comp.interface == "model_exchange":
            raise ScenarioError(f"components.{name}", f"'{name}' runs through Model Exchange: {key} rolls back "
                                                      f"co-simulation FMUs only")
        cs = comp.info.model_description.coSimulation
        for flag in ("canGetAndSetFMUstate", "canHandleVariableCommunicationStepSize"):
            if not getattr(cs, flag, False):
                raise ScenarioError(f"components.{name}", f"{comp.info.path.name} does not declare {flag}: "
                                                          f"{key} needs it to retry steps of another size")
    return StepControl(float(tolerance), ticks["min_step"], ticks["max_step"])


def _state_call(inst, verb):
    """(name, raw function) of fmi2<verb>FMUstate / fmi3<verb>FMUState."""
    name = f"fmi2{verb}FMUstate" if inst.version == 2 else f"fmi3{verb}FMUState"
    return name, inst.raw(name)


class Snapshot:
    """The saved FMU state of every instance plus a copy of the store; restore() goes back to it."""

    def __init__(self, instances, store):
        self.instances = list(instances)
        self.store = store
        self.saved = store.copy()
        self.states = [c_void_p() for _ in self.instances]

    def save(self, t):
        for inst, state in zip(self.instances, self.states):
            name, get = _state_call(inst, "Get")
            inst.check(name, get(inst.handle, byref(state)), t)
        np.copyto(self.saved, self.store)

    def restore(self, t):
        for inst, state in zip(self.instances, self.states):
            name, set_ = _state_call(inst, "Set")
            inst.check(name, set_(inst.handle, state), t)
        np.copyto(self.store, self.saved)

    def free(self):
        for inst, state in zip(self.instances, self.states):
            if state.value and inst.instantiated and not inst.dead:
                try:
                    _state_call(inst, "Free")[1](inst.handle, byref(state))
                except Exception:
                    pass
            state.value = None


class InputMismatch:
    """error(): the largest |source now - input held| / (tolerance * (1 + |held|)) over the Float inputs."""

    def __init__(self, layout, tolerance):
        unique = {id(i): i for i, _ in layout.inputs.values() if i.ctype is c_double}
        self.inputs = list(unique.values())
        self.store = layout.store
        self.tolerance = tolerance

    def error(self, h):
        """The held inputs' impulse error h |now - held| / 2, relative: first order in h per unit of time."""
        worst = 0.0
        for i in self.inputs:
            now = self.store[i.src] * i.scale + i.offset
            held = i.values
            e = float(np.max(0.5 * h * np.abs(now - held) / (self.tolerance * (1.0 + np.abs(held)))))
            if not e <= worst:      # nan counts as the worst
                worst = e
        return worst


def _next_size(ticks, error, lo, hi):
    """The step after one of `ticks` ticks with this error (first order in the mismatch)."""
    factor = GROW if error == 0 else min(GROW, max(SHRINK, (SAFETY / error) ** 0.5))
    return int(min(hi, max(lo, int(ticks * factor))))


class StepControlled:
    """How the stepping loop (cosim.execution.loop) advances under run.step_control: from tick n, a macro step of as
    many ticks as the error estimate allows, bounded by the next recorded and event tick, retried smaller from a
    snapshot of every FMU state when the estimate rejects it or an FMU discards it. stats: what it did.

    algorithm: the plan's, over slaves that may be rolled back and whose doStep has the size size[0] (in
    seconds, a one-element list read at every call), which this sets before each step."""

    def __init__(self, plan, algorithm, size, instances, layout):
        self.control = plan.step_control
        self.plan, self.algorithm, self.size, self.layout = plan, algorithm, size, layout
        self.mismatch = InputMismatch(layout, self.control.tolerance)
        self.snapshot = Snapshot(instances.values(), layout.store)
        self.stats = {"tolerance": self.control.tolerance, "steps_taken": 0, "steps_rejected": 0,
                      "discards_retried": 0, "smallest_step": None, "largest_step": None,
                      "worst_accepted_error": 0.0}
        self.in_store = -1           # the tick whose signal values the store holds
        self.ticks = self.control.min_ticks

    def signals_at(self, n):
        """The input signals' values at tick n into the store (once per tick: a retried step reads them again)."""
        if self.layout.signals and n != self.in_store:
            signals_into_store(self.layout, self.plan, n)
            self.in_store = n

    def __call__(self, n, t, next_row, next_event):
        """(ticks advanced, None or the failure) of one accepted macro step from tick n at time t."""
        control, h, steps, stats = self.control, self.plan.step, self.plan.steps, self.stats
        bound = min(next_row, next_event if next_event > n else steps, steps) - n
        ticks = min(self.ticks, bound)
        self.snapshot.save(t)
        while True:
            self.size[0] = ticks * h
            failure = self.algorithm.step(t, n + ticks == next_row)
            if failure and failure.discarded_step() and ticks > control.min_ticks:
                self.snapshot.restore(t)
                self.in_store = n
                stats["discards_retried"] += 1
                ticks = max(control.min_ticks, ticks // 2)
                continue
            if failure:
                return 0, failure
            self.signals_at(n + ticks)
            error = self.mismatch.error(ticks * h)
            if error > 1.0 and ticks > control.min_ticks:
                self.snapshot.restore(t)
                self.in_store = n
                stats["steps_rejected"] += 1
                ticks = _next_size(ticks, error, control.min_ticks, ticks - 1)
                continue
            break
        stats["steps_taken"] += 1
        step = ticks * h
        stats["smallest_step"] = step if stats["smallest_step"] is None else min(stats["smallest_step"], step)
        stats["largest_step"] = step if stats["largest_step"] is None else max(stats["largest_step"], step)
        stats["worst_accepted_error"] = max(stats["worst_accepted_error"], error)
        self.ticks = _next_size(ticks, error, control.min_ticks, control.max_ticks)
        return ticks, None

    def close(self):
        """Free the saved FMU states (before the instances are freed)."""
        self.snapshot.free()
