"""The compiled Model Exchange partition: right-hand side, event indicators, input propagation and CVODE in C
(cosim/me_kernel.c), loaded with ctypes.

The C code calls each instance's own Model Exchange functions (set time, set states, set continuous inputs, get
outputs, get derivatives and event indicators, completed integrator step) through the function pointers of the
binaries fmpy loaded, and CVODE through those of the SUNDIALS libraries fmpy ships and loads (fmpy.sundials):
the same solver binary and settings as the Python partition (fmpy.sundials.CVodeSolver) and fmpy.simulate_fmu,
so no SUNDIALS package and no SUNDIALS header are needed. Python keeps the set-up, the event iteration (called
back from C at state, time and step events), discrete inputs and clocked events; the results are those of the
Python partition (cosim.model_exchange, `run.kernel: false`) bit for bit where the FMUs are deterministic
(tests/test_cosim_me_kernel.py).

compiled(partition, t) makes the compiled solver of a started partition, or returns None with the reason in
`why_not` (another solver, run.kernel false, a type or an array the C code does not exchange, the library not
built); plan_reason(plan) says the same before instantiation, for the stepping kernel's choice of loop.
"""
import ctypes
import weakref
from ctypes import CFUNCTYPE, POINTER, Structure, byref, c_char, c_double, c_int, c_int64, c_long, c_void_p
from pathlib import Path

import numpy as np

from .compiled import Library
from .errors import Failure, Status

SOURCE = Path(__file__).resolve().parent / "me_kernel.c"
INCLUDES = ("me_signals.h", "me_sundials.h")   # beside it: the input signals, the SUNDIALS declarations
LIBRARY_NAME = "libcosim_me.so"
STAMP = "ME_SOURCE_HASH"
PARTITION = "model_exchange"     # the partition's name as a slave in plan.order and in messages
TERMINATED = Status.TERMINATED
STEP_OK, STEP_FAILED = Status.OK, Status.ERROR
FAILED_CALLBACK, FAILED_LOOP, FAILED_SOLVER = -1, -2, -3
CALLS = ("time", "set_x", "get_x", "dx", "z", "completed", "set", "get")   # me_kernel.c CALL_*; MeModel._names
SIGNAL_KINDS = {"constant": 0, "step": 1, "ramp": 2, "sine": 3, "chirp": 4, "driver_profile": 5}
TABLE_LINEAR, TABLE_HOLD = 6, 7
MAX_NUM_STEPS = 1_000_000        # as cosim.model_exchange.CVode

# the Sundials struct of me_sundials.h, in its order: (library of fmpy.sundials.libraries, function)
SUNDIALS_FUNCTIONS = [
    ("core", "SUNContext_Create"), ("core", "SUNContext_Free"), ("core", "SUNContext_ClearErrHandlers"),
    ("core", "SUNContext_PushErrHandler"), ("nvecserial", "N_VNew_Serial"), ("core", "N_VGetArrayPointer"),
    ("core", "N_VDestroy"), ("sunmatrixdense", "SUNDenseMatrix"), ("core", "SUNMatDestroy"),
    ("sunlinsoldense", "SUNLinSol_Dense"), ("core", "SUNLinSolFree"), ("cvode", "CVodeCreate"),
    ("cvode", "CVodeInit"), ("cvode", "CVodeSVtolerances"), ("cvode", "CVodeRootInit"),
    ("cvode", "CVodeSetLinearSolver"), ("cvode", "CVodeSetMaxStep"), ("cvode", "CVodeSetMaxNumSteps"),
    ("cvode", "CVodeSetNoInactiveRootWarn"), ("cvode", "CVodeSetUserData"), ("cvode", "CVodeSetStopTime"),
    ("cvode", "CVode"), ("cvode", "CVodeReInit"), ("cvode", "CVodeFree"), ("cvode", "CVodeGetNumRhsEvals"),
    ("cvode", "CVodeGetNumSteps"),
]

EVENT_CALLBACK = CFUNCTYPE(c_int, c_double)


class _Sundials(Structure):
    _fields_ = [(f"f{i}", c_void_p) for i in range(len(SUNDIALS_FUNCTIONS))]


class _Signal(Structure):
    _fields_ = [("kind", c_int64), ("a", c_double * 6), ("n", c_int64), ("times", c_void_p), ("values", c_void_p),
                ("convert", c_int), ("scale", c_double), ("offset", c_double), ("slot", c_int64)]


class _Model(Structure):
    _fields_ = [("version", c_int), ("handle", c_void_p), ("set_time", c_void_p), ("set_x", c_void_p),
                ("get_x", c_void_p), ("get_dx", c_void_p), ("get_z", c_void_p), ("completed", c_void_p),
                ("set", c_void_p), ("get", c_void_p), ("nx", c_int64), ("nz", c_int64), ("x_first", c_int64),
                ("z_first", c_int64), ("needs_completed", c_int), ("n_in", c_int64), ("in_vr", c_void_p),
                ("in_src", c_void_p), ("in_scale", c_void_p), ("in_offset", c_void_p), ("convert", c_int),
                ("in_buf", c_void_p), ("n_wired", c_int64), ("n_read", c_int64), ("out_vr", c_void_p),
                ("out_first", c_int64), ("failed", c_int)]


class _Partition(Structure):
    _fields_ = [("n_models", c_int64), ("models", POINTER(_Model)), ("store", c_void_p), ("nx", c_int64),
                ("nz", c_int64), ("dummy", c_int), ("loop_iterations", c_int64), ("n_loop", c_int64),
                ("loop_slots", c_void_p), ("loop_before", c_void_p), ("n_sig", c_int64), ("signals", POINTER(_Signal)),
                ("saved_signals", c_void_p), ("n_ext", c_int64), ("ext_slots", c_void_p), ("ext_before", c_void_p),
                ("held", c_int), ("discrete", c_int), ("n_breaks", c_int64), ("breaks", c_void_p), ("h", c_double),
                ("t_last", c_double), ("stop", c_double), ("stop_time", c_double), ("time", c_double),
                ("next_event", c_double), ("terminated_at", c_double), ("terminated_model", c_int64),
                ("event", EVENT_CALLBACK), ("sun", POINTER(_Sundials)), ("rtol", c_double), ("max_step", c_double),
                ("max_num_steps", c_long), ("context", c_void_p), ("mem", c_void_p), ("matrix", c_void_p),
                ("solver", c_void_p), ("y", c_void_p), ("abstol", c_void_p), ("x", c_void_p),
                ("fail_model", c_int64), ("fail_call", c_int64), ("fail_status", c_int64), ("fail_time", c_double),
                ("message", c_char * 512), ("rhs_calls", c_int64), ("root_calls", c_int64), ("points", c_int64),
                ("resets", c_int64), ("events", c_int64)]


ME = Library(SOURCE, LIBRARY_NAME, STAMP, "me_source_hash", what="cosim Model Exchange partition",
             includes=INCLUDES, signatures={
                 "me_init": ([POINTER(_Partition), c_double, c_void_p], c_int),
                 "me_reset": ([POINTER(_Partition), c_double], c_int),
                 "me_step": ([POINTER(_Partition), c_double, c_double, c_int], c_int),
                 "me_record": ([POINTER(_Partition), c_double], c_int),
                 "me_derivatives": ([POINTER(_Partition), c_double, c_void_p, c_void_p], c_int),
                 "me_free": ([POINTER(_Partition)], None),
                 "me_signal_at": ([POINTER(_Signal), c_double], c_double),
                 "me_counts": ([POINTER(_Partition), POINTER(c_long), POINTER(c_long)], None)})
_SUNDIALS = None


def library():
    """The loaded library, or None when it is not built or was built from other versions of its sources."""
    return ME.loaded()


def sundials():
    """The table of fmpy's SUNDIALS functions (loaded once; fmpy.sundials checks that it is SUNDIALS 7)."""
    global _SUNDIALS
    if _SUNDIALS is None:
        import fmpy.sundials  # noqa: F401  (its version check)
        from fmpy.sundials import libraries
        table = _Sundials()
        for i, (lib, name) in enumerate(SUNDIALS_FUNCTIONS):
            setattr(table, f"f{i}", ctypes.cast(getattr(getattr(libraries, f"sundials_{lib}"), name), c_void_p).value)
        _SUNDIALS = table
    return _SUNDIALS


def plan_reason(plan):
    """None when the plan's Model Exchange partition can run compiled, else why not (one clause)."""
    settings = plan.model_exchange
    if settings["solver"] != "cvode":
        return f"solver {settings['solver']} is scipy's, called from Python"
    if not plan.kernel:
        return "run.kernel is false"
    if library() is None:
        return f"the compiled Model Exchange partition is not available ({ME.why_not()})"
    for name in plan.me_order:
        comp = plan.components[name]
        if comp.isolate:
            return f"'{name}' is isolated (called in its worker process from Python)"
    for l in plan.links:
        if l.to[0] in plan.me_order and l.signal is not None and _signal_kind(l.signal) is None:
            return f"the input signal of '{l.to[0]}.{l.to[1]}' is not one the C code evaluates"
    return None


def kernel_reason(plan):
    """None when the stepping kernel can step the plan's Model Exchange partition in C, else why not."""
    reason = plan_reason(plan)
    if reason is not None:
        return reason
    for l in plan.links:
        c, v = l.to
        if c in plan.me_order and plan.components[c].info.variables[v].variability != "continuous":
            return f"'{c}.{v}' is a discrete input (set in event mode from Python)"
    for e in plan.events:
        if e.kind == "input" and e.component in plan.me_order and \
                plan.components[e.component].info.variables[e.variable].variability != "continuous":
            return f"'{e.component}.{e.variable}' is a discrete input (set in event mode from Python)"
    return None


def _signal_kind(function):
    kind = getattr(function, "kind", None)
    if kind == "table":
        return TABLE_HOLD if function.arguments["interpolation"] == "hold" else TABLE_LINEAR
    return SIGNAL_KINDS.get(kind)


def _address(fn):
    return ctypes.cast(fn, c_void_p).value


class CompiledSolver:
    """CVODE over the partition's ODE, all in C; the solver of a cosim.model_exchange.Partition.

    step(t) integrates one communication step (the part of Partition.step after discrete inputs and clocked
    events); reset(t, x) restarts the solver from the instances' states; the stepping kernel calls the C
    me_step directly through `address` and `step_function`."""

    def __init__(self, partition, t, abstol):
        self.partition, self.lib = partition, library()
        self.keep = []
        self.pending = None          # the cosim.errors.Failure of the Python event iteration, called back from C
        p = self.p = _Partition()
        models = (_Model * max(len(partition.models), 1))()
        for k, (m, s) in enumerate(zip(partition.models, partition.x_slices)):
            self._model(models[k], m, s.start, partition.z_slices[k].start)
        self.models = models
        store = partition.store
        signals = (_Signal * max(len(partition.signal_functions), 1))()
        for j, (f, slot) in enumerate(zip(partition.signal_functions, partition.signal_slots)):
            self._signal(signals[j], f, int(slot))
        self.signals = signals
        plan = partition.plan
        p.n_models, p.models, p.store = len(partition.models), models, store.ctypes.data
        p.nx, p.nz, p.dummy = partition.nx, partition.nz, int(partition.nx == 0)
        p.loop_iterations = partition.settings["loop_iterations"]
        p.n_loop, p.loop_slots = len(partition.loop_slots), self._array(partition.loop_slots, np.intp)
        p.loop_before = self._array(np.zeros(len(partition.loop_slots)), np.float64)
        p.n_sig, p.signals = len(partition.signal_functions), signals
        p.saved_signals = self._array(np.zeros(len(partition.signal_functions)), np.float64)
        self.ext_before = np.array(partition.external_before, dtype=np.float64)
        self.keep.append(self.ext_before)
        p.n_ext, p.ext_slots = len(partition.external), self._array(partition.external, np.intp)
        p.ext_before = self.ext_before.ctypes.data if len(self.ext_before) else self._array([0.0], np.float64)
        p.held, p.discrete = int(partition.held), int(bool(partition.discrete))
        p.n_breaks, p.breaks = len(partition.breaks), self._array(partition.breaks, np.float64)
        p.h, p.t_last, p.stop, p.stop_time = plan.step, partition.t_last, plan.stop, plan.stop_time
        p.next_event = partition.next_event
        self.callback = EVENT_CALLBACK(self._event)
        p.event = self.callback
        self.sun = sundials()
        p.sun = ctypes.pointer(self.sun)
        settings = partition.settings
        p.rtol = settings["rtol"]
        p.max_step = settings.get("max_step") or float("inf")
        p.max_num_steps = MAX_NUM_STEPS
        p.x = self._array(np.zeros(max(partition.nx, 1)), np.float64)
        tolerances = np.ascontiguousarray(abstol, dtype=np.float64)
        status = self.lib.me_init(byref(p), t, tolerances.ctypes.data)
        weakref.finalize(self, self.lib.me_free, byref(p))
        if status:
            raise self.failure()

    def _array(self, values, dtype):
        a = np.ascontiguousarray(np.array(values, dtype=dtype).reshape(-1))
        if a.size == 0:
            a = np.zeros(1, dtype=dtype)
        self.keep.append(a)
        return a.ctypes.data

    def _model(self, c, m, x_first, z_first):
        layout, inst = self.partition.layout, m.inst
        c.version, c.handle = m.version, m.handle
        for field, key in (("set_time", "time"), ("set_x", "set_x"), ("get_x", "get_x"), ("get_dx", "dx"),
                           ("get_z", "z"), ("completed", "completed")):
            setattr(c, field, _address(m._fn[key]))
        c.nx, c.nz, c.x_first, c.z_first = m.nx, m.nz, x_first, z_first
        c.needs_completed = int(m.needs_completed_step)
        kind = "Float64" if m.version == 3 else "Real"
        c.set = _address(inst.raw(f"{inst.prefix}Set{kind}"))
        c.get = _address(inst.raw(f"{inst.prefix}Get{kind}"))
        inputs = continuous_inputs(layout, m)
        if inputs is not None:
            c.n_in, c.in_vr = inputs.n, ctypes.addressof(inputs.vr)
            c.in_src, c.in_scale, c.in_offset = inputs.src.ctypes.data, inputs.scale.ctypes.data, inputs.offset.ctypes.data
            c.convert, c.in_buf = int(inputs.convert), self._array(np.zeros(inputs.n), np.float64)
        group = float_outputs(layout, m.name)
        if group is not None:
            variables, wired = group
            c.n_read, c.n_wired = len(variables), wired
            c.out_vr = self._array([inst.info.variables[v].valueReference for v in variables], np.uint32)
            c.out_first = layout.slot[(m.name, variables[0])]

    def _signal(self, c, function, slot):
        kind = _signal_kind(function)
        c.kind, c.slot = kind, slot
        args = function.arguments
        if kind in (TABLE_LINEAR, TABLE_HOLD):
            c.n = len(args["times"])
            c.times, c.values = self._array(args["times"], np.float64), self._array(args["values"], np.float64)
        else:
            for i, value in enumerate(args.values()):
                c.a[i] = float(value)
        conversion = getattr(function, "conversion", None)
        if conversion is not None:
            c.convert, c.scale, c.offset = 1, float(conversion[0]), float(conversion[1])

    # Python's part -----------------------------------------------------------------------------------------------
    def _event(self, t):
        """Called from C at a state, time or step event: the partition's event iteration; 1 when an FMU ended the
        simulation, -1 when it failed (the failure is kept)."""
        try:
            return 1 if self.partition._event_iteration(t) else 0
        except Failure as f:
            self.pending = f
        except BaseException as e:   # nothing may leave a ctypes callback
            self.pending = Failure(None, PARTITION, Status.ERROR, t, message=f"the event iteration raised {e!r}")
        return -1

    def failure(self):
        """The cosim.errors.Failure of the C code's last failed call."""
        p, partition = self.p, self.partition
        k, t = p.fail_model, p.fail_time
        if k == FAILED_CALLBACK:
            return self.pending
        if k == FAILED_LOOP:
            return Failure(None, PARTITION, Status.ERROR, t, message=(
                f"the connections among the Model Exchange components {', '.join(m.name for m in partition.models)} "
                f"did not settle in {partition.settings['loop_iterations']} sweeps (an algebraic loop)"))
        if k == FAILED_SOLVER:
            return Failure(None, PARTITION, Status.ERROR, t,
                           message=f"CVode failed: {p.message.decode('utf-8', 'replace')}")
        m = partition.models[k]
        call = CALLS[p.fail_call]
        name = partition.layout.names[(m.name, call)] if call in ("set", "get") else m._names[call]
        if m.inst.failure is not None:
            return m.inst.failure
        try:
            m.inst.check(name, int(p.fail_status), t)
        except Failure as f:
            return f
        return Failure(m.name, name, int(p.fail_status), t, instance=m.inst)

    def outcome(self, status):
        """0 or TERMINATED from a C step's status (terminated_at and terminated_by set); raises the failure."""
        if status == STEP_OK:
            return 0
        if status == TERMINATED:
            p, partition = self.p, self.partition
            partition.terminated_at = p.terminated_at
            if p.terminated_model >= 0:
                partition.terminated_by = partition.models[p.terminated_model].name
            return TERMINATED
        raise self.failure()

    def step(self, t):
        """Integrate the communication step from t (Partition.step after its discrete inputs and clocked events)."""
        self.p.next_event = self.partition.next_event
        return self.outcome(self.lib.me_step(byref(self.p), t, 0.0, 0))

    def reset(self, t, x=None):
        """Restart the solver at t from the instances' states."""
        if self.lib.me_reset(byref(self.p), t):
            raise self.failure()

    @property
    def address(self):
        """The partition's state, the `handle` of the stepping kernel's partition slave."""
        return ctypes.addressof(self.p)

    @property
    def step_function(self):
        return _address(self.lib.me_step)

    def counts(self):
        """{'solver_steps', 'rhs_evaluations' (CVODE's), 'points' (set-time-and-states evaluations), 'resets',
        'events'}."""
        steps, rhs = c_long(), c_long()
        self.lib.me_counts(byref(self.p), byref(steps), byref(rhs))
        return {"solver_steps": steps.value, "rhs_evaluations": rhs.value, "points": self.p.points,
                "resets": self.p.resets, "events": self.p.events}


def signal_values(function, t):
    """The C code's values of the input signal `function` (cosim.signals.make_signal) at the times t."""
    holder = CompiledSolver.__new__(CompiledSolver)
    holder.keep = []
    c = _Signal()
    holder._signal(c, function, 0)
    return np.array([library().me_signal_at(byref(c), float(x)) for x in t])


def continuous_inputs(layout, model):
    """The Inputs of the continuous inputs of ME instance `model` (a cosim.model_exchange.MeModel) when the C code
    can set them (one group of Float64 scalars from the float store), None when it has none; raises ValueError
    otherwise."""
    variables = model.inst.info.variables
    groups = {id(i): i for (c, v), (i, _) in layout.inputs.items()
              if c == model.name and variables[v].variability == "continuous"}
    if not groups:
        return None
    inputs = next(iter(groups.values()))
    if len(groups) > 1 or inputs.ctype is not c_double or not inputs.plain or inputs.n != inputs.nvr:
        raise ValueError(f"'{model.name}' has continuous inputs the C code does not set (not one group of Float64 "
                         f"scalars)")
    return inputs


def float_outputs(layout, name):
    """(variables, number read at every evaluation) of the Float64 read group of ME instance `name`, or None;
    raises ValueError when a connected output is in another group (another type, an array)."""
    found = None
    for key, variables in layout.read_groups[name].items():
        wired = sum(1 for v in variables if v in layout.connected[name])
        plain = key[1] is c_double and layout.where[(name, variables[0])] == "float" and len(key) == 2 \
            and all(layout.sizes[(name, v)] == 1 for v in variables)
        if plain:
            found = (variables, wired)
        elif wired:
            raise ValueError(f"'{name}' has connected outputs the C code does not read (not Float64 scalars)")
    return found


def compiled(partition, t, abstol):
    """The CompiledSolver of `partition` at t, or None (partition.why_not says why)."""
    reason = plan_reason(partition.plan)
    if reason is None:
        try:
            for m in partition.models:
                continuous_inputs(partition.layout, m)
                float_outputs(partition.layout, m.name)
        except ValueError as e:
            reason = str(e)
    partition.why_not = reason
    if reason is not None:
        return None
    return CompiledSolver(partition, t, abstol)
