"""The exchange: the store every value passes through, and the raw setters and getters per instance.

The *store* is one float64 array: slot 0 is time, then every instance's read variables (connected sources
first, then recorded-only ones), the input signals and constant slots (inputs overridden by events or
recorded without a driver). Per instance and access type there is one raw get and one raw set call into
preallocated ctypes buffers; inputs are gathered from the store with np.take and unit-converted with one
multiply/add when needed. The store holds values in the FMUs' units; recorded columns are
store[src] * scale + offset, in the plan's boundary units (a contract's, for a block).
"""
from ctypes import c_bool, c_double, c_uint

import numpy as np

from .instance import access


def start_float(v):
    """A variable's start value as float (0.0 if none)."""
    if v.start is None:
        return 0.0
    if v.start in ("true", "false"):
        return 1.0 if v.start == "true" else 0.0
    try:
        return float(v.start)
    except ValueError:
        return 0.0


class Inputs:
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


def make_setter(fn, handle, inputs, store, fmi3):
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


def make_getter(fn, handle, vrs, ctype, store, first, fmi3):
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


def chain(functions):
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


class Layout:
    """Slots of the store and the per-instance exchange functions for a plan.

    After construction: store, slot {(component, variable): slot}, signals (the signal links, in slot order from
    signal_first), constant {(component, variable): slot}, setters/getters/record_getters {name: t -> status}
    (getters read the connected sources only, record_getters every read variable), names {(name, 'set'|'get'):
    FMI function name for messages} and rec_src/rec_scale/rec_offset for the recorded columns.
    """

    def __init__(self, plan, instances):
        self.links_to = {l.to: l for l in plan.links}
        self.derivatives = None         # cosim.interpolation.DerivativeExchange, when the plan has one
        n = self._read_slots(plan)
        self.signals = [l for l in plan.links if l.signal is not None]
        self.signal_first = n
        n += len(self.signals)
        n = self._constant_slots(plan, n)
        self.store = np.zeros(n)
        for (c, v), s in self.constant.items():
            self.store[s] = start_float(plan.components[c].info.variables[v])
        self.signal_slot = {id(l): self.signal_first + i for i, l in enumerate(self.signals)}
        self.inputs = {}                # (component, variable) -> (Inputs, index)
        self.setters, self.getters, self.record_getters, self.names = {}, {}, {}, {}
        for inst in instances:
            self._wire(plan, inst)
        self._recording(plan)

    def _read_slots(self, plan):
        """Slots of every read variable (slot 0 = time), grouped by access type; returns the next free slot."""
        comps = plan.components
        self.slot = {}                          # (component, variable) -> slot of a read variable
        reads = {name: [] for name in comps}    # per component: connected sources first, then recorded-only
        for l in plan.links:
            if l.source and l.source[1] not in reads[l.source[0]]:
                reads[l.source[0]].append(l.source[1])
        self.connected = {name: set(variables) for name, variables in reads.items()}
        for _, c, v in plan.outputs:
            if comps[c].info.variables[v].causality != "input" and v not in reads[c]:
                reads[c].append(v)
        self.read_groups = {}
        n = 1
        for name, variables in reads.items():
            groups = {}
            for v in variables:
                groups.setdefault(access(comps[name].info, v), []).append(v)
            self.read_groups[name] = groups
            for group in groups.values():
                for v in group:
                    self.slot[(name, v)] = n
                    n += 1
        return n

    def _constant_slots(self, plan, n):
        """Slots of inputs overridden by events or recorded without a driver; returns the next free slot."""
        comps = plan.components
        self.constant = {}
        wanted = [(e.component, e.variable) for e in plan.events if e.kind == "input"]
        wanted += [(c, v) for _, c, v in plan.outputs
                   if comps[c].info.variables[v].causality == "input" and (c, v) not in self.links_to]
        for cv in wanted:
            if cv not in self.constant:
                self.constant[cv] = n
                n += 1
        return n

    def _wire(self, plan, inst):
        """The setter (inputs each step), getter (connected sources) and record getter of one instance."""
        name = inst.name
        entries = {}
        for l in plan.links:
            if l.to[0] == name:
                src = self.slot[l.source] if l.source else self.signal_slot[id(l)]
                scale, offset = (l.scale, l.offset) if l.source else (1.0, 0.0)
                entries.setdefault(access(inst.info, l.to[1]), []).append((l.to[1], src, scale, offset))
        for (c, v), s in self.constant.items():
            if c == name and (c, v) not in self.links_to and any(e.variable == v and e.component == c
                                                                for e in plan.events):
                entries.setdefault(access(inst.info, v), []).append((v, s, 1.0, 0.0))
        fmi3 = inst.version == 3
        setters = []
        for (kind, ctype), items in entries.items():
            vrs = [(inst.info.variables[v].valueReference, s, k, o) for v, s, k, o in items]
            inputs = Inputs(ctype, vrs)
            for i, (v, _, _, _) in enumerate(items):
                self.inputs[(name, v)] = (inputs, i)
            setters.append(make_setter(inst.raw(f"{inst.prefix}Set{kind}"), inst.handle, inputs, self.store, fmi3))
        getters, record_getters = [], []
        for (kind, ctype), variables in self.read_groups[name].items():
            vrs = [inst.info.variables[v].valueReference for v in variables]
            first = self.slot[(name, variables[0])]
            fn = inst.raw(f"{inst.prefix}Get{kind}")
            record_getters.append(make_getter(fn, inst.handle, vrs, ctype, self.store, first, fmi3))
            wired = [vr for v, vr in zip(variables, vrs) if v in self.connected[name]]
            if wired:
                getters.append(make_getter(fn, inst.handle, wired, ctype, self.store, first, fmi3))
        self.setters[name] = chain(setters)
        self.getters[name] = chain(getters)
        self.record_getters[name] = chain(record_getters)
        self.names[(name, "set")] = inst.prefix + "Set" + "/".join(k for k, _ in entries)
        self.names[(name, "get")] = inst.prefix + "Get" + "/".join(k for k, _ in self.read_groups[name])

    def _recording(self, plan):
        """Recorded column j = store[rec_src[j]] * rec_scale[j] + rec_offset[j], in the plan's boundary unit
        (a contract's, for a block: plan.boundary); column 0 is time."""
        rec = [(0, 1.0, 0.0)]
        self.recorded_input = {}
        self.record_boundary = {}
        for j, (_, c, v) in enumerate(plan.outputs, start=1):
            k, o = self.record_boundary[(c, v)] = plan.boundary(c, v)
            if (c, v) in self.slot:
                rec.append((self.slot[(c, v)], k, o))
            elif (c, v) in self.links_to:
                l = self.links_to[(c, v)]
                rec.append((self.slot[l.source], k * l.scale, k * l.offset + o) if l.source else
                           (self.signal_slot[id(l)], k, o))
                self.recorded_input[(c, v)] = j
            else:
                rec.append((self.constant[(c, v)], k, o))
                self.recorded_input[(c, v)] = j
        self.rec_src = np.array([r[0] for r in rec], dtype=np.intp)
        self.rec_scale = np.array([r[1] for r in rec])
        self.rec_offset = np.array([r[2] for r in rec])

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
