"""The fixed-step co-simulation master: simulate(plan) wires the parts together and runs the loop.

The parts, one job each: cosim.instance (an FMU instance and its raw FMI calls), cosim.exchange (the store,
setters and getters), cosim.algorithms (how slaves advance one step: Jacobi, Gauss-Seidel), cosim.observers
(recorder, abort check, progress, metrics) and cosim.manipulators (timed events, input signals).
simulate instantiates every FMU, sets parameters and start values, initializes them (propagating connected
outputs to inputs until they settle), then runs the one stepping loop (cosim.execution.loop) with the plan's
ticks: cosim.execution.python_ticks around the plan's algorithm, or the compiled kernel's (cosim.kernel).
"""
import time as clock

import numpy as np

from .algorithms import Scheduled, fmu_slave
from .errors import Failure, Status
from .exchange import Layout
from .instance import FmiFailure, Instance, failure_text
from .kernel import compiled_loop
from .interpolation import with_derivatives
from .execution import loop, python_ticks
from .manipulators import Inputs, before_step, manipulated, signals_into_store
from .model_exchange import PARTITION, Partition
from .observers import AbortCheck, AboveLimit, Recorder, Values, after_step, metrics
from .clocks import make_scheduler
from .pacing import make_pacer
from .results import Result
from .stopping import StopRequest, Stopped
from . import iteration, step_control

__all__ = ["simulate", "FmiFailure", "Instance"]


def simulate(plan, progress=None, stop=None):
    """Run a checked Plan; returns a cosim.results.Result (status 'ok', 'failed', 'terminated', 'interrupted' or
    'timeout').

    progress: optional callable(fraction, t) called about 200 times during the run.
    stop: a cosim.stopping.StopRequest (default: one with the plan's run.timeout); Ctrl-C or the timeout stop
    the run at the next step boundary. An FMU failure (discard, error, fatal) stops the run; rows recorded so far
    are kept.
    """
    stop = stop if stop is not None else StopRequest(plan.timeout)
    with stop.watching():
        return _simulate(plan, progress, stop)


def _simulate(plan, progress, stop):
    wall0 = clock.perf_counter()
    columns = [c for c, _, _ in plan.outputs]
    instances = []
    recorder = None
    steps_done = 0
    loop_time = 0.0
    status, error = "ok", None
    warnings = list(plan.warnings)
    t_now = plan.start
    simulated = None   # simulated time, when it is not the steps done (an FMU ended the simulation)
    pacer = None
    step_stats = None
    algorithm = None
    compiled = None
    point = None

    def result():
        """The Result of what is recorded so far (also called from the timeout's timer thread)."""
        count = compiled.p.row if compiled is not None and recorder is not None else (recorder.row if recorder else 0)
        rows = recorder.rows[:count] if recorder else np.zeros((0, len(columns) + 1))
        macro_steps = step_stats["steps_taken"] if step_stats else steps_done   # steps_done counts run.step ticks
        simulated_time = simulated
        if simulated_time is None:   # the last step may be shorter
            simulated_time = plan.stop_time - plan.start if steps_done == plan.steps else steps_done * plan.step
        kinds = [plan.components[c].kind(v) for _, c, v in plan.outputs]
        out = Result(columns=columns, time=rows[:, 0].copy(), data=rows[:, 1:].copy(), status=status,
                     error=error, steps=macro_steps, simulated_time=simulated_time,
                     run_time=clock.perf_counter() - wall0, loop_time=loop_time, warnings=warnings,
                     scenario=plan.scenario.name, algorithm=plan.algorithm, step=plan.step, kinds=kinds,
                     exact=recorder.exact(columns, kinds) if recorder else None)
        out.metrics = metrics(plan, out)
        out.origins = {name: comp.origin for name, comp in plan.components.items()}
        out.step_control = step_stats
        out.iteration = getattr(algorithm, "stats", None)
        if point is not None:   # loops solved at the communication point
            out.iteration = point.stats if out.iteration is None else dict(out.iteration,
                                                                           communication_point=point.stats)
        if pacer is not None:
            out.pacing = pacer.summary()
        return out
    stop.partial = result
    targets = manipulated(plan)   # the manipulators' declared inputs, checked before any FMU is loaded (ScenarioError)
    try:
        for name in plan.components:
            instances.append(Instance(plan.components[name], stop))
        by_name = {i.name: i for i in instances}
        layout, recorder, warning = start(plan, instances)
        if warning:
            warnings.append(warning)
        partition = _partition(plan, by_name, layout)
        clocks = make_scheduler(plan, by_name, layout, partition)   # None without FMI 3 clocks
        # iterated coupling and step control re-run steps from a saved FMU state; step control sets size[0]
        rollback = bool(plan.iterate_loops or plan.step_control)
        size = [plan.step] if plan.step_control else plan.step
        last = (plan.start + (plan.steps - 1) * plan.step, plan.last_step) if plan.short_last_step else None
        spans = plan.schedule.spans if plan.schedule is not None else {}   # multi-rate: a step per component
        slaves = [partition.slave() if name == PARTITION else
                  fmu_slave(by_name[name], layout, plan.step * spans[name] if spans else size, rollback, last)
                  for name in plan.order]
        slaves = with_derivatives(plan, by_name, layout, slaves)
        point = iteration.PointLoops(plan, slaves, layout) if plan.iterate_loops and plan.iterate_loops.point else None
        if plan.iterate_loops and plan.iterate_loops.rollback:
            algorithm = iteration.IteratedGaussSeidel(plan, slaves, by_name, layout)
        elif plan.schedule is not None:
            algorithm = Scheduled(plan, {s.name: s for s in slaves}, layout.group_setters)
        else:
            algorithm = plan.algorithm_class(slaves)
        pacer = make_pacer(plan)
        compiled = compiled_loop(plan, by_name, layout, recorder, partition)   # None: the Python loop runs
        after = after_step(plan, pacer)   # pacing and the plan's observers
        for observer in plan.observers:
            observer.started(Values(layout), plan)
        for manipulator in plan.manipulators:
            manipulator.started(Inputs(layout, targets, Values(layout)), plan)
        before = before_step(plan)
        loop0 = clock.perf_counter()
        controlled = step_control.StepControlled(plan, algorithm, size, by_name, layout) if plan.step_control else None
        try:
            if controlled is not None:
                ticks = python_ticks(plan, algorithm, layout, recorder, advance=controlled,
                                     signals_at=controlled.signals_at, before=before)
            elif compiled is not None:
                ticks = compiled
            else:
                ticks = python_ticks(plan, algorithm, layout, recorder, clocks,
                                     point.settle if point is not None else None, before=before)
            steps_done, failure = loop(plan, ticks, by_name, layout, progress, after, stop)
        finally:
            if controlled is not None:
                controlled.close()
                step_stats = controlled.stats
        loop_time = clock.perf_counter() - loop0
        for observer in plan.observers:
            observer.ended(steps_done)
        for manipulator in plan.manipulators:
            manipulator.ended(steps_done)
        t_now = plan.start + steps_done * plan.step
        ended = _ended(failure, plan, by_name, partition, t_now, size)
        if ended is not None:   # an FMU ended the simulation: a normal end, with the row at that time
            _end_row(ended, by_name, partition, layout, recorder)
            who = partition.terminated_by if failure.slave == PARTITION else failure.slave
            status, error = "terminated", f"{who}: the FMU asked to terminate at t = {ended:.6g}"
            simulated = ended - plan.start
            steps_done += 1   # the step it ended in was taken
        elif failure is not None:
            status, error = _failure(failure, plan, by_name, recorder, columns, t_now, stop)
    except Failure as f:
        status, error = "failed", failure_text(f, f.time)
    finally:
        getattr(algorithm, "close", lambda: None)()   # frees saved FMU states before the instances
        for inst in reversed(instances):
            inst.close()
    compiled = None           # recorder.row holds the kernel's row count now
    return result()


def start(plan, instances):
    """Instantiate `instances`, set parameters and start values and initialize them; (layout, recorder, warning
    text of an unsettled initialization or None). Raises cosim.errors.Failure."""
    for inst in instances:
        inst.instantiate()
        values = dict(inst.component.start)
        values.update(inst.component.parameters)
        structural = {v: x for v, x in values.items() if inst.info.variables[v].causality == "structuralParameter"}
        if structural and inst.version == 3:   # configuration mode: array sizes, before anything else is set
            inst.configure(structural, plan.start)
            values = {v: x for v, x in values.items() if v not in structural}
        if values:
            inst.set_values(values, plan.start)
    layout = Layout(plan, instances)
    recorder = Recorder(plan, layout)
    for inst in instances:
        inst.setup(plan.start, plan.stop, plan.start)
        intervals = {c.vr: c.interval for c in plan.clocks.values() if c.component == inst.name and c.set_interval}
        if intervals:   # fixed clocks the scenario sets, in initialization mode
            inst.set_intervals(intervals, plan.start)
    warning = _initialize(plan, instances, layout)
    by_name = {inst.name: inst for inst in instances}
    for (name, _), get_clocked in layout.clocked_getters.items():   # clocked outputs start at their initial values
        by_name[name].check(layout.names[(name, "get")], get_clocked(plan.start), plan.start)
    for inst in instances:
        inst.exit_initialization(plan.start)
    for inst in instances:
        inst.check(layout.names[(inst.name, "get")], layout.record_getters[inst.name](plan.start), plan.start)
    return layout, recorder, warning


def _partition(plan, instances, layout):
    """The Model Exchange partition, started in continuous-time mode, or None without ME components."""
    if not plan.me_order:
        return None
    partition = Partition(plan, [instances[n] for n in plan.me_order], layout)
    partition.start(plan.start)
    partition.record_get(plan.start)
    return partition


def _ended(failure, plan, instances, partition, t_now, size):
    """The time at which an FMU ended the simulation in the step from t_now (FMI 3 terminateSimulation, FMI 2
    fmi2Terminated after a discard, Model Exchange terminateSimulation), or None."""
    if not _raw(failure):
        return None
    who = failure.slave
    if who == PARTITION:
        return partition.terminated_at if failure.status == Status.TERMINATED else None
    if failure.status == Status.TERMINATED or failure.discarded_step():
        h = size[0] if isinstance(size, list) else plan.step
        if plan.schedule is not None:   # its own step, which began `back` ticks before t_now
            span = plan.schedule.spans[who]
            back = span - 1 if who in plan.schedule.late else 0
            t_now, h = t_now - back * plan.step, span * plan.step
        return instances[who].termination(t_now, h)
    return None


def _end_row(t, instances, partition, layout, recorder):
    """Read every recorded variable and record the row at time t, where an FMU ended the simulation."""
    for inst in instances.values():
        if not inst.dead and not inst.model_exchange:
            inst.check(layout.names[(inst.name, "get")], layout.record_getters[inst.name](t), t)
    if partition is not None:
        partition.record_get(t)
    recorder.record_at(t)


def _raw(failure):
    """True for the Failure of a raw call's status, as the algorithms and the kernel give it: a slave's name and no
    instance yet (the instance's check makes the full one, with its log); False for a loop's other ends."""
    return isinstance(failure, Failure) and failure.instance is None and failure.slave is not None


def _failure(failure, plan, instances, recorder, columns, t_now, stop):
    """(status, error text) of a loop that stopped on `failure`: a cosim.errors.Failure, Stopped or AboveLimit."""
    if isinstance(failure, Stopped):
        return failure.reason, stop.message(t_now)
    if isinstance(failure, AboveLimit):
        row = recorder.rows[recorder.row - 1]
        j = failure.column
        return "failed", AbortCheck(plan.abort_above).message(columns[j], row[1 + j], row[0])
    if not _raw(failure):
        return "failed", failure_text(failure, failure.time)
    who = failure.slave
    if failure.status == Status.EARLY_RETURN:
        return "failed", (f"{who}: fmi3DoStep returned early (earlyReturn) in the step from t = {t_now:.6g}, "
                          f"although the master instantiated it with earlyReturnAllowed false: the master "
                          f"steps to fixed communication points only")
    try:
        instances[who].check(failure.function, failure.status, t_now)
    except Failure as f:
        return "failed", failure_text(f, t_now)
    return "ok", None


def _initialize(plan, instances, layout):
    """Propagate connected outputs to inputs in initialization mode until they settle; a warning text or None."""
    store = layout.store
    t0 = plan.start
    if layout.signals:
        signals_into_store(layout, plan, 0)
    for inst in instances:
        inst.check(layout.names[(inst.name, "get")], layout.record_getters[inst.name](t0), t0)
    change = 0.0
    for _ in range(plan.init_iterations):
        before = store.copy()
        for inst in instances:
            inst.check(layout.names[(inst.name, "set")], layout.setters[inst.name](t0), t0)
        for inst in instances:
            inst.check(layout.names[(inst.name, "get")], layout.record_getters[inst.name](t0), t0)
        change = np.abs(store - before)
        if np.all(change <= plan.init_tolerance * (1.0 + np.abs(before))):
            return None
    return (f"initialization did not settle in {plan.init_iterations} iterations "
            f"(largest change {float(np.max(change)):.3g})")
