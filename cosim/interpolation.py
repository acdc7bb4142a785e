"""Input derivatives: which inputs get them (the plan) and the exchange that sets them (the master).

An input gets derivatives when its FMU can interpolate inputs (FMI 2 ``canInterpolateInputs``; FMI 3 has no
input derivatives) and it is a Real. ``run.input_derivatives`` picks the order: 0 (the default) none, 1 every
such input its slope, 3 the cubic Hermite interpolant of its source over the step. The default holds the
inputs: order 1 extrapolates every coupling, and a loop whose own dynamics are fast against the step can ring
after a jump or diverge (measured examples in docs/cosim.md), so it is asked for where it is known to help.

Order 1, per macro step from t to t + h, for an input fed by source value y (scale k, offset o of the connection):
- its source already stepped in this macro step (Gauss-Seidel, source earlier in the order): the input is set
  to k y(t) + o with slope k (y(t + h) - y(t)) / h, so it runs exactly through both values;
- else, source declares output derivatives: slope k y'(t) from GetRealOutputDerivatives / GetOutputDerivatives;
- else: slope k (y(t) - y(t - h)) / h from the last two values (0 on the first step);
- an input signal: its own slope (s(t + h-) - s(t)) / h, with s(t + h-) the left limit at the step's end (1e-9 h
  before it), so that a jump at a communication point starts the next step instead of
  being ramped over this one; an input overridden by an event: 0.

Order 3: the input follows k p + o, p the cubic with p(0) = y(t), dp/ds(0) = y'(t), p(h) = y(t + h) and
dp/ds(h) = y'(t + h), the derivatives read with GetRealOutputDerivatives / GetOutputDerivatives after each
step; the master sets the input's derivatives of order 1, 2 and 3 at t. Where an input signal jumps or kinks
(its breaks) or an event sets a value, the slopes read after the last step are left limits: at a step that
starts there each source's output derivatives are read again once its new inputs are set (right limits). A source without output derivatives,
or a receiver that takes order 1 only (its component's ``input_derivative_order``, from the block contract or
the scenario; default 1, all that FMI 2's canInterpolateInputs promises), gets the line through the two end
values; a receiver that does not interpolate holds the end value. An input signal gets the cubic through s(t),
s(t + h/3), s(t + 2h/3) and s(t + h-). The end values of a source that steps after its receiver are not known
when the receiver steps: cosim.iteration guesses them,
writes the guesses into the store (values) and ``rates`` (derivatives), and re-runs the step from the saved
FMU states until they agree. Every order-3 link reads its end values there, whether its source has stepped or
is being iterated.

``plan.derivative_links`` is the plain list of those links; with it empty the master runs no per-step Python code
for derivatives. The exchange's tables (``receivers``, ``sources``) and state (snapshots, source rates) are what
the compiled kernel (cosim.kernel) runs from, for order 1; with_derivatives leaves the exchange in
``layout.derivatives``.
"""
from ctypes import c_double, c_int, c_int32, c_uint
from dataclasses import dataclass, replace

import numpy as np

from .errors import ScenarioError, Status
from .channels import chain
from .model_exchange import PARTITION

ORDERS = (0, 1, 3)
HERMITE = 3   # the order whose inputs follow the cubic between both ends of the step
WARNING = int(Status.WARNING)   # a raw call's status above this fails it (a plain int: the hot path)


def interpolates(component):
    """Whether the co-simulation FMU takes order-1 input derivatives."""
    info = component.info
    cs = info.model_description.coSimulation
    return (component.interface == "co_simulation" and info.fmi_version == 2 and cs is not None
            and bool(getattr(cs, "canInterpolateInputs", False)))


def output_derivative_order(component):
    cs = component.info.model_description.coSimulation
    if component.interface != "co_simulation" or cs is None:
        return 0
    return int(getattr(cs, "maxOutputDerivativeOrder", 0) or 0)


def input_order(component):
    """The highest input derivative order the component's FMU takes here: 3 or 1."""
    return 3 if (component.input_order or 1) >= 3 else 1


def derivative_links(setting, components, links):
    """The links whose input gets derivatives, for run.input_derivatives = setting (None: 0, the default).
    A Model Exchange component's input never does (it is integrated, not stepped)."""
    if setting is not None and (isinstance(setting, bool) or setting not in ORDERS):
        raise ScenarioError("run.input_derivatives", f"= {setting!r}: must be 0, 1 or 3")
    if not setting:
        return []
    chosen = []
    for l in links:
        comp = components[l.to[0]]
        if not interpolates(comp) or comp.info.variables[l.to[1]].type != "Real":
            continue
        chosen.append(l)
    return chosen


def source_has_derivative(components, link):
    src = components[link.source[0]]
    return output_derivative_order(src) >= 1 and src.info.variables[link.source[1]].type in ("Real", "Float64")


def cubic(components, link):
    """Whether an order-3 link gets the cubic (else the line through the end values)."""
    return input_order(components[link.to[0]]) >= 3 and (link.signal is not None
                                                         or source_has_derivative(components, link))


def signal_weights(h, left):
    """W such that W @ (s(0), s(h/3), s(2h/3), s(left)) are the 1st, 2nd and 3rd derivatives at 0 of the cubic
    through those four points."""
    nodes = np.array([0.0, h / 3.0, 2.0 * h / 3.0, left])
    V = np.column_stack([nodes ** k / f for k, f in enumerate((1.0, 1.0, 2.0, 6.0))])
    return np.linalg.inv(V)[1:]


def hermite_derivatives(v0, d0, v1, d1, h):
    """The 1st, 2nd and 3rd derivatives at 0 of the cubic with value v0 and slope d0 at 0, v1 and d1 at h."""
    a = v1 - v0 - h * d0
    b = d1 - d0
    return d0, 6.0 * a / h ** 2 - 2.0 * b / h, -12.0 * a / h ** 3 + 6.0 * b / h ** 2


def with_derivatives(plan, instances, layout, slaves):
    """The slaves with the input derivatives of ``plan.derivative_links`` wired in (the same slaves when there
    are none); reads the sources' output derivatives at the start time (a Failure if that fails). The exchange
    is kept as layout.derivatives (the compiled kernel runs from it)."""
    if not plan.derivative_links:
        return slaves
    exchange = layout.derivatives = DerivativeExchange(plan, instances, layout)
    for name, get in exchange.getters.items():
        inst = instances[name]
        inst.check(exchange.get_names[name], get(plan.start), plan.start)
    return [exchange.wrap(s) for s in slaves]


@dataclass
class Receiver:
    """The order-1 derivative inputs of one FMU, the table the compiled kernel runs from: value references,
    kinds ('signal', 'stepped', 'own', 'last_two'), (Inputs, index) entries of the exchange, the links' signals
    (None but for signals) and the indices of the 'stepped' ones, whose values are set again from the step's
    start snapshot."""
    vr: list
    kinds: list
    entries: list
    signals: list
    stepped: list


class DerivativeExchange:
    """Sets the input derivatives of ``plan.derivative_links`` before each doStep (see the module docstring).

    ``wrap(slave)``: the slave whose set also sets its input derivatives and whose gets also read the output
    derivatives other slaves need; the first slave's set starts each macro step (``begin``), as every fixed
    sequence starts with it, unless an algorithm that re-runs steps calls ``begin`` itself (``own_begin``)."""

    def __init__(self, plan, instances, layout):
        self.h = plan.step
        self.left = plan.step * (1.0 - 1e-9)   # the step's end as a left limit: a jump there starts the next step
        self.first_name = plan.order[0]
        self.store = layout.store
        self.snapshot = layout.store.copy()   # values at the start of this macro step
        self.previous = layout.store.copy()   # ... and of the previous one
        self.first = True
        self.rates = np.zeros_like(layout.store)  # output derivatives of the sources, by store slot
        self.start_rates = self.rates.copy()      # ... at the start of this macro step (order 3)
        self.order = plan.input_derivative_order
        self.own_begin = False   # True: the algorithm calls begin() at each macro step's start
        # order 3: the times where an input signal jumps or kinks or an event sets a value. The slopes read
        # after the last step are left limits there: each source's are read again once its new inputs are set.
        self.breaks = np.array(sorted({b for l in plan.links if l.signal is not None for b in l.breaks}
                                      | {plan.start + e.tick * plan.step for e in plan.events}), dtype=float)
        self.at_break = False
        self.rereaders = {}   # name -> t -> status: read the source's output derivatives into start_rates
        position = {n: i for i, n in enumerate(plan.order)}
        self.constant = set(layout.constant.values())
        self.setters, self.getters = {}, {}
        self.receivers = {}   # name -> Receiver: the derivative inputs of one FMU (order 1)
        self.sources = {}     # name -> (value references, store slots) of the output derivatives read
        wanted = {}  # source component -> slots whose output derivative is read
        for name, inst in instances.items():
            mine = [l for l in plan.derivative_links if l.to[0] == name]
            if mine:
                make = self._hermite_setter if self.order == HERMITE else self._setter
                self.setters[name] = make(inst, mine, layout, plan, position)
            for l in mine:
                if l.source and source_has_derivative(plan.components, l):
                    wanted.setdefault(l.source[0], []).append(l.source[1])
        self.get_names = {}
        for name, variables in wanted.items():
            self.getters[name] = self._getter(instances[name], sorted(set(variables)), layout)
            if self.order == HERMITE and len(self.breaks):
                self.rereaders[name] = self._getter(instances[name], sorted(set(variables)), layout,
                                                    into=self.start_rates)
            self.get_names[name] = ("fmi3GetOutputDerivatives" if instances[name].version == 3
                                    else "fmi2GetRealOutputDerivatives")

    def wrap(self, slave):
        name = slave.name
        sets = ([self._begin_in_set] if slave.name == self.first_name else []) + [slave.set] + \
            ([self.setters[name]] if name in self.setters else []) + \
            ([self._at_break(self.rereaders[name])] if name in self.rereaders else [])
        extra = [self.getters[name]] if name in self.getters else []
        set_name, get_name = self.call_names(name, slave.set_name, slave.get_name)
        return replace(slave, set=chain(sets), get=chain([slave.get] + extra),
                       record_get=chain([slave.record_get] + extra), set_name=set_name, get_name=get_name)

    def call_names(self, name, set_name, get_name):
        """The FMI function names of `name`'s set and get calls in messages, with the derivative calls added."""
        return (set_name + ("/SetRealInputDerivatives" if name in self.setters else ""),
                get_name + (f"/{self.get_names[name]}" if name in self.getters else ""))

    def begin(self, t):
        """Start a macro step: the values (and, order 3, the output derivatives) at its start are kept."""
        self.previous, self.snapshot = self.snapshot, self.previous
        np.copyto(self.snapshot, self.store)
        if self.order == HERMITE:
            np.copyto(self.start_rates, self.rates)
            self.at_break = bool(len(self.breaks)) and bool(np.any(np.abs(self.breaks - t) <= 1e-9 * self.h))
        if self.first:
            np.copyto(self.previous, self.store)
            self.first = False
        return 0

    def _begin_in_set(self, t):
        return 0 if self.own_begin else self.begin(t)

    def _at_break(self, reread):
        def maybe(t):
            return reread(t) if self.at_break else 0
        return maybe

    def _setter(self, inst, mine, layout, plan, position):
        n = len(mine)
        vr = (c_uint * n)(*[inst.info.variables[l.to[1]].valueReference for l in mine])
        order = (c_int * n)(*([1] * n))
        rate_buf = (c_double * n)()
        rates = np.ctypeslib.as_array(rate_buf)
        set_derivatives = inst.raw("fmi2SetRealInputDerivatives")
        set_real = inst.raw("fmi2SetReal")
        handle, h, left = inst.handle, self.h, self.left

        def kind(l):
            if l.signal is not None:
                return "signal"
            if not plan.algorithm_class.reads_previous_point and \
                    position.get(l.source[0], position.get(PARTITION, -1)) < position[l.to[0]]:
                return "stepped"   # its source stepped before this instance: value and secant set here
            return "own" if source_has_derivative(plan.components, l) else "last_two"
        kinds = [kind(l) for l in mine]
        stepped = [i for i, k in enumerate(kinds) if k == "stepped"]
        value_vr = (c_uint * len(stepped))(*[vr[i] for i in stepped])
        value_buf = (c_double * len(stepped))()
        values = np.ctypeslib.as_array(value_buf) if stepped else None
        entries = [layout.inputs[l.to] for l in mine]   # (Inputs, index): follows event overrides
        self.receivers[inst.name] = Receiver(vr=list(vr), kinds=kinds, entries=entries,
                                             signals=[l.signal for l in mine], stepped=stepped)
        constant = self.constant
        items = list(zip(kinds, entries, [l.signal for l in mine]))
        store, source_rates = self.store, self.rates

        def set_rates(t):
            snap, prev = self.snapshot, self.previous
            for i, (what, (inputs, j), signal) in enumerate(items):
                src, k = inputs.src[j], inputs.scale[j]
                if src in constant:
                    rates[i] = 0.0
                elif what == "signal":
                    a, b = signal(np.array([t, t + left]))
                    rates[i] = (b - a) / left
                elif what == "stepped":
                    rates[i] = k * (store[src] - snap[src]) / h
                elif what == "own":
                    rates[i] = k * source_rates[src]
                else:
                    rates[i] = k * (snap[src] - prev[src]) / h
            if stepped:
                for m, i in enumerate(stepped):
                    inputs, j = entries[i]
                    values[m] = snap[inputs.src[j]] * inputs.scale[j] + inputs.offset[j]
                status = set_real(handle, value_vr, len(stepped), value_buf)
                if status > WARNING:
                    return status
            return set_derivatives(handle, vr, n, order, rate_buf)
        return set_rates

    def _hermite_setter(self, inst, mine, layout, plan, position):
        """Order 3: every input's value at the step's start and its derivatives of order 1-3 (or 1, for a line)."""
        entries = [layout.inputs[l.to] for l in mine]
        cubics = [cubic(plan.components, l) for l in mine]
        degree = [3 if c else 1 for c in cubics]
        var_vr = [inst.info.variables[l.to[1]].valueReference for l in mine]
        m = sum(degree)
        vr = (c_uint * m)(*[v for v, d in zip(var_vr, degree) for _ in range(d)])
        order = (c_int * m)(*[k for d in degree for k in range(1, d + 1)])
        buf = (c_double * m)()
        valued = [i for i, l in enumerate(mine) if l.signal is None]   # a signal's value is set by the exchange
        value_vr = (c_uint * len(valued))(*[var_vr[i] for i in valued])
        value_buf = (c_double * len(valued))()
        first = [int(f) for f in np.cumsum([0] + degree[:-1])]
        set_derivatives, set_real = inst.raw("fmi2SetRealInputDerivatives"), inst.raw("fmi2SetReal")
        handle, h, left = inst.handle, self.h, self.left
        weights = signal_weights(h, left)
        store, rates, constant = self.store, self.rates, self.constant
        items = list(zip(first, cubics, entries, [l.signal for l in mine]))

        cached = [None, {}]   # the signals' derivatives, computed once per macro step (t)

        def signal_derivatives(t, f, is_cubic, signal):
            if cached[0] != t:
                cached[0], cached[1] = t, {}
            if f not in cached[1]:
                samples = signal(np.array([t, t + h / 3.0, t + 2.0 * h / 3.0, t + left]))
                cached[1][f] = tuple(weights @ samples) if is_cubic else ((samples[3] - samples[0]) / left,)
            return cached[1][f]

        def set_derivatives_3(t):
            snap, snap_rates = self.snapshot, self.start_rates
            for f, is_cubic, (inputs, j), signal in items:
                src = int(inputs.src[j])
                if src in constant:
                    for i in range(f, f + (3 if is_cubic else 1)):
                        buf[i] = 0.0
                elif signal is not None:
                    for i, d in enumerate(signal_derivatives(t, f, is_cubic, signal), f):
                        buf[i] = d
                else:
                    k = float(inputs.scale[j])
                    v0, v1 = snap.item(src), store.item(src)
                    if is_cubic:
                        d1, d2, d3 = hermite_derivatives(v0, snap_rates.item(src), v1, rates.item(src), h)
                        buf[f], buf[f + 1], buf[f + 2] = k * d1, k * d2, k * d3
                    else:
                        buf[f] = k * (v1 - v0) / h
            for n, i in enumerate(valued):
                inputs, j = entries[i]
                value_buf[n] = snap.item(int(inputs.src[j])) * float(inputs.scale[j]) + float(inputs.offset[j])
            if valued:
                status = set_real(handle, value_vr, len(valued), value_buf)
                if status > WARNING:
                    return status
            return set_derivatives(handle, vr, m, order, buf)
        return set_derivatives_3

    def _getter(self, inst, variables, layout, into=None):
        """t -> status: read the output derivatives of `variables` into self.rates (or `into`), by store slot."""
        n = len(variables)
        vr = (c_uint * n)(*[inst.info.variables[v].valueReference for v in variables])
        fmi3 = inst.version == 3
        order = ((c_int32 if fmi3 else c_int) * n)(*([1] * n))
        buf = (c_double * n)()
        out = np.ctypeslib.as_array(buf)
        slots = np.array([layout.slot[(inst.name, v)] for v in variables], dtype=np.intp)
        fn = inst.raw("fmi3GetOutputDerivatives" if fmi3 else "fmi2GetRealOutputDerivatives")
        handle, rates = inst.handle, (self.rates if into is None else into)
        if into is None:
            self.sources[inst.name] = (list(vr), list(slots))

        def get_rates(t):
            status = fn(handle, vr, n, order, buf, n) if fmi3 else fn(handle, vr, n, order, buf)
            rates[slots] = out
            return status
        return get_rates
