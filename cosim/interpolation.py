"""Order-1 input derivatives: which inputs get one (the plan) and the exchange that sets them (the master).

An input gets a derivative when its FMU can interpolate inputs (FMI 2 ``canInterpolateInputs``; FMI 3 has no
input derivatives) and it is a Real. ``run.input_derivatives`` picks the order: 0 (the default) none, 1 every
such input. The default holds the inputs: order 1 extrapolates every coupling, and a loop whose own dynamics
are fast against the step can ring after a jump or diverge (measured examples in docs/cosim.md), so it is asked
for where it is known to help.

Per macro step from t to t + h, for an input fed by source value y (scale k, offset o of the connection):
- its source already stepped in this macro step (Gauss-Seidel, source earlier in the order): the input is set
  to k y(t) + o with slope k (y(t + h) - y(t)) / h, so it runs exactly through both values;
- else, source declares output derivatives: slope k y'(t) from GetRealOutputDerivatives / GetOutputDerivatives;
- else: slope k (y(t) - y(t - h)) / h from the last two values (0 on the first step);
- an input signal: its own slope (s(t + h-) - s(t)) / h, with s(t + h-) the left limit at the step's end (1e-9 h
  before it), so that a jump at a communication point starts the next step instead of
  being ramped over this one; an input overridden by an event: 0.

``plan.derivative_links`` is the plain list of those links; with it empty the master runs no per-step Python code
for derivatives. The exchange's tables (``receivers``, ``sources``) and state (snapshots, source rates) are what
the compiled kernel (cosim.kernel) runs from; with_derivatives leaves the exchange in ``layout.derivatives``.
"""
from ctypes import c_double, c_int, c_int32, c_uint
from dataclasses import dataclass, replace

import numpy as np

from .errors import ScenarioError
from .exchange import chain
from .model_exchange import PARTITION

ORDERS = (0, 1)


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


def derivative_links(setting, components, links):
    """The links whose input gets a derivative, for run.input_derivatives = setting (None: 0, the default).
    A Model Exchange component's input never does (it is integrated, not stepped)."""
    if setting is not None and setting not in ORDERS:
        raise ScenarioError("run.input_derivatives", f"= {setting!r}: must be 0 or 1")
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


def with_derivatives(plan, instances, layout, slaves):
    """The slaves with the input derivatives of ``plan.derivative_links`` wired in (the same slaves when there
    are none); reads the sources' output derivatives at the start time (FmiFailure if that fails). The exchange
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
    """The derivative inputs of one FMU: value references, slope kinds ('signal', 'stepped', 'own', 'last_two'),
    (Inputs, index) entries of the exchange, the links' signals (None but for 'signal') and the indices of the
    'stepped' ones, whose values are set again from the step's start snapshot."""
    vr: list
    kinds: list
    entries: list
    signals: list
    stepped: list


class DerivativeExchange:
    """Sets the input derivatives of ``plan.derivative_links`` before each doStep (see the module docstring).

    ``wrap(slave)``: the slave whose set also sets its input derivatives and whose gets also read the output
    derivatives other slaves need; the first slave's set starts each macro step (``begin``), as every fixed
    sequence starts with it."""

    def __init__(self, plan, instances, layout):
        self.h = plan.step
        self.left = plan.step * (1.0 - 1e-9)   # the step's end as a left limit: a jump there starts the next step
        self.first_name = plan.order[0]
        self.store = layout.store
        self.snapshot = layout.store.copy()   # values at the start of this macro step
        self.previous = layout.store.copy()   # ... and of the previous one
        self.first = True
        self.rates = np.zeros_like(layout.store)  # output derivatives of the sources, by store slot
        position = {n: i for i, n in enumerate(plan.order)}
        self.constant = set(layout.constant.values())
        self.setters, self.getters = {}, {}
        self.receivers = {}   # name -> Receiver: the derivative inputs of one FMU
        self.sources = {}     # name -> (value references, store slots) of the output derivatives read
        wanted = {}  # source component -> slots whose output derivative is read
        for name, inst in instances.items():
            mine = [l for l in plan.derivative_links if l.to[0] == name]
            if mine:
                self.setters[name] = self._setter(inst, mine, layout, plan, position)
            for l in mine:
                if l.source and source_has_derivative(plan.components, l):
                    wanted.setdefault(l.source[0], []).append(l.source[1])
        self.get_names = {}
        for name, variables in wanted.items():
            self.getters[name] = self._getter(instances[name], sorted(set(variables)), layout)
            self.get_names[name] = ("fmi3GetOutputDerivatives" if instances[name].version == 3
                                    else "fmi2GetRealOutputDerivatives")

    def wrap(self, slave):
        name = slave.name
        sets = ([self.begin] if slave.name == self.first_name else []) + [slave.set] + \
            ([self.setters[name]] if name in self.setters else [])
        extra = [self.getters[name]] if name in self.getters else []
        set_name, get_name = self.call_names(name, slave.set_name, slave.get_name)
        return replace(slave, set=chain(sets), get=chain([slave.get] + extra),
                       record_get=chain([slave.record_get] + extra), set_name=set_name, get_name=get_name)

    def call_names(self, name, set_name, get_name):
        """The FMI function names of `name`'s set and get calls in messages, with the derivative calls added."""
        return (set_name + ("/SetRealInputDerivatives" if name in self.setters else ""),
                get_name + (f"/{self.get_names[name]}" if name in self.getters else ""))

    def begin(self, t):
        self.previous, self.snapshot = self.snapshot, self.previous
        np.copyto(self.snapshot, self.store)
        if self.first:
            np.copyto(self.previous, self.store)
            self.first = False
        return 0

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
            if plan.algorithm == "gauss_seidel" and \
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
                if status > 1:
                    return status
            return set_derivatives(handle, vr, n, order, rate_buf)
        return set_rates

    def _getter(self, inst, variables, layout):
        n = len(variables)
        vr = (c_uint * n)(*[inst.info.variables[v].valueReference for v in variables])
        fmi3 = inst.version == 3
        order = ((c_int32 if fmi3 else c_int) * n)(*([1] * n))
        buf = (c_double * n)()
        out = np.ctypeslib.as_array(buf)
        slots = np.array([layout.slot[(inst.name, v)] for v in variables], dtype=np.intp)
        fn = inst.raw("fmi3GetOutputDerivatives" if fmi3 else "fmi2GetRealOutputDerivatives")
        handle, rates = inst.handle, self.rates
        self.sources[inst.name] = (list(vr), list(slots))

        def get_rates(t):
            status = fn(handle, vr, n, order, buf, n) if fmi3 else fn(handle, vr, n, order, buf)
            rates[slots] = out
            return status
        return get_rates
