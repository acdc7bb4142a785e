"""The fixed-step co-simulation master on fmpy's FMU2Slave / FMU3Slave.

simulate(plan) instantiates every FMU, sets parameters and start values, initializes them (propagating
connected outputs to inputs until they settle), then steps them with Jacobi or Gauss-Seidel.

Exchange is done on one float64 array, the *store*: slot 0 is time, then every FMU's read variables, the input
signals and constant slots, all in the FMUs' units; results are recorded in the plan's boundary units (a
contract's, for a block). Per step and FMU there is one raw get and one raw set call per variable type
(Real only, in the usual case), into preallocated ctypes buffers; input values are gathered from the store
with np.take and unit-converted with one multiply/add when needed. Time is t = t0 + n h for tick n.
"""
import ctypes
import sys
import time as clock
from collections import deque
from ctypes import byref, c_bool, c_char_p, c_double, c_float, c_int, c_uint
from ctypes import c_int8, c_int16, c_int32, c_int64, c_uint8, c_uint16, c_uint32, c_uint64

import numpy as np
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from . import loaded
from .fmu import type_family
from .metrics import compute_metrics
from .plan import record_rows
from .pacing import make_pacer
from .results import Result

STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")
TERMINATED = 100          # pseudo status: an FMI 3 FMU asked to terminate the simulation
LIMIT = "<run.abort_above>"  # pseudo component of a failure: a recorded value left the allowed range
FINITE = sys.float_info.max  # the bound without run.abort_above: a recorded nan or inf fails the run
SIGNAL_CHUNK = 4096       # input signals are evaluated for this many ticks at a time
FREE_AFTER_FATAL = False  # see Instance.close

FMI2_ACCESS = {"float": ("Real", c_double), "int": ("Integer", c_int), "enum": ("Integer", c_int),
               "bool": ("Boolean", c_int), "string": ("String", c_char_p)}
FMI3_ACCESS = {"Float64": ("Float64", c_double), "Float32": ("Float32", c_float), "Int8": ("Int8", c_int8),
               "UInt8": ("UInt8", c_uint8), "Int16": ("Int16", c_int16), "UInt16": ("UInt16", c_uint16),
               "Int32": ("Int32", c_int32), "UInt32": ("UInt32", c_uint32), "Int64": ("Int64", c_int64),
               "UInt64": ("UInt64", c_uint64), "Enumeration": ("Int64", c_int64), "Boolean": ("Boolean", c_bool),
               "String": ("String", c_char_p)}


class FmiFailure(Exception):
    """An FMI call returned discard, error or fatal (or fmpy raised while loading/instantiating)."""

    def __init__(self, instance, function, status, time=None, detail=None):
        self.instance, self.function, self.status, self.time, self.detail = instance, function, status, time, detail
        super().__init__(function)


def access(info, var):
    """(FMI access type name, ctype) used to get/set `var`."""
    v = info.variables[var]
    if info.fmi_version == 2:
        return FMI2_ACCESS[type_family(v.type)]
    return FMI3_ACCESS[v.type]


def _start_float(v):
    """A variable's start value as float (0.0 if none)."""
    if v.start is None:
        return 0.0
    if v.start in ("true", "false"):
        return 1.0 if v.start == "true" else 0.0
    try:
        return float(v.start)
    except ValueError:
        return 0.0


class Instance:
    """One FMU instance: the fmpy object, its raw FMI functions and the captured log messages."""

    def __init__(self, component):
        self.component = component
        self.name = component.name
        info = component.info
        md = info.model_description
        self.info = info
        self.version = info.fmi_version
        self.prefix = f"fmi{self.version}"
        self.log = deque(maxlen=200)
        self.dead = False      # after fatal only freeInstance is allowed
        self.failed = False    # after error: no terminate
        self.instantiated = False
        self.mode = None       # FMI state reached: 'instantiated', 'initialization', 'step'
        self.log_token = None
        self.unzip = None
        self.fmu = None
        try:
            self.unzip = loaded.extracted(component.path)  # once per process: the binary is loaded once
            cls = FMU2Slave if self.version == 2 else FMU3Slave
            self.fmu = cls(guid=md.guid, unzipDirectory=self.unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                           instanceName=component.name)
        except Exception as e:
            raise FmiFailure(self, "load", 3, detail=str(e)) from None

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
            if self.version == 2:
                callbacks, self.log_token = loaded.fmi2_callbacks(self._record)  # this instance's messages only
                self._callbacks = callbacks  # keep alive
                self.fmu.instantiate(callbacks=callbacks, loggingOn=True)
            else:
                self.fmu.instantiate(loggingOn=True, logMessage=lambda env, status, category, message:
                                     self._record(status, category, message))
        except Exception as e:
            raise FmiFailure(self, f"{self.prefix}Instantiate", 3, detail=str(e)) from None
        self.handle = self.fmu.component
        self.instantiated = True
        self.mode = "instantiated"

    def raw(self, name):
        """The raw ctypes FMI function `name` (argtypes set by fmpy)."""
        return getattr(self.fmu.dll, name)

    def check(self, function, status, t=None):
        """Raise FmiFailure for discard/error/fatal."""
        if status > 1:
            if status >= 4:
                self.dead = True
            elif status == 3:
                self.failed = True
            raise FmiFailure(self, function, status, t)

    def set_values(self, values, t=None):
        """Set {variable: typed value} (parameters, start values, events): one call per access type."""
        groups = {}
        for var, value in values.items():
            groups.setdefault(access(self.info, var), []).append((self.info.variables[var].valueReference, value))
        for (kind, ctype), items in groups.items():
            n = len(items)
            vrs = (c_uint * n)(*[vr for vr, _ in items])
            vals = [v.encode("utf-8") if isinstance(v, str) else v for _, v in items]
            buf = (ctype * n)(*vals)
            name = f"{self.prefix}Set{kind}"
            args = (self.handle, vrs, n, buf) + ((n,) if self.version == 3 else ())
            self.check(name, self.raw(name)(*args), t)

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
        self.mode = "step"

    def stepper(self, h):
        """A function t -> status doing one doStep of size h from t (raw call)."""
        handle = self.handle
        if self.version == 2:
            do = self.raw("fmi2DoStep")
            return lambda t: do(handle, t, h, 1)
        do = self.raw("fmi3DoStep")
        event, terminate, early, last = c_bool(), c_bool(), c_bool(), c_double()
        refs = (byref(event), byref(terminate), byref(early), byref(last))
        a, b, c, d = refs

        def step(t):
            status = do(handle, t, h, True, a, b, c, d)
            if terminate.value and status <= 1:
                return TERMINATED
            return status
        return step

    def close(self):
        """Terminate (when its state allows) and free the instance.

        Terminate is called only in step mode and only when no call returned error or fatal: FMI allows it
        neither in the instantiated state nor in initialization mode nor after an error. After fatal, FMI allows
        freeInstance only. With FREE_AFTER_FATAL off (the default) a dead instance is left allocated: freeing a
        pythonfmu 0.7 instance after fatal corrupts the Python process, and nothing else may be called on it.
        The shared library stays loaded and its extracted folder stays for the life of the process
        (cosim.loaded): unloading a pythonfmu binary and exiting later corrupted the heap ("corrupted
        double-linked list"), and reloading one crashed.
        """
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


# --- exchange buffers --------------------------------------------------------------------------------------------

class _Inputs:
    """The inputs of one access type of one instance: value references, sources in the store, conversion."""

    def __init__(self, ctype, entries):
        n = len(entries)
        self.n = n
        self.ctype = ctype
        self.vr = (c_uint * n)(*[e[0] for e in entries])
        self.src = np.array([e[1] for e in entries], dtype=np.intp)
        self.scale = np.array([e[2] for e in entries], dtype=float)
        self.offset = np.array([e[3] for e in entries], dtype=float)
        self.convert = bool(np.any(self.scale != 1.0) or np.any(self.offset != 0.0))
        self.buffer = (ctype * n)()
        self.values = np.ctypeslib.as_array(self.buffer) if ctype is not c_bool else \
            np.frombuffer(self.buffer, dtype=np.bool_)
        self.tmp = self.values if ctype is c_double else np.zeros(n)


def _setter(fn, handle, inputs, store, fmi3):
    """A function t -> status that gathers, converts and sets one access type's inputs with one raw call."""
    take, multiply, add, copyto, rint = np.take, np.multiply, np.add, np.copyto, np.rint
    vr, n, buf, src, scale, offset, tmp, values = (inputs.vr, inputs.n, inputs.buffer, inputs.src, inputs.scale,
                                                   inputs.offset, inputs.tmp, inputs.values)
    convert = inputs.convert
    direct = inputs.ctype is c_double
    extra = (n,) if fmi3 else ()
    if direct and not convert and not fmi3:
        def set_inputs(t):
            take(store, src, out=buf_view, mode="clip")
            return fn(handle, vr, n, buf)
        buf_view = values
        return set_inputs

    def set_inputs(t):
        take(store, src, out=tmp, mode="clip")
        if convert:
            multiply(tmp, scale, out=tmp)
            add(tmp, offset, out=tmp)
        if not direct:
            rint(tmp, out=tmp)
            copyto(values, tmp, casting="unsafe")
        return fn(handle, vr, n, buf, *extra)
    return set_inputs


def _getter(fn, handle, vrs, ctype, store, first, fmi3):
    """A function t -> status reading variables of one access type into store[first:first+n] with one raw call."""
    n = len(vrs)
    vr = (c_uint * n)(*vrs)
    extra = (n,) if fmi3 else ()
    if ctype is c_double:
        buf = (c_double * n).from_buffer(store, first * 8)  # the FMU writes straight into the store
        if fmi3:
            return lambda t: fn(handle, vr, n, buf, n)
        return lambda t: fn(handle, vr, n, buf)
    buf = (ctype * n)()
    values = np.ctypeslib.as_array(buf) if ctype is not c_bool else np.frombuffer(buf, dtype=np.bool_)
    view = store[first:first + n]
    copyto = np.copyto

    def get_values(t):
        status = fn(handle, vr, n, buf, *extra)
        copyto(view, values, casting="unsafe")
        return status
    return get_values


def _chain(functions):
    """One function t -> worst status calling all `functions`, or the only one."""
    functions = tuple(functions)
    if len(functions) == 1:
        return functions[0]
    if not functions:
        return lambda t: 0

    def chained(t):
        worst = 0
        for f in functions:
            s = f(t)
            if s > worst:
                worst = s
        return worst
    return chained


class _Layout:
    """Slots of the store and the per-instance exchange functions for a plan."""

    def __init__(self, plan, instances):
        comps = plan.components
        self.slot = {}                  # (component, variable) -> slot of a read variable
        n = 1                           # slot 0 = time
        links_to = {l.to: l for l in plan.links}
        reads = {name: [] for name in comps}   # per component: connected sources first, then recorded-only
        for l in plan.links:
            if l.source and l.source[1] not in reads[l.source[0]]:
                reads[l.source[0]].append(l.source[1])
        connected = {name: set(variables) for name, variables in reads.items()}
        for _, c, v in plan.outputs:
            if comps[c].info.variables[v].causality != "input" and v not in reads[c]:
                reads[c].append(v)
        read_groups = {}
        for name, variables in reads.items():
            groups = {}
            for v in variables:
                groups.setdefault(access(comps[name].info, v), []).append(v)
            read_groups[name] = groups
            for group in groups.values():
                for v in group:
                    self.slot[(name, v)] = n
                    n += 1
        self.signals = [l for l in plan.links if l.signal is not None]
        self.signal_first = n
        n += len(self.signals)
        # constant slots: inputs overridden by events or recorded without a driver
        self.constant = {}
        wanted = [(e.component, e.variable) for e in plan.events if e.kind == "input"]
        wanted += [(c, v) for _, c, v in plan.outputs
                   if comps[c].info.variables[v].causality == "input" and (c, v) not in links_to]
        for cv in wanted:
            if cv not in self.constant:
                self.constant[cv] = n
                n += 1
        self.store = np.zeros(n)
        for (c, v), s in self.constant.items():
            self.store[s] = _start_float(comps[c].info.variables[v])

        # inputs each instance sets every step
        self.inputs = {}                # (component, variable) -> (_Inputs, index)
        signal_slot = {id(l): self.signal_first + i for i, l in enumerate(self.signals)}
        self.setters, self.getters, self.record_getters, self.steppers, self.names = {}, {}, {}, {}, {}
        for inst in instances:
            name = inst.name
            entries = {}
            for l in plan.links:
                if l.to[0] == name:
                    src = self.slot[l.source] if l.source else signal_slot[id(l)]
                    scale, offset = (l.scale, l.offset) if l.source else (1.0, 0.0)
                    entries.setdefault(access(inst.info, l.to[1]), []).append((l.to[1], src, scale, offset))
            for (c, v), s in self.constant.items():
                if c == name and (c, v) not in links_to and any(e.variable == v and e.component == c for e in plan.events):
                    entries.setdefault(access(inst.info, v), []).append((v, s, 1.0, 0.0))
            fmi3 = inst.version == 3
            setters = []
            for (kind, ctype), items in entries.items():
                vrs = [(inst.info.variables[v].valueReference, s, k, o) for v, s, k, o in items]
                inputs = _Inputs(ctype, vrs)
                for i, (v, _, _, _) in enumerate(items):
                    self.inputs[(name, v)] = (inputs, i)
                setters.append(_setter(inst.raw(f"{inst.prefix}Set{kind}"), inst.handle, inputs, self.store, fmi3))
            # every step: the connected sources; before a recorded tick: all read variables (one call too)
            getters, record_getters = [], []
            for (kind, ctype), variables in read_groups[name].items():
                vrs = [inst.info.variables[v].valueReference for v in variables]
                first = self.slot[(name, variables[0])]
                fn = inst.raw(f"{inst.prefix}Get{kind}")
                record_getters.append(_getter(fn, inst.handle, vrs, ctype, self.store, first, fmi3))
                wired = [vr for v, vr in zip(variables, vrs) if v in connected[name]]
                if wired:
                    getters.append(_getter(fn, inst.handle, wired, ctype, self.store, first, fmi3))
            self.setters[name] = _chain(setters)
            self.getters[name] = _chain(getters)
            self.record_getters[name] = _chain(record_getters)
            self.names[(name, "set")] = inst.prefix + "Set" + "/".join(k for k, _ in entries)
            self.names[(name, "get")] = inst.prefix + "Get" + "/".join(k for k, _ in read_groups[name])
            self.steppers[name] = inst.stepper(plan.step)

        # recording: column j = store[src] * scale + offset, in the plan's boundary unit; column 0 is time
        rec = [(0, 1.0, 0.0)]
        self.recorded_input = {}
        self.record_boundary = {}
        for j, (_, c, v) in enumerate(plan.outputs, start=1):
            k, o = self.record_boundary[(c, v)] = plan.boundary(c, v)
            if (c, v) in self.slot:
                rec.append((self.slot[(c, v)], k, o))
            elif (c, v) in links_to:
                l = links_to[(c, v)]
                rec.append((self.slot[l.source], k * l.scale, k * l.offset + o) if l.source else
                           (signal_slot[id(l)], k, o))
                self.recorded_input[(c, v)] = j
            else:
                rec.append((self.constant[(c, v)], k, o))
                self.recorded_input[(c, v)] = j
        self.rec_src = np.array([r[0] for r in rec], dtype=np.intp)
        self.rec_scale = np.array([r[1] for r in rec])
        self.rec_offset = np.array([r[2] for r in rec])
        self.rec_tmp = np.zeros(len(rec))

    def override_input(self, component, variable, value):
        """An event: the input takes `value` from now on (source becomes its constant slot)."""
        s = self.constant[(component, variable)]
        self.store[s] = float(value)
        inputs, i = self.inputs[(component, variable)]
        inputs.src[i], inputs.scale[i], inputs.offset[i] = s, 1.0, 0.0
        j = self.recorded_input.get((component, variable))
        if j is not None:
            self.rec_src[j] = s
            self.rec_scale[j], self.rec_offset[j] = self.record_boundary[(component, variable)]


# --- the run --------------------------------------------------------------------------------------------------

def _failure_text(failure, t):
    inst = failure.instance
    when = f" at t = {t:.6g}" if t is not None else ""
    status = STATUS[failure.status] if 0 <= failure.status < len(STATUS) else str(failure.status)
    text = f"{inst.name}: {failure.function} returned {status}{when}"
    if failure.detail:
        text += f" ({failure.detail})"
    messages = inst.errors()
    if messages:
        text += "; FMU log: " + " | ".join(m.replace("\n", " ")[-300:] for m in messages)
    return text


def simulate(plan, progress=None):
    """Run a checked Plan; returns a cosim.results.Result (status 'ok', 'failed' or 'terminated').

    progress: optional callable(fraction, t) called about 200 times during the run.
    An FMU failure (discard, error, fatal) stops the run; rows recorded so far are kept.
    """
    wall0 = clock.perf_counter()
    columns = [c for c, _, _ in plan.outputs]
    rows = np.zeros((record_rows(plan.steps, plan.every), len(columns) + 1))
    instances = []
    row = 0
    steps_done = 0
    loop_time = 0.0
    status, error = "ok", None
    warnings = list(plan.warnings)
    t_now = plan.start
    pacer = None
    try:
        for name in plan.components:
            instances.append(Instance(plan.components[name]))
        by_name = {i.name: i for i in instances}
        for inst in instances:
            inst.instantiate()
            values = dict(inst.component.start)
            values.update(inst.component.parameters)
            if values:
                inst.set_values(values, plan.start)
        layout = _Layout(plan, instances)
        for inst in instances:
            inst.setup(plan.start, plan.stop, plan.start)
        warning = _initialize(plan, instances, layout)
        if warning:
            warnings.append(warning)
        for inst in instances:
            inst.exit_initialization(plan.start)
        for inst in instances:
            inst.check(layout.names[(inst.name, "get")], layout.record_getters[inst.name](plan.start), plan.start)
        loop0 = clock.perf_counter()
        pacer = make_pacer(plan)
        row, steps_done, failure = _loop(plan, by_name, layout, rows, progress, pacer)
        loop_time = clock.perf_counter() - loop0
        t_now = plan.start + steps_done * plan.step
        if failure is not None:
            who, function, code = failure
            if who == LIMIT:
                status = "failed"
                value = rows[row - 1, 1 + function]
                where = f"{columns[function]} = {value:.6g} at t = {rows[row - 1, 0]:.6g}"
                error = (f"{where}: magnitude above run.abort_above = {plan.abort_above:g} (the run diverged)"
                         if np.isfinite(value) else f"{where}: not a finite number (the run diverged or an FMU "
                                                     f"returned it)")
            elif code == TERMINATED:
                status = "terminated"
                error = f"{who}: the FMU asked to terminate at t = {t_now + plan.step:.6g}"
            else:
                try:
                    by_name[who].check(function, code, t_now)
                except FmiFailure as f:
                    status, error = "failed", _failure_text(f, t_now)
    except FmiFailure as f:
        status, error = "failed", _failure_text(f, f.time)
    finally:
        for inst in reversed(instances):
            inst.close()
    result = Result(columns=columns, time=rows[:row, 0].copy(), data=rows[:row, 1:].copy(), status=status,
                    error=error, steps=steps_done, simulated_time=steps_done * plan.step,
                    run_time=clock.perf_counter() - wall0, loop_time=loop_time, warnings=warnings,
                    scenario=plan.scenario.name, algorithm=plan.algorithm, step=plan.step)
    result.metrics = compute_metrics(plan.metrics, result)
    if pacer is not None:
        result.pacing = pacer.summary(plan.real_time)
    return result


def _fill_signals(layout, plan, first, chunk):
    """Evaluate every input signal for ticks first .. first + len(chunk) - 1 into chunk (rows = ticks)."""
    count = min(chunk.shape[0], plan.steps + 1 - first)
    t = plan.start + np.arange(first, first + count) * plan.step
    for j, l in enumerate(layout.signals):
        chunk[:count, j] = l.signal(t)


def _initialize(plan, instances, layout):
    """Propagate connected outputs to inputs in initialization mode until they settle; a warning text or None."""
    store = layout.store
    t0 = plan.start
    if layout.signals:
        chunk = np.zeros((1, len(layout.signals)))
        _fill_signals(layout, plan, 0, chunk)
        store[layout.signal_first:layout.signal_first + len(layout.signals)] = chunk[0]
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


def _loop(plan, instances, layout, rows, progress, pace=None):
    """The stepping loop; returns (rows recorded, steps done, None or (component, function, status)).

    pace: optional callable(steps done) after every macro step (real-time pacing)."""
    store = layout.store
    take, multiply, add, copyto = np.take, np.multiply, np.add, np.copyto
    rec_src, rec_scale, rec_offset, rec_tmp = layout.rec_src, layout.rec_scale, layout.rec_offset, layout.rec_tmp
    t0, h, steps, every = plan.start, plan.step, plan.steps, plan.every
    limit, np_abs = plan.abort_above if plan.abort_above is not None else FINITE, np.abs
    def set_(n):
        return layout.setters[n], n, layout.names[(n, "set")]

    def step_(n):
        return layout.steppers[n], n, f"{instances[n].prefix}DoStep"

    def sequence(getters):
        def get_(n):
            return getters[n], n, layout.names[(n, "get")]
        if plan.algorithm == "jacobi":
            calls = [set_(n) for n in plan.order] + [step_(n) for n in plan.order] + [get_(n) for n in plan.order]
        else:
            calls = [c for n in plan.order for c in (set_(n), step_(n), get_(n))]
        return tuple(calls), tuple(c[0] for c in calls)

    plain_calls, plain = sequence(layout.getters)           # steps ending between output ticks
    record_calls, recording = sequence(layout.record_getters)  # steps ending on an output tick

    events = plan.events
    next_event = events[0].tick if events else -1
    event_index = 0
    n_signals = len(layout.signals)
    signal_view = store[layout.signal_first:layout.signal_first + n_signals]
    chunk = np.zeros((SIGNAL_CHUNK, n_signals))
    chunk_first, chunk_end = 0, 0
    progress_every = max(1, steps // 200)
    next_progress = progress_every if progress else -1
    next_row, row = 0, 0

    for n in range(steps + 1):
        while n == next_event:
            e = events[event_index]
            if e.kind == "parameter":
                try:
                    instances[e.component].set_values({e.variable: e.value}, t0 + n * h)
                except FmiFailure as f:
                    return row, n, (e.component, f.function, f.status)
            else:
                layout.override_input(e.component, e.variable, e.value)
            event_index += 1
            next_event = events[event_index].tick if event_index < len(events) else -1
        t = t0 + n * h
        if n_signals:
            if n >= chunk_end:
                chunk_first = n
                chunk_end = n + SIGNAL_CHUNK
                _fill_signals(layout, plan, n, chunk)
            copyto(signal_view, chunk[n - chunk_first])
        if n == next_row:
            store[0] = t
            take(store, rec_src, out=rec_tmp, mode="clip")
            multiply(rec_tmp, rec_scale, out=rec_tmp)
            add(rec_tmp, rec_offset, out=rows[row])
            row += 1
            next_row = -1 if n == steps else min(n + every, steps)
            if not np_abs(rows[row - 1, 1:]).max(initial=0.0) <= limit:  # also true for nan and inf
                return row, n, (LIMIT, int(np.argmax(~(np_abs(rows[row - 1, 1:]) <= limit))), None)
        if n == steps:
            break
        functions = recording if n + 1 == next_row else plain
        for f in functions:
            status = f(t)
            if status > 1:
                calls = record_calls if functions is recording else plain_calls
                _, who, function = calls[functions.index(f)]
                return row, n, (who, function, status)
        if pace is not None:
            pace(n + 1)
        if n == next_progress:
            progress(n / steps, t)
            next_progress += progress_every
    if progress:
        progress(1.0, t0 + steps * h)
    return row, steps, None
