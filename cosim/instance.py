"""One FMU instance: loading, instantiation with captured logging, raw FMI calls and the lifecycle.

Instance wraps fmpy's FMU2Slave / FMU3Slave (Co-Simulation) or FMU2Model / FMU3Model (Model Exchange) and exposes
the raw ctypes FMI functions the exchange and the algorithms call. A failed call raises cosim.errors.Failure.
"""
from collections import deque
from ctypes import POINTER, byref, c_bool, c_char_p, c_double, c_float, c_int, c_size_t, c_uint, c_void_p, cast
from ctypes import c_int8, c_int16, c_int32, c_int64, c_uint8, c_uint16, c_uint32, c_uint64

from fmpy.fmi2 import FMU2Model, FMU2Slave
from fmpy.fmi3 import FMU3Model, FMU3ScheduledExecution, FMU3Slave

from . import loaded
from .errors import Failure, Status
from .fmu import type_family

# the master's pseudo statuses (cosim.errors.Status), by their short names
TERMINATED, EARLY_RETURN, TIMED_OUT, CRASHED = Status.TERMINATED, Status.EARLY_RETURN, Status.TIMED_OUT, Status.CRASHED
FMI2_LAST_SUCCESSFUL_TIME, FMI2_TERMINATED = 2, 3   # fmi2StatusKind
FREE_AFTER_FATAL = False  # see Instance.close

FMI2_ACCESS = {"float": ("Real", c_double), "int": ("Integer", c_int), "enum": ("Integer", c_int),
               "bool": ("Boolean", c_int), "string": ("String", c_char_p)}
FMI3_ACCESS = {"Float64": ("Float64", c_double), "Float32": ("Float32", c_float), "Int8": ("Int8", c_int8),
               "UInt8": ("UInt8", c_uint8), "Int16": ("Int16", c_int16), "UInt16": ("UInt16", c_uint16),
               "Int32": ("Int32", c_int32), "UInt32": ("UInt32", c_uint32), "Int64": ("Int64", c_int64),
               "UInt64": ("UInt64", c_uint64), "Enumeration": ("Int64", c_int64), "Boolean": ("Boolean", c_bool),
               "String": ("String", c_char_p), "Binary": ("Binary", c_void_p), "Clock": ("Clock", c_bool)}


FmiFailure = Failure   # the former name of cosim.errors.Failure, kept for importers


def access(info, var):
    """(FMI access type name, ctype) used to get/set `var`."""
    v = info.variables[var]   # an array element's name gives its array's variable
    if info.fmi_version == 2:
        return FMI2_ACCESS[type_family(v.type)]
    return FMI3_ACCESS[v.type]


class Instance:
    """One FMU instance: the fmpy object, its raw FMI functions and the captured log messages."""

    def __init__(self, component, stop=None):
        self.component = component
        self.name = component.name
        info = component.info
        md = info.model_description
        self.info = info
        self.version = info.fmi_version
        self.prefix = f"fmi{self.version}"
        self.interface = getattr(component, "interface", "co_simulation")
        self.model_exchange = self.interface == "model_exchange"
        self.scheduled = self.interface == "scheduled_execution"   # FMI 3 Scheduled Execution
        # FMI 3 Co-Simulation with clocks: instantiated with eventModeUsed, doStep may ask for event handling
        self.clocked = self.interface == "co_simulation" and bool(getattr(component, "clocked", False))
        self.event_pending = False
        self.log = deque(maxlen=200)
        self.dead = False      # after fatal only freeInstance is allowed
        self.failed = False    # after error: no terminate
        self.failure = None    # the first FmiFailure of a discard, error or fatal status
        self.instantiated = False
        self.mode = None       # FMI state reached: 'instantiated', 'initialization', 'step'
        self.log_token = None
        self.terminated_at = None   # FMI 3: lastSuccessfulTime of the doStep that ended the simulation
        self.unzip = None
        self.fmu = None
        self.isolated = bool(getattr(component, "isolate", False))
        try:
            self.unzip = loaded.extracted(component.path)  # once per process: the binary is loaded once
            if self.isolated:   # a worker process loads the binary (cosim.isolation)
                from .isolation import IsolatedFmu, WorkerLost
                try:
                    self.fmu = IsolatedFmu(self, self.unzip, stop)
                except WorkerLost as lost:
                    raise Failure(self.name, "load", lost.status, message=lost.detail, instance=self) from None
                return
            if self.model_exchange:
                cls, identifier = (FMU2Model, FMU3Model)[self.version - 2], md.modelExchange.modelIdentifier
            elif self.scheduled:
                cls, identifier = FMU3ScheduledExecution, md.scheduledExecution.modelIdentifier
            else:
                cls, identifier = (FMU2Slave, FMU3Slave)[self.version - 2], md.coSimulation.modelIdentifier
            self.fmu = cls(guid=md.guid, unzipDirectory=self.unzip, modelIdentifier=identifier,
                           instanceName=component.name)
        except Failure:
            raise
        except Exception as e:
            raise Failure(self.name, "load", Status.ERROR, message=str(e), instance=self) from None

    # logging ---------------------------------------------------------------------------------------------------
    def _record(self, status, category, message):
        text = message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message)
        cat = category.decode("utf-8", "replace") if isinstance(category, bytes) else str(category or "")
        self.log.append((int(status), cat, text.strip()))

    def errors(self, count=3):
        """The last `count` log messages with status >= error."""
        return [m for s, _, m in self.log if s >= 3][-count:]

    # lifecycle -------------------------------------------------------------------------------------------------
    def instantiate(self):
        """Instantiate with logging on; every log message lands in self.log (the last 200 are kept)."""
        try:
            if self.isolated:
                self.fmu.instantiate()
            elif self.version == 2:
                callbacks, self.log_token = loaded.fmi2_callbacks(self._record)  # this instance's messages only
                self._callbacks = callbacks  # keep alive
                self.fmu.instantiate(callbacks=callbacks, loggingOn=True)
            elif self.scheduled:
                self._instantiate_scheduled()
            else:
                options = {"eventModeUsed": True} if self.clocked else {}
                self.fmu.instantiate(loggingOn=True, logMessage=lambda env, status, category, message:
                                     self._record(status, category, message), **options)
        except Exception as e:
            status, detail = getattr(e, "status", Status.ERROR), getattr(e, "detail", None) or str(e)
            raise Failure(self.name, f"{self.prefix}Instantiate", status, message=detail, instance=self) from None
        self.handle = self.fmu.component
        self.instantiated = True
        self.mode = "instantiated"

    def _instantiate_scheduled(self):
        """fmi3InstantiateScheduledExecution with this instance's log; the master reads the output clocks after
        each activation, so clockUpdate has nothing to do; one thread: no preemption to lock."""
        from fmpy.fmi3 import (fmi3ClockUpdateCallback, fmi3InstanceEnvironment, fmi3LockPreemptionCallback,
                               fmi3LogMessageCallback, fmi3UnlockPreemptionCallback)
        import os
        fmu = self.fmu
        self._callbacks = (fmi3LogMessageCallback(lambda env, status, category, message:
                                                  self._record(status, category, message)),
                           fmi3ClockUpdateCallback(lambda env: None), fmi3LockPreemptionCallback(lambda: None),
                           fmi3UnlockPreemptionCallback(lambda: None))
        resources = os.path.join(fmu.unzipDirectory, "resources") + os.path.sep
        fmu.component = fmu.fmi3InstantiateScheduledExecution(fmu.instanceName.encode("utf-8"),
                                                               fmu.guid.encode("utf-8"), resources.encode("utf-8"),
                                                               False, True, fmi3InstanceEnvironment(),
                                                               *self._callbacks)
        if not fmu.component:
            raise RuntimeError("fmi3InstantiateScheduledExecution returned NULL")

    def set_intervals(self, intervals, t=None):
        """fmi3SetIntervalDecimal for {clock value reference: interval} (fixed clocks, in initialization mode)."""
        n = len(intervals)
        vr = (c_uint * n)(*intervals)
        values = (c_double * n)(*intervals.values())
        self.check("fmi3SetIntervalDecimal", self.raw("fmi3SetIntervalDecimal")(self.handle, vr, n, values), t)

    def raw(self, name):
        """The raw ctypes FMI function `name` (argtypes set by fmpy)."""
        return getattr(self.fmu.dll, name)

    def check(self, function, status, t=None):
        """Raise cosim.errors.Failure for discard, error, fatal or a pseudo status."""
        if status > Status.WARNING:
            if status >= Status.FATAL:
                self.dead = True
            elif status == Status.ERROR:
                self.failed = True
            detail = self.fmu.worker.lost.detail if status in (TIMED_OUT, CRASHED) and self.isolated else None
            failure = Failure(self.name, function, status, t, detail, instance=self)
            if self.failure is None:
                self.failure = failure
            raise failure

    def set_values(self, values, t=None):
        """Set {variable: typed value} (parameters, start values, events; an array's value is the list of its
        values): one call per access type."""
        groups = {}
        for var, value in values.items():
            groups.setdefault(access(self.info, var), []).append((self.info.variables[var].valueReference, value))
        for (kind, ctype), items in groups.items():
            nvr = len(items)
            vrs = (c_uint * nvr)(*[vr for vr, _ in items])
            flat = [x for _, v in items for x in (v if isinstance(v, list) else [v])]
            n = len(flat)
            name = f"{self.prefix}Set{kind}"
            if kind == "Binary":
                data = [bytes(v) for v in flat]
                keep = [c_char_p(d) for d in data]
                args = (self.handle, vrs, nvr, (c_size_t * n)(*map(len, data)),
                        (POINTER(c_uint8) * n)(*[cast(k, POINTER(c_uint8)) for k in keep]), n)
            else:
                vals = [v.encode("utf-8") if isinstance(v, str) else v for v in flat]
                args = (self.handle, vrs, nvr, (ctype * n)(*vals)) + ((n,) if self.version == 3 else ())
            setter = self.fmu.call_now(name) if self.isolated else self.raw(name)   # answered now, not deferred
            self.check(name, setter(*args), t)

    def configure(self, values, t=None):
        """Set structural parameters in configuration mode (FMI 3): enter it, set them, exit it."""
        self.check("fmi3EnterConfigurationMode", self.raw("fmi3EnterConfigurationMode")(self.handle), t)
        self.set_values(values, t)
        self.check("fmi3ExitConfigurationMode", self.raw("fmi3ExitConfigurationMode")(self.handle), t)

    def setup(self, start, stop, t=None):
        """setupExperiment (FMI 2) and enterInitializationMode."""
        if self.version == 2:
            self.check("fmi2SetupExperiment", self.raw("fmi2SetupExperiment")(self.handle, 0, 0.0, start, 1, stop), t)
            self.check("fmi2EnterInitializationMode", self.raw("fmi2EnterInitializationMode")(self.handle), t)
        else:
            self.check("fmi3EnterInitializationMode",
                       self.raw("fmi3EnterInitializationMode")(self.handle, False, 0.0, start, True, stop), t)
        self.mode = "initialization"

    def exit_initialization(self, t=None):
        name = f"{self.prefix}ExitInitializationMode"
        self.check(name, self.raw(name)(self.handle), t)
        self.mode = "step"   # step mode (CS), or event/continuous-time mode (ME): Terminate is allowed

    def stepper(self, h, rollback=False, last=None):
        """A function t -> status doing one doStep from t (raw call) of size h, or of size h[0] read at each
        call when h is a one-element list (variable steps, cosim.step_control). rollback: the master may set an
        earlier FMU state afterwards (noSetFMUStatePriorToCurrentPoint is then false). last: (t_last, h_last),
        a shorter last step from t_last (a stop off the step grid)."""
        handle = self.handle
        final = 0 if rollback else 1
        if self.scheduled:   # no doStep: its partitions run at their clocks' ticks (cosim.clocks)
            return lambda t: 0
        if self.clocked:
            return self._stepper3(lambda t: h, bool(final), clocked=True)
        if last is not None:
            t_last, h_last = last
            if self.version == 2:
                do2 = self.raw("fmi2DoStep")
                return lambda t: do2(handle, t, h_last if t >= t_last else h, final)
            step3 = self._stepper3(lambda t: h_last if t >= t_last else h, bool(final))
            return step3
        if isinstance(h, list):
            size = h
            if self.version == 2:
                do2 = self.raw("fmi2DoStep")
                return lambda t: do2(handle, t, size[0], final)
            return self._stepper3(lambda t: size[0], bool(final))
        if self.version == 2:
            do = self.raw("fmi2DoStep")
            return lambda t: do(handle, t, h, final)
        return self._stepper3(lambda t: h, bool(final))

    def _stepper3(self, size, final, clocked=False):
        """The FMI 3 doStep from t of size size(t); clocked: it keeps eventHandlingNeeded in event_pending."""
        handle = self.handle
        do = self.raw("fmi3DoStep")
        event, terminate, early, last = c_bool(), c_bool(), c_bool(), c_double()
        refs = (byref(event), byref(terminate), byref(early), byref(last))
        a, b, c, d = refs

        def step(t):
            status = do(handle, t, size(t), final, a, b, c, d)
            if clocked and event.value:
                self.event_pending = True
            if terminate.value and status <= Status.DISCARD:   # an FMU that ends the simulation may also say discard
                self.terminated_at = last.value
                return TERMINATED
            if early.value and status <= Status.WARNING:   # instantiated with earlyReturnAllowed false
                return EARLY_RETURN
            return status
        return step

    def termination(self, t, h):
        """After a doStep from t of size h that returned discard, or TERMINATED: the time the FMU ended the
        simulation (FMI 2: fmi2Terminated is true; its fmi2LastSuccessfulTime), or None when it did not, or when
        the last message it logged has status discard or worse (then the step failed)."""
        if self.log and self.log[-1][0] >= 2:
            return None   # it explained the step with a discard or error message: a failed step (pythonfmu, for
            # one, reports fmi2Terminated after every discarded step)
        if self.version == 3:
            at = self.terminated_at
        else:
            flag, at = c_int(), c_double()
            try:
                if self.raw("fmi2GetBooleanStatus")(self.handle, FMI2_TERMINATED, byref(flag)) != 0 or not flag.value:
                    return None
                if self.raw("fmi2GetRealStatus")(self.handle, FMI2_LAST_SUCCESSFUL_TIME, byref(at)) != 0:
                    at = c_double(t + h)
            except Exception:       # an FMU without the status functions (fmpy finds them all, stubs may fail)
                return None
            at = at.value
        if at is None or not t <= at <= t + h * (1 + 1e-9):
            at = t + h              # no usable time given: the end of the step
        return at

    def close(self):
        """Terminate (when its state allows) and free the instance.

        Terminate is called only after initialization and only when no call returned error or fatal: FMI allows
        it neither in the instantiated state nor in initialization mode nor after an error. After fatal, FMI
        allows freeInstance only. With FREE_AFTER_FATAL off (the default) a dead instance is left allocated:
        freeing a pythonfmu 0.7 instance after fatal corrupts the Python process, and nothing else may be called
        on it. The shared library stays loaded and its extracted folder stays for the life of the process
        (cosim.loaded): unloading a pythonfmu binary and exiting later corrupted the heap ("corrupted
        double-linked list"), and reloading one crashed.
        """
        if self.isolated and self.fmu is not None and (self.dead or self.fmu.worker.lost is not None):
            self.fmu.shutdown()    # the worker is gone, or its FMU is dead: nothing to terminate or free
            return
        if self.dead and not FREE_AFTER_FATAL:
            return
        try:
            if self.instantiated:
                if self.mode == "step" and not self.dead and not self.failed:
                    try:
                        self.raw(f"{self.prefix}Terminate")(self.handle)
                    except Exception:
                        pass
                self.raw(f"{self.prefix}FreeInstance")(self.handle)
        except Exception:
            pass
        finally:
            self.instantiated = False
            if self.log_token is not None:
                loaded.release(self.log_token)
            if self.isolated and self.fmu is not None:
                self.fmu.shutdown()


def failure_text(failure, t):
    """The error text of a failed run: who, which call, what status, when, and the FMU's last error messages."""
    inst = failure.instance
    when = f" at t = {t:.6g}" if t is not None else ""
    if inst is None:   # not an FMI call: `function` names what failed, `detail` says how
        return f"{failure.function}{when}: {failure.message}"
    text = f"{inst.name}: {failure.function} returned {failure.status.text}{when}"
    if failure.status in (TIMED_OUT, CRASHED):   # an isolated FMU's process: the message says what happened
        verb = "did not return" if failure.status == TIMED_OUT else "crashed"
        return f"{inst.name}: {failure.function} {verb}{when}: {failure.message}" + _log_text(inst)
    if failure.message:
        text += f" ({failure.message})"
    return text + _log_text(inst)


def _log_text(inst):
    messages = inst.errors()
    if messages:
        return "; FMU log: " + " | ".join(m.replace("\n", " ")[-300:] for m in messages)
    return ""
