"""Stopping a run early, at a step boundary: Ctrl-C (SIGINT) and the run's timeout (run.timeout, --timeout).

A StopRequest is what the stepping loop (cosim.execution.loop) looks at between two calls of its ticks. While a
run is watched (StopRequest.watching) a first Ctrl-C only asks the run to stop: the loop ends at its next step
boundary after that tick's row, the rows recorded so far are kept and the Result's status is 'interrupted'; a
second Ctrl-C raises KeyboardInterrupt as usual. The timeout is a timer thread that asks the same way
('timeout'); the loop itself never reads the clock.

A loop that does not come back to a step boundary (an FMU call that never returns) cannot be stopped in the
process: FMUs run components out of process for that (cosim.isolation, which kills a hung component at the
deadline). For the in-process case the request calls on_hang(request) once, HANG_GRACE seconds after the timeout,
if the loop has still not reached a step boundary; the command line writes the rows recorded so far there and
ends the process (cosim.apps.cli).
"""
import signal
import threading
import time as clock
from dataclasses import dataclass

HANG_GRACE = 2.0        # seconds after the timeout before a run that reached no step boundary counts as hung
MAX_TIMEOUT = 1e7       # seconds (about 116 days): a longer timeout is a mistake, not a limit


@dataclass(frozen=True)
class Stopped:
    """How a stepping loop ends when the run was asked to stop at a step boundary: reason 'interrupted' or
    'timeout' (StopRequest.reason)."""
    reason: str


class StopRequest:
    """Why a run should stop at its next step boundary: None, 'interrupted' or 'timeout'.

    timeout: seconds from watching() on, or from `started` (None: none). deadline: the monotonic time it expires (or None), which
    out-of-process components (cosim.isolation) wait on. partial: set by the master to a callable returning the
    Result of what is recorded so far; on_hang(request): called from the timer thread when the loop is hung."""

    def __init__(self, timeout=None, on_hang=None, grace=HANG_GRACE, started=None):
        self.timeout = timeout
        self.started = started          # the monotonic time the timeout counts from (default: watching())
        self.on_hang = on_hang
        self.grace = grace
        self.reason = None
        self.deadline = None
        self.partial = None
        self._done = threading.Event()   # the loop came back (stopped or finished)
        self._timer = None

    def request(self, reason):
        if self.reason is None:
            self.reason = reason

    def watching(self):
        """A context manager: SIGINT asks to stop (main thread only), and the timeout timer runs."""
        return _Watch(self)

    def _expired(self):
        self.request("timeout")
        if self.on_hang is not None and not self._done.wait(self.grace):
            self.on_hang(self)

    def message(self, t):
        """The Result's error text for a run stopped at time t."""
        if self.reason == "timeout":
            return (f"run.timeout: stopped at t = {t:.6g} after {self.timeout:g} s of wall time (the timeout); "
                    f"the rows up to there are kept")
        return f"interrupted (Ctrl-C) at t = {t:.6g}; the rows up to there are kept"


class _Watch:
    def __init__(self, request):
        self.request = request
        self.previous = None
        self.hits = 0

    def _sigint(self, signum, frame):
        self.hits += 1
        if self.hits > 1:      # the second Ctrl-C: the run did not reach a step boundary in time
            raise KeyboardInterrupt
        self.request.request("interrupted")

    def __enter__(self):
        r = self.request
        if r.timeout is not None:
            r.deadline = (clock.monotonic() if r.started is None else r.started) + r.timeout
            r._timer = threading.Timer(max(0.0, r.deadline - clock.monotonic()), r._expired)
            r._timer.daemon = True
            r._timer.start()
        if threading.current_thread() is threading.main_thread():
            try:
                self.previous = signal.signal(signal.SIGINT, self._sigint)
            except ValueError:     # not the main interpreter
                self.previous = None
        return r

    def __exit__(self, *exc):
        r = self.request
        r._done.set()
        if r._timer is not None:
            r._timer.cancel()
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)
        return False
