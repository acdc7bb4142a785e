"""The one stepping loop of every run, and the Python form of its per-tick work.

loop(...) owns the ticks: time is t = t0 + n h for tick n. Before each call of the plan's `ticks` callable it
looks at the stop request and applies the timed events due at that tick; after each call it paces and reports
progress. The callable runs the work of one tick or more from tick n, in this order for each tick: the input
signals, FMI 3 clocks and loops settled at the communication point (manipulators), the recorder and abort check
on a recorded tick (observers), then the macro step. Two callables implement that contract:

- python_ticks(...) (here): one macro step of the plan's algorithm per call, or the several ticks of an `advance`
  (cosim.step_control.StepControlled sizes and rolls back its own steps);
- cosim.kernel.CompiledLoop: up to the next event tick or progress tick, in C (signals from precomputed chunks,
  recording and the abort check in C too).

It is called as ticks(n, next event tick, next progress tick, last) and returns (tick reached, outcome): outcome
None (go on), FINISHED (the row of tick `last` is recorded: the run ends there), or how the run ended at that
tick (a cosim.errors.Failure or cosim.observers.AboveLimit). `last` is the plan's last tick, or the tick at which
the loop saw a stop request (Ctrl-C, run.timeout): a stopped run keeps the row of the tick it stopped at, and a
stop seen at the last tick changes nothing.
"""
from .errors import Failure
from .manipulators import Signals, TimedEvents
from .observers import AbortCheck, Progress
from .stopping import StopRequest, Stopped

FINISHED = "finished"   # the outcome of the call that recorded the last row


def loop(plan, ticks, instances, layout, progress=None, pace=None, stop=None):
    """Run the plan's ticks; returns (ticks done, None or how it ended: a cosim.errors.Failure, Stopped or
    AboveLimit).

    ticks: callable(n, next event tick, next progress tick, last tick) -> (tick reached, outcome) (see the module).
    progress: optional callable(fraction, t), about 200 times during the run (cosim.observers.Progress), with the
    tick reached after a call (a communication point).
    pace: optional callable(ticks done) after every call of `ticks` (real-time pacing, cosim.pacing, and the
    plan's observers: cosim.observers.after_step).
    stop: a cosim.stopping.StopRequest, looked at before every call of `ticks`: the run ends after the row of the
    tick it is seen at."""
    stop = stop if stop is not None else StopRequest()
    t0, h, steps = plan.start, plan.step, plan.steps
    events = TimedEvents(plan, instances, layout)
    ticker = Progress(progress, steps)
    next_event, next_report = events.next, ticker.next
    n = 0
    while True:
        last = steps if stop.reason is None or n == steps else n   # a stop ends the run after this tick's row
        if n == next_event:
            failure = events.apply(n)
            if failure:
                return n, failure
            next_event = events.next
        n, outcome = ticks(n, next_event, next_report, last)
        if outcome is not None:
            if outcome is not FINISHED:
                return n, outcome
            if n < steps:
                return n, Stopped(stop.reason)
            break
        if pace is not None:
            pace(n)
        if 0 <= next_report <= n < steps:
            ticker.at(n / steps, t0 + n * h)
            next_report = ticker.next
    if progress:
        progress(1.0, plan.stop_time)
    return steps, None


def python_ticks(plan, algorithm, layout, recorder, clocks=None, settle=None, advance=None, signals_at=None,
                 before=None):
    """The per-tick work run from Python, one call of `advance` per call: the `ticks` of loop (see the module).

    advance: callable(n, t, next recorded tick, next event tick) -> (ticks advanced, None or a failure); default
    one tick of `algorithm` (its step(t, recording)).
    signals_at: callable(n) putting the input signals at tick n into the store (default cosim.manipulators.Signals).
    clocks: the FMI 3 clock scheduler (cosim.clocks), whose ticks at t_n run before row n is recorded.
    settle: optional callable(n, t) solving loops at the communication point t_n before row n is recorded
    (cosim.iteration.PointLoops); it raises cosim.errors.Failure.
    before: optional callable(n, t) after the input signals of tick n, at every tick stepped from (the plan's
    manipulators, cosim.manipulators.before_step)."""
    t0, h, steps, t_stop = plan.start, plan.step, plan.steps, plan.stop_time
    record, rows = recorder.record, recorder.rows
    check = AbortCheck(plan.abort_above).check
    if signals_at is None and layout.signals:
        signals_at = Signals(plan, layout).at
    step = algorithm.step if advance is None else None   # the default advance, called directly (every step)
    next_row, next_clock = 0, clocks.next if clocks is not None else -1

    def ticks(n, next_event, next_report, last):
        nonlocal next_row, next_clock
        t = t0 + n * h if n != steps else t_stop
        if signals_at:
            signals_at(n)
        if before is not None and n != last:
            before(n, t)
        if n == next_clock:
            failure = clocks.tick(n, t)
            if failure:
                return n, failure
            next_clock = clocks.next
        if settle is not None:
            try:
                settle(n, t)
            except Failure as f:
                return n, f
        if n == next_row:
            next_row = record(n, t)
            failure = check(rows[recorder.row - 1])
            if failure:
                return n, failure
        if n == last:
            return n, FINISHED
        try:
            if step is not None:
                failure, advanced = step(t, n + 1 == next_row), 1
            else:
                advanced, failure = advance(n, t, next_row, next_event)
        except Failure as f:       # raised inside the Model Exchange partition, or by a state save or restore
            return n, f
        return (n, failure) if failure else (n + advanced, None)
    return ticks
