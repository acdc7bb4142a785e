"""The Model Exchange partition: every ME component of a scenario integrated as one ODE by one solver.

The states of all ME instances are concatenated. At every derivative (or event indicator) evaluation the
partition sets time and states, then resolves the connections among its instances: in feedthrough order each
instance gets its inputs from the store and writes its connected outputs back. The sweep repeats until the
connected values settle, so an algebraic loop, or a direct feedthrough an FMU does not declare, is iterated
to tolerance (or the run fails naming the instances). Input signals that drive ME inputs are evaluated at the
solver's time; outputs of Co-Simulation slaves are held over the communication step (zero-order hold).

Towards the co-simulation loop the partition is one slave: its step integrates from t to t + h, stopping at
time events (nextEventTime, event times of the run, signal breakpoints), state events (event indicators
changing sign, found by the solver's root finding) and step events (completedIntegratorStep), with event
iteration through fmi2NewDiscreteStates / fmi3UpdateDiscreteStates.
Solvers: CVode in C with the right-hand side in C (cosim.me_kernel: the same SUNDIALS binary, the same results),
else CVode through fmpy's SUNDIALS binding (fmpy.sundials; run.kernel: false), or scipy's solve_ivp (BDF, LSODA,
Radau).
"""
from ctypes import byref, c_bool, c_double, c_int, c_size_t

import numpy as np
from fmpy.fmi2 import fmi2EventInfo

from . import me_kernel
from .me_kernel import PARTITION
from .algorithms import Slave
from .errors import Failure, Status
from .instance import TERMINATED
from .me_solvers import make_solver

SOLVERS = ("cvode", "bdf", "lsoda", "radau")
LOOP_TOLERANCE = 1e-12           # relative change at which connected values count as settled
EVENT_ITERATIONS = 100


class MeModel:
    """The Model Exchange calls of one instance: time, states, derivatives, event indicators, event mode."""

    def __init__(self, inst):
        md = inst.info.model_description
        self.inst, self.name, self.version = inst, inst.name, inst.version
        self.nx, self.nz = md.numberOfContinuousStates, md.numberOfEventIndicators
        structural = [v for v in inst.component.parameters
                      if inst.info.variables[v].causality == "structuralParameter"]
        if inst.version == 3 and structural:   # the instance's own counts: its arrays were resized
            counts = [c_size_t(), c_size_t()]
            for count, name in zip(counts, ("fmi3GetNumberOfContinuousStates", "fmi3GetNumberOfEventIndicators")):
                inst.check(name, inst.raw(name)(inst.handle, byref(count)))
            self.nx, self.nz = counts[0].value, counts[1].value
        self.needs_completed_step = bool(md.modelExchange.needsCompletedIntegratorStep)
        self.x = (c_double * max(self.nx, 1))()
        self.dx = (c_double * max(self.nx, 1))()
        self.z = (c_double * max(self.nz, 1))()
        self.x_np = np.ctypeslib.as_array(self.x)[:self.nx]
        self.dx_np = np.ctypeslib.as_array(self.dx)[:self.nx]
        self.z_np = np.ctypeslib.as_array(self.z)[:self.nz]
        p, h = inst.prefix, inst.handle
        self.handle = h
        self._names = {"time": f"{p}SetTime", "set_x": f"{p}SetContinuousStates",
                       "get_x": f"{p}GetContinuousStates", "z": f"{p}GetEventIndicators",
                       "dx": f"{p}GetDerivatives" if self.version == 2 else "fmi3GetContinuousStateDerivatives",
                       "completed": f"{p}CompletedIntegratorStep", "event_mode": f"{p}EnterEventMode",
                       "continuous_mode": f"{p}EnterContinuousTimeMode",
                       "update": "fmi2NewDiscreteStates" if self.version == 2 else "fmi3UpdateDiscreteStates",
                       "nominals": f"{p}GetNominalsOfContinuousStates"}
        self._fn = {k: inst.raw(v) for k, v in self._names.items()}

    def call(self, key, *args, t=None):
        if self.inst.failure is not None:   # after an error or fatal the FMU gets no more calls; its first error
            raise self.inst.failure         # is the one reported (a solver retries after a failed evaluation)
        self.inst.check(self._names[key], self._fn[key](self.handle, *args), t)

    def set_time(self, t):
        self.call("time", t, t=t)

    def set_states(self, values, t):
        if self.nx:
            self.x_np[:] = values
            self.call("set_x", self.x, self.nx, t=t)

    def get_states(self, t):
        if self.nx:
            self.call("get_x", self.x, self.nx, t=t)
        return self.x_np

    def derivatives(self, t):
        if self.nx:
            self.call("dx", self.dx, self.nx, t=t)
        return self.dx_np

    def indicators(self, t):
        if self.nz:
            self.call("z", self.z, self.nz, t=t)
        return self.z_np

    def nominals(self, t):
        """The nominal values of the continuous states (FMI GetNominalsOfContinuousStates)."""
        out = (c_double * max(self.nx, 1))()
        if self.nx:
            self.call("nominals", out, self.nx, t=t)
        return np.ctypeslib.as_array(out)[:self.nx].copy()

    def completed_step(self, t):
        """(enter event mode, terminate) after an accepted solver step (not called when the FMU says so)."""
        if not self.needs_completed_step:
            return False, False
        enter, terminate = (c_int(), c_int()) if self.version == 2 else (c_bool(), c_bool())
        self.call("completed", 1, byref(enter), byref(terminate), t=t)
        return bool(enter.value), bool(terminate.value)

    def enter_event_mode(self, t):
        self.call("event_mode", t=t)

    def enter_continuous_mode(self, t):
        self.call("continuous_mode", t=t)

    def update_discrete(self, t):
        """One discrete update: (more needed, terminate, state values changed, next event time or inf)."""
        if self.version == 2:
            info = fmi2EventInfo()
            self.call("update", byref(info), t=t)
            more, term, changed = info.newDiscreteStatesNeeded, info.terminateSimulation, info.valuesOfContinuousStatesChanged
            defined, next_time = info.nextEventTimeDefined, info.nextEventTime
        else:
            flags = [c_bool() for _ in range(5)]
            next_t = c_double()
            self.call("update", *map(byref, flags), byref(next_t), t=t)
            more, term, _, changed, defined = (f.value for f in flags)
            next_time = next_t.value
        return bool(more), bool(term), bool(changed), (next_time if defined else np.inf)


class Partition:
    """The ME components as one slave: one ODE over their concatenated states, integrated from t to t + h."""

    def __init__(self, plan, instances, layout):
        self.plan, self.layout, self.store = plan, layout, layout.store
        self.models = [MeModel(i) for i in instances]        # in feedthrough order
        # continuous time: the continuous inputs only; event mode: every input (discrete ones may be set only then)
        self.setters = [layout.continuous_setters[m.name] for m in self.models]
        self.event_setters = [layout.setters[m.name] for m in self.models]
        self.discrete = [i for m in self.models for i in layout.discrete_inputs[m.name]]
        self.discrete_before = self._discrete_values()
        self.getters = [layout.getters[m.name] for m in self.models]
        self.record_getters = [layout.record_getters[m.name] for m in self.models]
        offsets = np.cumsum([0] + [m.nx for m in self.models])
        self.x_slices = [slice(a, b) for a, b in zip(offsets[:-1], offsets[1:])]
        zoff = np.cumsum([0] + [m.nz for m in self.models])
        self.z_slices = [slice(a, b) for a, b in zip(zoff[:-1], zoff[1:])]
        self.nx, self.nz = int(offsets[-1]), int(zoff[-1])
        names = {m.name for m in self.models}
        internal = [l for l in plan.links if l.source and l.source[0] in names and l.to[0] in names
                    and layout.where[l.source] == "float"]
        self.loop_slots = np.array(sorted({layout.slot[l.source] for l in internal}), dtype=np.intp)
        self.iterate = len(self.loop_slots) > 0
        me_signals = [l for l in layout.signals if l.to[0] in names]
        self.signal_slots = np.array([layout.signal_slot[id(l)] for l in me_signals], dtype=np.intp)
        self.signal_functions = [l.signal for l in me_signals]
        self.saved_signals = np.zeros(len(me_signals))
        self.external = np.array(sorted({layout.slot[l.source] for l in plan.links if l.source
                                         and l.to[0] in names and l.source[0] not in names
                                         and layout.where[l.source] == "float"}
                                        | {s for (c, v), s in layout.constant.items() if c in names
                                           and layout.constant_where[(c, v)] == "float"}), dtype=np.intp)
        self.external_before = self.store[self.external].copy()
        self.held = any(l.source and l.to[0] in names and l.source[0] not in names for l in plan.links)
        self.breaks = sorted({b for l in me_signals for b in l.breaks}
                             | {plan.start + e.tick * plan.step for e in plan.events if e.component in names})
        self.settings = plan.model_exchange
        self.h = plan.step
        self.t_last = plan.start + (plan.steps - 1) * plan.step if plan.short_last_step else np.inf
        self.time = plan.start
        self.next_event = np.inf
        self.terminated_at = None    # the time an FMU ended the simulation (step returned TERMINATED) ...
        self.terminated_by = None    # ... and its name
        self.reset_pending = False   # a clocked event happened: the solver restarts at the next step
        self.solver = None
        self.compiled = None         # the solver in C (cosim.me_kernel.CompiledSolver), or None ...
        self.why_not = None          # ... and why not
        self.x = np.zeros(self.nx)
        self.dx = np.zeros(self.nx)
        self.z = np.zeros(self.nz)

    # evaluation ------------------------------------------------------------------------------------------------
    def _signals_at(self, t):
        for j, f in enumerate(self.signal_functions):
            self.store[self.signal_slots[j]] = f(np.array([t]))[0]

    def _discrete_values(self):
        return [i.current(self.layout) for i in self.discrete]

    def propagate(self, t, event=False):
        """Resolve the connections among the ME instances at time t (states and time already set). event: the
        instances are in event mode, and their discrete inputs are set too."""
        store = self.store
        for m in self.models:
            if m.inst.failure is not None:
                raise m.inst.failure
        if len(self.signal_slots):
            self._signals_at(t)
        setters = self.event_setters if event else self.setters
        for sweep in range(self.settings["loop_iterations"]):
            before = store[self.loop_slots] if self.iterate else None
            for m, set_inputs, get_outputs in zip(self.models, setters, self.getters):
                m.inst.check(self.layout.names[(m.name, "set")], set_inputs(t), t)
                m.inst.check(self.layout.names[(m.name, "get")], get_outputs(t), t)
            if not self.iterate:
                return
            after = store[self.loop_slots]
            if sweep and np.all(np.abs(after - before) <= LOOP_TOLERANCE * (1.0 + np.abs(after))):
                return
        raise Failure(None, PARTITION, Status.ERROR, t,
                      message=f"the connections among the Model Exchange components "
                              f"{', '.join(m.name for m in self.models)} did not settle in "
                              f"{self.settings['loop_iterations']} sweeps (an algebraic loop)")

    def set_point(self, t, x):
        """Set time and states of every instance and resolve the connections."""
        for m, s in zip(self.models, self.x_slices):
            m.set_time(t)
            m.set_states(x[s], t)
        self.propagate(t)

    def derivatives(self, t, x):
        self.set_point(t, x)
        for m, s in zip(self.models, self.x_slices):
            self.dx[s] = m.derivatives(t)
        return self.dx

    def indicators(self, t, x):
        self.set_point(t, x)
        for m, s in zip(self.models, self.z_slices):
            self.z[s] = m.indicators(t)
        return self.z

    def states(self, t):
        for m, s in zip(self.models, self.x_slices):
            self.x[s] = m.get_states(t)
        return self.x

    def absolute_tolerances(self, t):
        """Per state: solver.atol when given, else rtol x the state's nominal (as fmpy.simulate_fmu)."""
        atol, rtol = self.settings["atol"], self.settings["rtol"]
        if atol is not None:
            return np.full(self.nx, atol)
        nominals = np.concatenate([m.nominals(t) for m in self.models]) if self.nx else np.zeros(0)
        return rtol * nominals

    # lifecycle -------------------------------------------------------------------------------------------------
    def start(self, t):
        """After exitInitializationMode: event iteration, continuous-time mode, the solver at the initial state."""
        if self._event_iteration(t, enter=False):   # FMI 2 and 3 leave initialization in event mode
            raise Failure(None, PARTITION, Status.ERROR, t,
                          message="an FMU asked to terminate in the initial event iteration")
        self.external_before = self.store[self.external].copy()
        self.solver = make_solver(self, t)
        self.compiled = self.solver if isinstance(self.solver, me_kernel.CompiledSolver) else None
        self.discrete_before = self._discrete_values()

    def clocked_event(self, t, prepare, finish):
        """An event the master starts at t (input clocks ticking, cosim.clocks): every instance enters event mode,
        prepare() sets the clocks and clocked inputs, the discrete states are updated, finish() reads the clocked
        outputs; back to continuous time, and the solver restarts at the next step. True: an FMU ended the
        simulation."""
        for m in self.models:
            m.enter_event_mode(t)
        self.propagate(t, event=True)
        prepare()
        ended = self._event_iteration(t, enter=False, finish=finish)
        self.reset_pending = True
        return ended

    def _event_iteration(self, t, enter=True, finish=None):
        """Event mode, discrete updates until none is needed, back to continuous time; the next time event.
        finish: called after the updates, still in event mode."""
        if enter:
            for m in self.models:
                m.enter_event_mode(t)
        self.propagate(t, event=True)
        next_event = np.inf
        for _ in range(EVENT_ITERATIONS):
            more = False
            for m in self.models:
                need, terminate, _, next_time = m.update_discrete(t)
                if terminate:
                    self.terminated_by = m.name
                    return True
                more |= need
                next_event = min(next_event, next_time)
            self.propagate(t, event=True)
            if not more:
                break
        else:
            raise Failure(None, PARTITION, Status.ERROR, t,
                          message=f"the event iteration did not settle in {EVENT_ITERATIONS} iterations")
        if finish is not None:
            finish()
        for m in self.models:
            m.enter_continuous_mode(t)
        self.next_event = next_event
        if self.compiled is not None:   # the C step goes on with it (called back from there)
            self.compiled.p.next_event = next_event
        self.propagate(t)
        if self.discrete:
            self.discrete_before = self._discrete_values()   # what the event mode set
        return False

    # the slave functions ---------------------------------------------------------------------------------------
    def slave(self):
        return Slave(name=PARTITION, set=self.set, step=self.step, get=self.get, record_get=self.record_get,
                     set_name="", step_name="integrate", get_name="")

    def set(self, t):
        return 0

    def get(self, t):
        return 0

    def record_get(self, t):
        for m, get in zip(self.models, self.record_getters):
            m.inst.check(self.layout.names[(m.name, "get")], get(t), t)
        return 0

    def step(self, t):
        """Integrate from t to t + h (to the stop time in a shorter last step); 0, or TERMINATED; FMI failures
        raise cosim.errors.Failure."""
        t_end = t + self.h if t < self.t_last else self.plan.stop_time
        if len(self.signal_slots):
            self.saved_signals[:] = self.store[self.signal_slots]
        if self.reset_pending:   # a clocked event at t changed the discrete states (cosim.clocks)
            self.reset_pending = False
            self.solver.reset(t, self.states(t))
        if self.discrete:
            now = self._discrete_values()
            if now != self.discrete_before:   # a discrete input changed: set it in event mode
                self.discrete_before = now
                if self._event_iteration(t):
                    self.terminated_at = t
                    return TERMINATED
                self.solver.reset(t, self.states(t))
        if self.compiled is not None:   # the rest in C (cosim/me_kernel.c me_step)
            status = self.compiled.step(t)
            if status == 0 and len(self.signal_slots):
                self.store[self.signal_slots] = self.saved_signals
            return status
        external = self.store[self.external]
        if not np.array_equal(external, self.external_before):   # a CS output or an input event moved an input
            self.external_before = external
            x = self.states(t)
            self.set_point(t, x)
            self.solver.reset(t, x)
        while self.time < t_end - 1e-12 * max(1.0, abs(t_end)):
            # held inputs jump at every communication point: the solver must not step past one
            horizon = t_end if self.held else self._next_break(self.time, self.plan.stop)
            t_stop = min(horizon, self.next_event)
            root, stopped, t_reached, x = self.solver.advance(self.time, min(t_end, t_stop), t_stop)
            # a stop at a signal break is an event when discrete inputs may have jumped there
            root = root or stopped and bool(self.discrete) and self._break_at(t_reached)
            self.time = t_reached
            self.set_point(t_reached, x)
            step_event = False
            for m in self.models:
                enter, terminate = m.completed_step(t_reached)
                if terminate:
                    self.terminated_at, self.terminated_by = t_reached, m.name
                    return TERMINATED
                step_event |= enter
            time_event = t_reached >= self.next_event - 1e-12 * max(1.0, abs(t_reached))
            if root or time_event or step_event:
                if self._event_iteration(t_reached):
                    self.terminated_at = t_reached
                    return TERMINATED
                self.solver.reset(t_reached, self.states(t_reached))
            elif self._break_at(t_reached):
                self.solver.reset(t_reached, x)
        self.time = t_end
        if len(self.signal_slots):
            self.store[self.signal_slots] = self.saved_signals
        return 0

    def _next_break(self, t, limit):
        """The first signal breakpoint or event time after t, at most `limit`."""
        for b in self.breaks:
            if b > t + 1e-12 * max(1.0, abs(t)):
                return min(b, limit)
        return limit

    def _break_at(self, t):
        return any(abs(b - t) <= 1e-12 * max(1.0, abs(t)) for b in self.breaks)
