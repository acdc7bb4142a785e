"""The compiled stepping kernel: the fixed-step co-simulation loop in C (cosim/kernel.c), loaded with ctypes.

The kernel calls each FMU's own SetReal/DoStep/GetReal (FMI 2) or SetFloat64/DoStep/GetFloat64 (FMI 3)
through the function pointers of the binaries fmpy loaded, with the exchange's tables (value references,
store slots, unit scale and offset) and the recorder's buffer. It is the fast path of the one
stepping loop (cosim.execution.loop): the loop applies timed events, looks at the stop request and reports
progress between the kernel's calls, and CompiledLoop runs the ticks between them in C (input signals from chunks
that Python evaluates, recording, the abort check and the steps), so results, events, progress, run.abort_above
and partial results on failure are those of cosim.execution.python_ticks, bit for bit.

Order-1 input derivatives (cosim.interpolation) run in C from the DerivativeExchange's tables and state; the
input signals' slopes are evaluated by Python per chunk of ticks, as their values are.

path(plan) says which ticks a plan takes and why; compiled_loop(...) is the master's hook. The library is
cosim.compiled's: beside this module when a clone's build step compiled it, else compiled into the user's cache
on first use (or the file named by $COSIM_KERNEL); without it the Python loop runs, and `run` and `validate`
say why.
"""
import copy
import ctypes
from ctypes import POINTER, Structure, byref, c_double, c_int, c_int64, c_void_p
from pathlib import Path

import numpy as np

from .compiled import Library
from .errors import Failure
from .instance import TERMINATED, access
from .model_exchange import PARTITION
from .execution import FINISHED
from .manipulators import SIGNAL_CHUNK, fill_signals
from .observers import FINITE, AboveLimit

SOURCE = Path(__file__).resolve().parent / "kernel.c"
LIBRARY_NAME = "libcosim_kernel.so"

SEGMENT_DONE, RUN_DONE, FMI_FAILED, ABORTED = 0, 1, 2, 3
SLOPE_KINDS = {"signal": 0, "stepped": 1, "own": 2, "last_two": 3}   # kernel.c SLOPE_*
PARTITION_SLAVE = 0   # kernel.c: the Slave.version of the Model Exchange partition (cosim/me_kernel.c me_step)
CALLS = ("set", "step", "get")
SEGMENT = 4096     # most ticks per kernel call: a stop request (Ctrl-C, timeout) is seen between calls


class _Slave(Structure):
    _fields_ = [("version", c_int), ("handle", c_void_p), ("set", c_void_p), ("step", c_void_p),
                ("get", c_void_p), ("n_in", c_int64), ("in_vr", c_void_p), ("in_src", c_void_p),
                ("in_scale", c_void_p), ("in_offset", c_void_p), ("convert", c_int), ("in_buf", c_void_p),
                ("n_wired", c_int64), ("n_read", c_int64), ("out_vr", c_void_p), ("out_first", c_int64),
                ("set_der", c_void_p), ("n_der", c_int64), ("der_vr", c_void_p), ("der_order", c_void_p),
                ("der_kind", c_void_p), ("der_entry", c_void_p), ("der_column", c_void_p), ("der_buf", c_void_p),
                ("n_stepped", c_int64), ("stepped", c_void_p), ("stepped_vr", c_void_p), ("stepped_buf", c_void_p),
                ("get_der", c_void_p), ("n_rate", c_int64), ("rate_vr", c_void_p), ("rate_order", c_void_p),
                ("rate_slot", c_void_p), ("rate_buf", c_void_p)]


class _Plan(Structure):
    _fields_ = [("n_slaves", c_int64), ("slaves", POINTER(_Slave)), ("jacobi", c_int), ("store", c_void_p),
                ("t0", c_double), ("h", c_double), ("steps", c_int64), ("every", c_int64), ("n_cols", c_int64),
                ("rec_src", c_void_p), ("rec_scale", c_void_p), ("rec_offset", c_void_p), ("rows", c_void_p),
                ("row", c_int64), ("next_row", c_int64), ("bound", c_double), ("n_sig", c_int64),
                ("sig_first", c_int64), ("chunk", c_void_p), ("chunk_first", c_int64),
                ("derivatives", c_int), ("first", c_int), ("n_store", c_int64), ("snapshot", c_void_p),
                ("previous", c_void_p), ("rates", c_void_p), ("constant", c_void_p), ("slopes", c_void_p),
                ("n_slopes", c_int64),
                ("fail_slave", c_int64), ("fail_call", c_int64), ("fail_status", c_int64),
                ("fail_column", c_int64), ("last_time", c_double), ("last_h", c_double), ("t_stop", c_double),
                ("schedule", c_void_p)]


class _Schedule(Structure):
    _fields_ = [("hyperperiod", c_int64), ("first", c_void_p), ("kind", c_void_p), ("slave", c_void_p),
                ("owner", c_void_p), ("back", c_void_p), ("size", c_void_p), ("span", c_void_p)]


KERNEL = Library(SOURCE, LIBRARY_NAME, "KERNEL_SOURCE_HASH", "kernel_source_hash", env="COSIM_KERNEL",
                 what="cosim stepping kernel", signatures={
                     "kernel_run": ([POINTER(_Plan), c_int64, c_int64, c_int64, POINTER(c_int64)], c_int),
                     "kernel_floor": ([POINTER(_Plan), c_int64, c_int64], c_double),
                     "kernel_dosteps": ([c_int, c_void_p, c_void_p, c_double, c_double, c_int64], c_double)})


def library():
    """The loaded kernel library, or None when it is not built or was built from another kernel.c."""
    return KERNEL.loaded()


def _exchanged(plan):
    """(component, variable) of every variable the loop sets or reads."""
    links = {l.to for l in plan.links}
    for l in plan.links:
        yield l.to
        if l.source:
            yield l.source
    for _, c, v in plan.outputs:
        if plan.components[c].info.variables[v].causality != "input" or (c, v) in links:
            yield c, v
    for e in plan.events:
        if e.kind == "input":
            yield e.component, e.variable


def path(plan):
    """('kernel' or 'python', reason): the loop `plan` runs in."""
    if not plan.kernel:
        return "python", "run.kernel is false"
    if plan.observers:
        names = ", ".join(dict.fromkeys(type(o).__name__ for o in plan.observers))
        return "python", f"observers ({names}) are called between steps from Python"
    if plan.manipulators:
        names = ", ".join(dict.fromkeys(type(m).__name__ for m in plan.manipulators))
        return "python", f"manipulators ({names}) change inputs between steps from Python"
    algorithm = plan.algorithm_class
    if algorithm.kernel_code is None:
        return "python", (f"the kernel does not implement run.algorithm {plan.algorithm} ({algorithm.__qualname__}); "
                          f"it steps in Python")
    if plan.me_order:
        from . import me_kernel
        reason = me_kernel.kernel_reason(plan)
        if reason is not None:
            return "python", f"the Model Exchange partition ({', '.join(plan.me_order)}) steps from Python: {reason}"
    isolated = [n for n, c in plan.components.items() if c.isolate]
    if isolated:
        return "python", f"isolated components ({', '.join(isolated)}) are called in their worker processes from Python"
    if plan.real_time:
        return "python", "run.real_time paces every step from Python"
    if plan.step_control:
        return "python", "run.step_control sizes and rolls back steps in Python (cosim.step_control)"
    if plan.input_derivative_order == 3:
        return "python", "run.input_derivatives: 3 interpolates and iterates each step in Python (cosim.interpolation)"
    if plan.iterate_loops:
        return "python", "run.iterate_loops iterates each step's loop in Python (cosim.iteration)"
    if plan.clocks:
        clocked = sorted({c.component for c in plan.clocks.values()})
        return "python", f"FMI 3 clocks are ticked by the Python loop ({', '.join(clocked)}; cosim.clocks)"
    for c, v in _exchanged(plan):
        kind, ctype = access(plan.components[c].info, v)
        if ctype is not c_double:
            return "python", f"'{c}.{v}' is exchanged as {kind}; the kernel exchanges Real/Float64 only"
        if plan.components[c].info.variables[v].dimensions:
            return "python", f"'{c}.{v}' is an element of an array; the kernel exchanges scalars only"
    if library() is None:
        return "python", f"the compiled kernel is not available ({KERNEL.why_not()}); the Python loop is about 20 " \
                         f"times slower"
    if plan.me_order:
        return "kernel", f"fixed-step loop with the Model Exchange partition ({', '.join(plan.me_order)}) in C"
    if plan.derivative_links:
        return "kernel", "fixed-step loop with order-1 input derivatives in C"
    if plan.schedule is not None:
        return "kernel", f"multi-rate schedule in C ({plan.schedule.describe(plan.step)})"
    return "kernel", "fixed-step loop with held inputs in C"


def _address(fn):
    return ctypes.cast(fn, c_void_p).value


class CompiledLoop:
    """The kernel's tables for one instantiated plan; calling it runs ticks in C (the ticks of
    cosim.execution.loop, as cosim.execution.python_ticks runs them from Python)."""

    def __init__(self, plan, instances, layout, recorder, partition=None):
        self.plan, self.instances, self.layout, self.recorder = plan, instances, layout, recorder
        self.partition = partition   # the Model Exchange partition (cosim.model_exchange), compiled, or None
        self.keep = []           # numpy arrays the kernel points into
        self.order = list(plan.order)
        split = [n for n in self.order if plan.schedule is not None and n in plan.schedule.groups]
        slaves = (_Slave * (len(self.order) + len(split)))()
        for k, name in enumerate(self.order):
            if name == PARTITION:   # cosim/me_kernel.c me_step with the partition's state
                slaves[k].version, slaves[k].handle = PARTITION_SLAVE, partition.compiled.address
                slaves[k].step = partition.compiled.step_function
                continue
            self._slave(slaves[k], instances[name], layout, self._inputs(name, "end") if name in split else None)
        for k, name in enumerate(split, start=len(self.order)):   # the inputs a late step sets at its start
            self._slave(slaves[k], instances[name], layout, self._inputs(name, "start"))
            slaves[k].n_read = slaves[k].n_wired = 0
        self.slaves = slaves
        store = layout.store
        p = _Plan(n_slaves=len(self.order), slaves=slaves, jacobi=plan.algorithm_class.kernel_code,
                  store=store.ctypes.data, t0=plan.start, h=plan.step, steps=plan.steps, every=plan.every,
                  n_cols=len(layout.rec_src), rec_src=layout.rec_src.ctypes.data,
                  rec_scale=layout.rec_scale.ctypes.data, rec_offset=layout.rec_offset.ctypes.data,
                  rows=recorder.rows.ctypes.data, row=recorder.row, next_row=0,
                  bound=FINITE if plan.abort_above is None else float(plan.abort_above),
                  n_sig=len(layout.signals), sig_first=layout.signal_first, last_h=plan.last_step,
                  t_stop=plan.stop_time)
        for a in (layout.rec_src, layout.rec_scale, layout.rec_offset, recorder.rows, store):
            self._check_array(a)
        self.chunk = np.zeros((SIGNAL_CHUNK, max(len(layout.signals), 1)))
        p.chunk = self.chunk.ctypes.data
        self.p = p
        self.slope_signals = []
        if layout.derivatives is not None:
            self._derivatives(layout.derivatives)
        self.slopes = np.zeros((SIGNAL_CHUNK, max(len(self.slope_signals), 1)))
        p.slopes, p.n_slopes = self.slopes.ctypes.data, len(self.slope_signals)
        if plan.schedule is not None:
            self._schedule(plan.schedule, split)
        self.lib, self.reached, self.chunk_end = library(), c_int64(0), 0

    def _inputs(self, name, part):
        """The exchange's Inputs of one part ('start' or 'end') of a component's inputs (cosim.rates groups)."""
        phases = self.plan.schedule.groups[name]
        found = {id(i): i for (c, v), (i, _) in self.layout.inputs.items() if c == name and phases.get(v, "start") == part}
        if len(found) != 1:
            raise ValueError(f"kernel: {name} has {len(found)} input groups for its {part} part")
        return next(iter(found.values()))

    def _schedule(self, schedule, split):
        """Point the kernel at the schedule's calls (cosim.rates.Schedule), as cosim.algorithms.Scheduled runs them."""
        from .rates import GET, SET
        index = {n: k for k, n in enumerate(self.order)}
        extra = {n: k for k, n in enumerate(split, start=len(self.order))}
        first, kinds, slaves, owners, backs = [0], [], [], [], []
        for calls in schedule.ticks:
            for call, name, group, back in calls:
                kinds.append(CALLS.index("set" if call == SET else "get" if call == GET else "step"))
                slaves.append(extra[name] if group == "start" else index[name])
                owners.append(index[name])
                backs.append(back)
            first.append(len(kinds))
        entries = self.order + split
        sizes = [self.plan.step * schedule.spans[n] if k < len(self.order) else 0.0 for k, n in enumerate(entries)]
        self.rates = _Schedule(hyperperiod=schedule.hyperperiod, first=self._array(first, np.int64),
                               kind=self._array(kinds, np.int64), slave=self._array(slaves, np.int64),
                               owner=self._array(owners, np.int64), back=self._array(backs, np.int64),
                               size=self._array(sizes, np.float64),
                               span=self._array([schedule.spans[n] for n in entries], np.int64))
        self.p.schedule = ctypes.addressof(self.rates)

    def _array(self, values, dtype):
        a = np.ascontiguousarray(np.array(values, dtype=dtype).reshape(-1))
        if a.size == 0:
            a = np.zeros(1, dtype=dtype)
        self.keep.append(a)
        return a.ctypes.data

    def _derivatives(self, exchange):
        """Point the kernel at the DerivativeExchange's tables and state (cosim.interpolation)."""
        p, layout = self.p, self.layout
        if exchange.store is not layout.store:
            raise ValueError("kernel: the derivative exchange does not share the layout's store")
        for a in (exchange.snapshot, exchange.previous, exchange.rates):
            self._check_array(a)
        constant = np.zeros(len(layout.store), dtype=np.int8)
        constant[list(exchange.constant)] = 1
        p.derivatives, p.first, p.n_store = 1, int(exchange.first), len(layout.store)
        p.snapshot, p.previous = exchange.snapshot.ctypes.data, exchange.previous.ctypes.data
        p.rates, p.constant = exchange.rates.ctypes.data, self._array(constant, np.int8)
        self.left = exchange.left
        for k, name in enumerate(self.order):
            s, inst = self.slaves[k], self.instances[name]
            receiver = exchange.receivers.get(name)
            if receiver is not None:   # an FMI 2 FMU; its entries index its one input table (see _slave)
                columns = []
                for kind, signal in zip(receiver.kinds, receiver.signals):
                    columns.append(len(self.slope_signals) if kind == "signal" else -1)
                    if kind == "signal":
                        self.slope_signals.append(signal)
                n = len(receiver.vr)
                s.set_der = _address(inst.raw("fmi2SetRealInputDerivatives"))
                s.n_der, s.der_vr = n, self._array(receiver.vr, np.uint32)
                s.der_order = self._array([1] * n, np.intc)
                s.der_kind = self._array([SLOPE_KINDS[k] for k in receiver.kinds], np.int64)
                s.der_entry = self._array([j for _, j in receiver.entries], np.int64)
                s.der_column = self._array(columns, np.int64)
                s.der_buf = self._array(np.zeros(n), np.float64)
                s.n_stepped = len(receiver.stepped)
                s.stepped = self._array(receiver.stepped, np.int64)
                s.stepped_vr = self._array([receiver.vr[i] for i in receiver.stepped], np.uint32)
                s.stepped_buf = self._array(np.zeros(len(receiver.stepped)), np.float64)
            source = exchange.sources.get(name)
            if source is not None:
                vr, slots = source
                s.get_der = _address(inst.raw(exchange.get_names[name]))
                s.n_rate, s.rate_vr = len(vr), self._array(vr, np.uint32)
                s.rate_order = self._array([1] * len(vr), np.intc)
                s.rate_slot = self._array(slots, np.int64)
                s.rate_buf = self._array(np.zeros(len(vr)), np.float64)

    def _fill_slopes(self, first, table, steps):
        """The input signals' slopes (s(t + h-) - s(t)) / h- for ticks first .. (at most `steps`) into table, as
        DerivativeExchange computes them per step (evaluated elementwise, so the same numbers)."""
        plan = self.plan
        count = min(table.shape[0], steps + 1 - first)
        t = plan.start + np.arange(first, first + count) * plan.step
        for j, signal in enumerate(self.slope_signals):
            table[:count, j] = (signal(t + self.left) - signal(t)) / self.left

    def _check_array(self, a):
        if not a.flags.c_contiguous or a.dtype.itemsize != 8:
            raise ValueError("kernel: an exchange array is not a contiguous 8-byte array")

    def _slave(self, s, inst, layout, inputs=None):
        """Fill slave entry s for inst; inputs: the Inputs it sets (default: the instance's one group)."""
        name = inst.name
        v3 = inst.version == 3
        kind = "Float64" if v3 else "Real"
        s.version, s.handle = inst.version, inst.handle
        s.set = _address(inst.raw(f"{inst.prefix}Set{kind}"))
        s.get = _address(inst.raw(f"{inst.prefix}Get{kind}"))
        s.step = _address(inst.raw(f"{inst.prefix}DoStep"))
        groups = {id(i): i for (c, _), (i, _) in layout.inputs.items() if c == name}
        if inputs is None and len(groups) > 1:
            raise ValueError(f"kernel: {name} has inputs of more than one type")
        if inputs is not None or groups:
            inputs = inputs if inputs is not None else next(iter(groups.values()))
            for a in (inputs.src, inputs.scale, inputs.offset):
                self._check_array(a)
            buf = np.zeros(inputs.n)
            self.keep.append(buf)
            s.n_in, s.in_vr = inputs.n, ctypes.addressof(inputs.vr)
            s.in_src, s.in_scale = inputs.src.ctypes.data, inputs.scale.ctypes.data
            s.in_offset = inputs.offset.ctypes.data
            s.convert, s.in_buf = int(inputs.convert), buf.ctypes.data
        reads = layout.read_groups[name]
        if len(reads) > 1:
            raise ValueError(f"kernel: {name} has outputs of more than one type")
        for variables in reads.values():
            vr = np.array([inst.info.variables[v].valueReference for v in variables], dtype=np.uint32)
            self.keep.append(vr)
            s.n_read = len(variables)
            s.n_wired = sum(1 for v in variables if v in layout.connected[name])
            s.out_vr, s.out_first = vr.ctypes.data, layout.slot[(name, variables[0])]

    def _failure(self, n):
        """The cosim.errors.Failure of the kernel's failed call (fail_slave, fail_call, fail_status) in the step
        from tick n."""
        p = self.p
        t = self.plan.start + n * self.plan.step
        if self.order[p.fail_slave] == PARTITION:   # terminated (terminated_at set) or a Failure
            try:
                return Failure(PARTITION, "integrate", self.partition.compiled.outcome(int(p.fail_status)), t)
            except Failure as f:
                return f
        inst = self.instances[self.order[p.fail_slave]]
        call = CALLS[p.fail_call]
        if p.fail_status == TERMINATED:
            inst.terminated_at = p.last_time
        function = f"{inst.prefix}DoStep" if call == "step" else self.layout.names[(inst.name, call)]
        if call != "step" and self.layout.derivatives is not None:
            names = self.layout.derivatives.call_names(inst.name, self.layout.names[(inst.name, "set")],
                                                       self.layout.names[(inst.name, "get")])
            function = names[0] if call == "set" else names[1]
        return Failure(inst.name, function, int(p.fail_status), t)

    def __call__(self, n, next_event, next_report, last):
        """Run the ticks from n in C up to the next event tick, the next progress tick, the end of the signal
        chunk or SEGMENT ticks, whichever comes first, ending the run after the row of tick `last`:
        (tick reached, outcome) as the ticks of cosim.execution.loop. A stop request (Ctrl-C, timeout) is seen
        between calls."""
        plan, layout, p = self.plan, self.layout, self.p
        if layout.signals and n >= self.chunk_end:
            fill_signals(layout, plan, n, self.chunk)
            if self.slope_signals:
                self._fill_slopes(n, self.slopes, plan.steps)
            p.chunk_first, self.chunk_end = n, n + SIGNAL_CHUNK
        end = min(last + 1, n + SEGMENT)
        if layout.signals:
            end = min(end, self.chunk_end)
        if next_event > n:
            end = min(end, next_event)
        if next_report > n:
            end = min(end, next_report)
        outcome = self.lib.kernel_run(byref(p), n, end, last, byref(self.reached))
        self.recorder.row = p.row
        n = self.reached.value
        if outcome == RUN_DONE:
            return n, FINISHED
        if outcome == FMI_FAILED:
            return n, self._failure(n)
        if outcome == ABORTED:
            return n, AboveLimit(int(p.fail_column))
        return n, None

    def floor(self, first, count):
        """Seconds per macro step of the C floor (kernel.c kernel_floor): `count` steps from tick `first` of the
        same FMI calls in plan order, inputs copied from their store slots, signals (and their slopes) from
        precomputed tables, input derivatives computed as in the kernel, no unit conversion, recording or
        checks. The instances must be at tick `first`."""
        p = self.p
        table = np.zeros((count, max(len(self.layout.signals), 1)))
        slopes = np.zeros((count, max(len(self.slope_signals), 1)))
        if self.layout.signals:
            plan = copy.copy(self.plan)
            plan.steps = max(plan.steps, first + count)
            fill_signals(self.layout, plan, first, table)
            self._fill_slopes(first, slopes, plan.steps)
        saved = p.chunk, p.slopes, p.chunk_first
        p.chunk, p.slopes, p.chunk_first = table.ctypes.data, slopes.ctypes.data, first
        try:
            return self.lib.kernel_floor(byref(p), first, count) / count
        finally:
            p.chunk, p.slopes, p.chunk_first = saved


def compiled_loop(plan, instances, layout, recorder, partition=None):
    """The master's hook: a CompiledLoop when `plan` takes the kernel path, else None (the Python loop).
    partition: the started Model Exchange partition (cosim.model_exchange.Partition) of a plan with one."""
    if path(plan)[0] != "kernel" or partition is not None and partition.compiled is None:
        return None
    return CompiledLoop(plan, instances, layout, recorder, partition)


def bare_dosteps(inst, t0, h, count):
    """Seconds per bare doStep of an initialized instance, timed inside C (no ctypes call per step)."""
    seconds = library().kernel_dosteps(inst.version, inst.handle, _address(inst.raw(f"{inst.prefix}DoStep")),
                                       t0, h, count)
    if seconds < 0:
        raise RuntimeError(f"{inst.name}: doStep failed when stepped alone")
    return seconds / count
