"""Isolated components: an FMU in a worker process of its own (components.X.isolate: true, or --isolate).

Why a worker per component, and not one worker running the whole master: the master keeps its state (the
store, the recorded rows, the other instances) in the process that never runs FMU code, so a crash or a hang
takes nothing with it, and the process that died *is* the component that failed, which the error then names.
One worker for the whole master would be cheaper per step (rows streamed back, no call crossing a process
boundary) but could only say that *some* FMU crashed, and would lose what it had not streamed yet.

The worker (cosim/fmu_worker.py) loads the FMU with fmpy and makes the raw FMI calls the master sends it. Here,
IsolatedFmu stands in for fmpy's FMU2Slave/FMU3Slave/FMU2Model/FMU3Model inside cosim.instance.Instance: its
`dll` hands out forwarders with the signature of the raw ctypes functions, so the exchange, the algorithms,
step control (FMU states stay in the worker, the master holds their addresses as opaque values), iterated
coupling, input derivatives and the Model Exchange partition work unchanged. A forwarder sends the function
name and the contents of its ctypes arguments, waits for the reply, and copies the buffers back (that is how
a getter's values land in the store). The FMU's log messages come back with every reply.

Failures, reported through the master's usual path (rows so far kept, the component named):
- the worker dies (the FMU called abort(), segfaulted, ...): the call returns CRASHED, the error names the
  signal;
- no reply by the run's deadline (run.timeout): the worker is killed and the call returns TIMED_OUT;
- Ctrl-C while a call has not returned for HANG_GRACE seconds: the worker is killed, as for a timeout.
After either, nothing more is sent to that worker. The compiled kernel calls FMU functions by address, so a
plan with an isolated component runs the Python loop (cosim.kernel.path says so).
"""
import ctypes
import os
import mmap
import pickle
import re
import select
import signal
import subprocess
import sys
import tempfile
import time as clock
from pathlib import Path

from .errors import Status
from .stopping import HANG_GRACE

CRASHED, TIMED_OUT = Status.CRASHED, Status.TIMED_OUT

WORKER = Path(__file__).resolve().parent / "fmu_worker.py"
SLICE = 0.25            # seconds between looks at the stop request while a call is pending
MIN_ANSWER = 1.0        # seconds a call made after the deadline still gets (the teardown after a timeout)
EXIT_WAIT = 5.0         # seconds a worker gets to exit before it is killed
_BYREF = type(ctypes.byref(ctypes.c_int()))


class WorkerLost(Exception):
    """The worker process is gone or was killed; status is CRASHED or TIMED_OUT, detail says why, function is
    the FMI call it was in (None: between calls)."""

    def __init__(self, status, detail, function=None):
        self.status, self.detail, self.function = status, detail, function
        super().__init__(detail)


def encode(args):
    """The arguments of a raw FMI call (after the instance handle) as picklable data (see cosim/fmu_worker.py)."""
    out = []
    for a in args:
        if isinstance(a, ctypes.Array):
            if a._type_ is ctypes.c_char_p:
                out.append(("S", [a[i] for i in range(len(a))]))
            else:
                out.append(("A", a._type_, len(a), bytes(memoryview(a).cast("B"))))
        elif isinstance(a, _BYREF):
            out.append(("R", type(a._obj), bytes(a._obj)))
        elif isinstance(a, ctypes._SimpleCData):
            out.append(("V", type(a), a.value))
        else:
            out.append(("P", a))
    return out


def write_back(args, contents):
    """Copy the buffers the worker returned into the caller's ctypes arguments."""
    for a, data in zip(args, contents):
        if data is None:
            continue
        if isinstance(a, _BYREF):
            ctypes.memmove(ctypes.addressof(a._obj), data, len(data))
        elif isinstance(a, ctypes.Array) and a._type_ is ctypes.c_char_p:
            for i, value in enumerate(data):
                a[i] = value
        elif isinstance(a, ctypes.Array):
            ctypes.memmove(ctypes.addressof(a), data, len(data))


def _signal_name(code):
    try:
        return f"{signal.Signals(-code).name} (signal {-code})"
    except ValueError:
        return f"signal {-code}"


# calls whose only result is their status: the master does not wait for them, they go with the next call that
# returns values (on the hot path: set the inputs and doStep, sent with the getter of the outputs)
DEFERRED = re.compile(r"^(fmi2Set(Real|Integer|Boolean|String|RealInputDerivatives|Time|ContinuousStates)"
                      r"|fmi3Set(Float64|Float32|U?Int(8|16|32|64)|Boolean|String|Time|ContinuousStates)|fmi2DoStep)$")


class Worker:
    """One worker process and the request/reply protocol over two pipes."""

    def __init__(self, name, stop, receiver):
        self.name, self.stop, self.receiver = name, stop, receiver
        down_r, down_w = os.pipe()
        up_r, up_w = os.pipe()
        # the worker writes the index of the call it is making into this shared page, so that a crash or a hang
        # inside a batch of calls is put on the right function
        with tempfile.TemporaryFile() as page:
            page.truncate(mmap.PAGESIZE)
            self.progress = mmap.mmap(page.fileno(), mmap.PAGESIZE)
            try:
                self.process = subprocess.Popen([sys.executable, str(WORKER), str(down_r), str(up_w),
                                                 str(page.fileno())], pass_fds=(down_r, up_w, page.fileno()),
                                                stdin=subprocess.DEVNULL)
            finally:
                os.close(down_r)
                os.close(up_w)
        self.batch = ()
        self.down, self.up = down_w, up_r
        self.poll_in = select.poll()
        self.poll_in.register(self.up, select.POLLIN | select.POLLHUP | select.POLLERR)
        self.poll_out = select.poll()
        self.poll_out.register(self.down, select.POLLOUT | select.POLLERR)
        self.buffer = bytearray()
        self.lost = None        # the WorkerLost once the process is gone
        self.posted = None      # (message name, time sent) of a request whose reply has not been read yet

    def post(self, message, what):
        """Send a request without waiting: its reply is read (and its failure raised) by the next request. The
        master posts every worker's load this way, so the workers start up side by side."""
        self._send(message, what)
        self.posted = (what, clock.monotonic())

    def request(self, message, what):
        """Send a request and return its reply (without the log messages, which go to the receiver); raises
        WorkerLost, or RuntimeError when the worker reports an exception."""
        if self.posted is not None:
            posted, self.posted = self.posted, None
            self._reply(posted[0], posted[1])
        sent = self._send(message, what)
        return self._reply(what, sent)

    def _send(self, message, what):
        if self.lost is not None:
            raise self.lost
        self.batch = [name for name, _ in message[1]] if message[0] == "calls" else [what]
        self.progress[:4] = b"\0\0\0\0"
        payload = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
        data = memoryview(len(payload).to_bytes(4, "little") + payload)
        sent = clock.monotonic()
        try:
            while data:
                self._wait(self.poll_out, sent, what)
                data = data[os.write(self.down, data):]
        except BrokenPipeError:
            raise self._died(what) from None
        return sent

    def _reply(self, what, sent):
        try:
            reply = self._receive(sent, what)
        except (BrokenPipeError, EOFError):
            raise self._died(what) from None
        for status, category, text in reply[-1]:
            self.receiver(status, category, text)
        if reply[0] == "error":
            raise RuntimeError(f"{self.name}: {what} in its worker process: {reply[1]}")
        return reply[:-1]

    def _receive(self, sent, what):
        buffer = self.buffer
        while len(buffer) < 4 or len(buffer) < 4 + int.from_bytes(buffer[:4], "little"):
            self._wait(self.poll_in, sent, what)
            chunk = os.read(self.up, 1 << 16)
            if not chunk:
                raise EOFError
            buffer += chunk
        n = int.from_bytes(buffer[:4], "little")
        reply = pickle.loads(buffer[4:4 + n])
        del buffer[:4 + n]
        return reply

    def _wait(self, poller, sent, what):
        """Return when the pipe is ready; kill the worker at the run's deadline or HANG_GRACE after Ctrl-C."""
        if poller.poll(0):
            return
        while True:
            deadline = self.stop.deadline if self.stop is not None else None
            if deadline is not None:
                deadline = max(deadline, sent + MIN_ANSWER)
            now = clock.monotonic()
            wait = SLICE if deadline is None else max(0.0, min(SLICE, deadline - now))
            if poller.poll(wait * 1000.0):
                return
            now = clock.monotonic()
            if deadline is not None and now >= deadline:
                raise self._kill(f"no answer by the run's timeout ({self.stop.timeout:g} s); its process was "
                                 f"killed")
            if self.stop is not None and self.stop.reason == "interrupted" and now - sent > HANG_GRACE:
                raise self._kill(f"no answer {HANG_GRACE:g} s after Ctrl-C; its process was killed")

    def _in_progress(self):
        """The function the worker was making when it stopped answering."""
        index = int.from_bytes(self.progress[:4], "little")
        return self.batch[index] if index < len(self.batch) else None

    def _kill(self, detail):
        self.process.kill()
        self.process.wait()
        self.lost = WorkerLost(TIMED_OUT, detail, self._in_progress())
        self._close_pipes()
        return self.lost

    def _died(self, what):
        code = self.process.wait()
        how = f"died of {_signal_name(code)}" if code < 0 else f"exited with code {code}"
        self.lost = WorkerLost(CRASHED, f"its process {how}", self._in_progress())
        self._close_pipes()
        return self.lost

    def _close_pipes(self):
        for fd in (self.down, self.up):
            try:
                os.close(fd)
            except OSError:
                pass
        self.down = self.up = -1

    def shutdown(self):
        """Ask the worker to exit (it frees nothing the master did not free); kill it after EXIT_WAIT seconds."""
        if self.lost is None:
            payload = pickle.dumps(("exit",))
            try:
                os.write(self.down, len(payload).to_bytes(4, "little") + payload)
            except OSError:
                pass
            self._close_pipes()
            self.lost = WorkerLost(CRASHED, "its process was shut down")
        try:
            self.process.wait(timeout=EXIT_WAIT)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()


class _Forwarders:
    """`dll` of an IsolatedFmu: attribute access gives a forwarder with the raw ctypes function's signature.

    A DEFERRED call returns ok at once and is sent with the next other call. When one of them fails there, that
    next call raises the cosim.errors.Failure of the deferred one, through the instance's check (the status names the
    deferred function, the time is the last communication point or SetTime the instance was given)."""

    def __init__(self, fmu):
        self._fmu = fmu
        self._cache = {}

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        if name not in self._cache:
            self._cache[name] = self._deferred(name) if DEFERRED.match(name) else self._now(name)
        return self._cache[name]

    def _deferred(self, name):
        fmu = self._fmu
        pending = fmu.pending
        timed = name in ("fmi2DoStep", "fmi2SetTime", "fmi3SetTime")

        def defer(handle, *args):
            if fmu.worker.lost is not None:
                return fmu.worker.lost.status
            if timed:
                fmu.time = args[0]
            pending.append((name, encode(args)))
            return 0
        defer.__name__ = name
        return defer

    def _now(self, name):
        fmu = self._fmu
        worker, pending = fmu.worker, fmu.pending
        timed = name == "fmi3DoStep"

        def forward(handle, *args):
            if timed:
                fmu.time = args[0]
            calls = pending[:] + [(name, encode(args))]
            pending.clear()
            try:
                reply = worker.request(("calls", calls), name)
            except WorkerLost as lost:
                if lost.function not in (None, name):      # it died in a deferred call: that one failed
                    fmu.instance.check(lost.function, lost.status, fmu.time)
                return lost.status
            if reply[0] == "deferred":
                deferred, status = calls[reply[1]][0], reply[2]
                fmu.instance.check(deferred, status, fmu.time)   # raises cosim.errors.Failure
            write_back(args, reply[2])
            return reply[1]
        forward.__name__ = name
        return forward


class IsolatedFmu:
    """What cosim.instance.Instance holds in place of fmpy's FMU object for an isolated component."""

    def __init__(self, instance, unzip, stop):
        component = instance.component
        md = component.info.model_description
        version = component.info.fmi_version
        interface = "model_exchange" if instance.model_exchange else "co_simulation"
        identifier = (md.modelExchange if instance.model_exchange else md.coSimulation).modelIdentifier
        guid = md.guid if version == 2 else md.instantiationToken
        self.instance = instance
        self.pending = []       # deferred calls not sent yet
        self.time = None        # the last communication point (or SetTime), for the error of a deferred call
        self.worker = Worker(component.name, stop, instance._record)
        self.dll = _Forwarders(self)
        self.component = 0      # the handle the master passes; the worker uses its own
        self.worker.post(("load", version, interface, guid, str(unzip), identifier, component.name), "load")

    def call_now(self, name):
        """The forwarder of `name` that sends at once (with the calls deferred before it), never deferred."""
        return self.dll._now(name)

    def instantiate(self):
        self.worker.request(("instantiate",), "instantiate")

    def shutdown(self):
        self.pending.clear()
        self.worker.shutdown()


class ChildLost(Exception):
    """call_out_of_process: the child process died (status CRASHED) or was killed at the timeout (TIMED_OUT)."""

    def __init__(self, status, detail):
        self.status, self.detail = status, detail
        super().__init__(detail)


def call_out_of_process(function, *args, timeout=None):
    """function(*args) in a forked child process; its result (or the exception it raised) is pickled back.

    The whole call runs out of process, the FMUs it loads included, so a crash ends the child only and a hang
    is killed at `timeout` seconds: both raise ChildLost. Used by `certify --timeout/--isolate`, one child per
    reference case. Call it from a process without other threads (os.fork)."""
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:                                   # the child: never returns into the caller's code
        os.close(read_fd)
        import faulthandler
        faulthandler.disable()                     # the parent reports the signal; no second report on stderr
        try:
            try:
                outcome = ("ok", function(*args))
            except BaseException as e:             # noqa: BLE001 - handed to the parent as it is
                outcome = ("raised", e)
            try:
                data = pickle.dumps(outcome)
            except Exception as e:
                data = pickle.dumps(("raised", RuntimeError(f"unpicklable result: {e}")))
            view = memoryview(data)
            while view:
                view = view[os.write(write_fd, view):]
        finally:
            os._exit(0)
    os.close(write_fd)
    deadline = None if timeout is None else clock.monotonic() + timeout
    poller = select.poll()
    poller.register(read_fd, select.POLLIN | select.POLLHUP)
    chunks = []
    try:
        while True:
            wait = None if deadline is None else max(0.0, deadline - clock.monotonic()) * 1000.0
            if not poller.poll(wait):
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
                raise ChildLost(TIMED_OUT, f"did not finish within the timeout ({timeout:g} s); its process was "
                                           f"killed")
            chunk = os.read(read_fd, 1 << 16)
            if not chunk:
                break
            chunks.append(chunk)
    except BaseException:
        try:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
        except (ProcessLookupError, ChildProcessError):
            pass
        raise
    finally:
        os.close(read_fd)
    _, status = os.waitpid(pid, 0)
    if not chunks:
        code = os.waitstatus_to_exitcode(status)
        how = f"died of {_signal_name(code)}" if code < 0 else f"exited with code {code}"
        raise ChildLost(CRASHED, f"its process {how}")
    kind, value = pickle.loads(b"".join(chunks))
    if kind == "raised":
        raise value
    return value
