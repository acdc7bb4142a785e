"""The exchange: the stores every value passes through, and the raw setters and getters per instance.

Three stores keep every FMI type exact (cosim.values): the *store*, one float64 array (slot 0 is time), holds
Float64/Real and every type a float64 holds exactly (Float32, integers up to 32 bits, Boolean, FMI 2
Enumeration); the *wide* store, int64 (UInt64 as its bit pattern), holds Int64, UInt64 and FMI 3 Enumeration;
the *objects* list holds String and Binary values. In each: every instance's read variables (connected sources
first, then recorded-only ones), then (float store) the input signals, then constant slots (inputs overridden
by events or recorded without a driver). Per instance and access type there is one raw get and one raw set call
into preallocated ctypes buffers; Float64 inputs are gathered from the store with np.take and unit-converted
with one multiply/add when needed. The stores hold values in the FMUs' units; recorded columns are
store[src] * scale + offset, in the plan's boundary units (a contract's, for a block).
"""
from ctypes import POINTER, c_bool, c_char_p, c_double, c_float, c_size_t, c_uint, c_uint8, cast, string_at

import numpy as np

from .errors import Failure, Status
from .instance import access
from .values import store_of, value_range

STORE_IDS = {"float": 0, "wide": 1, "object": 2}
FLOAT32_MAX = 3.4028234663852886e38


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
    """The inputs of one access type of one instance: value references, where each value comes from, conversion.

    entries: [(value reference, store name, slot, scale, offset)], one per value. `checked`: the values are
    rounded and range-checked for the input's type (input signals and `convert: true` connections into
    integers, Float32 or Boolean)."""

    def __init__(self, ctype, entries, kind="Float64", checked=False):
        n = len(entries)
        self.n = n
        self.ctype = ctype
        self.kind = kind                          # canonical FMI type of the inputs (cosim.values)
        self.target = store_of(kind) if ctype is not c_double else "float"
        self.entry_vr = [e[0] for e in entries]
        vrs = list(dict.fromkeys(self.entry_vr))   # an array's value reference once, for all its values
        self.nvr = len(vrs)
        self.vr = (c_uint * self.nvr)(*vrs)
        self.stores = np.array([STORE_IDS[e[1]] for e in entries], dtype=np.int8)
        self.src = np.array([e[2] for e in entries], dtype=np.intp)
        self.scale = np.array([e[3] for e in entries], dtype=float)
        self.offset = np.array([e[4] for e in entries], dtype=float)
        self.convert = bool(np.any(self.scale != 1.0) or np.any(self.offset != 0.0))
        self.checked = checked
        self.range = value_range(kind)
        self.plain = self.target == "float" and not np.any(self.stores)   # every value from the float store
        if self.target == "object":
            self.buffer = self.values = None
        else:
            self.buffer = (ctype * n)()
            self.values = np.ctypeslib.as_array(self.buffer) if ctype is not c_bool else \
                np.frombuffer(self.buffer, dtype=np.bool_)
        self.tmp = self.values if ctype is c_double else np.zeros(n)

    def current(self, layout):
        """The values these inputs would be set to now, as a tuple (to see whether they changed)."""
        out = []
        for i in range(self.n):
            s = self.src[i]
            if self.stores[i] == 0:
                out.append(float(layout.store[s] * self.scale[i] + self.offset[i]))
            elif self.stores[i] == 1:
                out.append(layout.wide_value(s))
            else:
                out.append(layout.objects[s])
        return tuple(out)

    def retarget(self, i, store, slot):
        """Entry i now reads `slot` of `store` unconverted (an event overrode it)."""
        self.stores[i], self.src[i], self.scale[i], self.offset[i] = STORE_IDS[store], slot, 1.0, 0.0
        self.plain = self.target == "float" and not np.any(self.stores)


def out_of_range(name, values, inputs, t):
    """cosim.errors.Failure naming the first value that the input's type cannot take (NaN, outside its range)."""
    lo, hi = inputs.range if inputs.range else (-FLOAT32_MAX, FLOAT32_MAX)
    for i, x in enumerate(values):
        if not lo <= x <= hi:
            x = float(x)
            shown = int(x) if x.is_integer() else x
            what = (f"is not a {inputs.kind} value" if x != x else
                    f"is outside the range of {inputs.kind} ({lo:g} .. {hi:g})")
            return Failure(None, f"{name}: input value reference {inputs.entry_vr[i]}", Status.ERROR, t,
                           message=f"{shown} {what}; the run stops rather than wrap or clip it")
    return None


def make_setter(fn, handle, inputs, store, fmi3, layout=None, name=""):
    """A function t -> status that gathers, converts and sets one access type's inputs with one raw call."""
    if inputs.target == "object" or not inputs.plain or inputs.target == "wide":
        return _typed_setter(fn, handle, inputs, layout, fmi3, name)
    take, multiply, add, copyto, rint = np.take, np.multiply, np.add, np.copyto, np.rint
    vr, n, buf, src, scale, offset, tmp, values = (inputs.vr, inputs.n, inputs.buffer, inputs.src, inputs.scale,
                                                   inputs.offset, inputs.tmp, inputs.values)
    nvr = inputs.nvr
    convert = inputs.convert
    direct = inputs.ctype is c_double
    integer = inputs.ctype is not c_double and inputs.ctype is not c_float   # integers and Boolean: rounded
    checked = inputs.checked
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
            if integer:
                rint(tmp, out=tmp)
            if checked:
                failure = _check(tmp, inputs, name, t)
                if failure:
                    raise failure
            copyto(values, tmp, casting="unsafe")
        return fn(handle, vr, nvr, buf, *extra)
    return set_inputs


def _check(values, inputs, name, t):
    """cosim.errors.Failure for the first value the input's type cannot take, or None (values already rounded)."""
    if inputs.kind == "Float32":
        bad = np.isfinite(values) & (np.abs(values) > FLOAT32_MAX)   # inf and nan stay inf and nan in Float32
    elif inputs.kind == "Boolean":
        bad = np.isnan(values)
    else:
        lo, hi = inputs.range
        bad = ~((values >= lo) & (values <= hi))
    if not np.any(bad):
        return None
    i = int(np.argmax(bad))
    return out_of_range(name, [values[i]], _one(inputs, i), t)


def _typed_setter(fn, handle, inputs, layout, fmi3, name):
    """The setter of inputs fed from the wide or object store, or of Int64/UInt64/String/Binary inputs: each
    value taken from its own store, exactly."""
    n, vr, nvr = inputs.n, inputs.vr, inputs.nvr
    extra = (n,) if fmi3 else ()
    kind = inputs.kind

    def gather_numbers(t):
        """The values as float64 (float store sources) or exact Python ints (wide store sources)."""
        store = layout.store
        out = []
        for i in range(n):
            s, k, o = inputs.src[i], inputs.scale[i], inputs.offset[i]
            if inputs.stores[i] == 0:
                out.append(float(store[s] * k + o))
            elif k != 1.0 or o != 0.0:
                out.append(float(layout.wide_value(s)) * k + o)
            else:
                out.append(layout.wide_value(s))
        return out

    if inputs.target == "object":
        keep = []
        if kind == "String":
            def set_strings(t):
                data = [str(layout.objects[s]).encode("utf-8") for s in inputs.src]
                buf = (c_char_p * n)(*data)
                return fn(handle, vr, nvr, buf, *extra)
            return set_strings

        def set_binary(t):
            data = [bytes(layout.objects[s]) for s in inputs.src]
            keep[:] = [(c_uint8 * max(len(d), 1)).from_buffer_copy(d or b"\0") for d in data]
            sizes = (c_size_t * n)(*[len(d) for d in data])
            pointers = (POINTER(c_uint8) * n)(*[cast(b, POINTER(c_uint8)) for b in keep])
            return fn(handle, vr, nvr, sizes, pointers, n)
        return set_binary

    values, buf = inputs.values, inputs.buffer
    lo, hi = inputs.range if inputs.range else (None, None)
    integer = inputs.range is not None

    def set_numbers(t):
        raw = gather_numbers(t)
        for i, x in enumerate(raw):
            if integer:
                if isinstance(x, float):
                    if x != x:
                        raise out_of_range(name, [x], _one(inputs, i), t)
                    x = int(np.rint(x)) if abs(x) < 2.0 ** 65 else x
                if not (isinstance(x, int) and lo <= x <= hi):
                    raise out_of_range(name, [float(x)], _one(inputs, i), t)
                raw[i] = x
            elif inputs.kind == "Float32" and inputs.checked and abs(x) > FLOAT32_MAX and np.isfinite(x):
                raise out_of_range(name, [float(x)], _one(inputs, i), t)
        if inputs.ctype is c_bool:
            values[:] = [bool(x) for x in raw]
        else:
            for i, x in enumerate(raw):
                values[i] = x
        return fn(handle, vr, nvr, buf, *extra)
    return set_numbers


class _one:
    """One entry of an Inputs, for an out-of-range message."""

    def __init__(self, inputs, i):
        self.entry_vr, self.kind, self.range = [inputs.entry_vr[i]], inputs.kind, inputs.range


def make_getter(fn, handle, vrs, ctype, store, first, fmi3, layout=None, where="float", count=None):
    """A function t -> status reading variables of one access type into their store from slot `first` on, with
    one raw call. count: the number of values (more than len(vrs) when there are arrays)."""
    nvr = len(vrs)
    n = nvr if count is None else count
    vr = (c_uint * nvr)(*vrs)
    extra = (n,) if fmi3 else ()
    if where == "object":
        objects = layout.objects
        if ctype is c_char_p:
            buf = (c_char_p * n)()

            def get_strings(t):
                status = fn(handle, vr, nvr, buf, *extra)
                for i in range(n):
                    objects[first + i] = (buf[i] or b"").decode("utf-8", "replace")
                return status
            return get_strings
        sizes = (c_size_t * n)()
        pointers = (POINTER(c_uint8) * n)()

        def get_binary(t):
            status = fn(handle, vr, nvr, sizes, pointers, n)
            for i in range(n):
                objects[first + i] = string_at(pointers[i], sizes[i]) if sizes[i] else b""
            return status
        return get_binary
    if where == "wide":
        buf = (ctype * n)()
        values = np.ctypeslib.as_array(buf)
        view = (layout.wide_u if values.dtype == np.uint64 else layout.wide)[first:first + n]
        copyto = np.copyto

        def get_wide(t):
            status = fn(handle, vr, nvr, buf, *extra)
            copyto(view, values)
            return status
        return get_wide
    if ctype is c_double:
        buf = (c_double * n).from_buffer(store, first * 8)  # the FMU writes straight into the store
        if fmi3:
            return lambda t: fn(handle, vr, nvr, buf, n)
        return lambda t: fn(handle, vr, nvr, buf)
    buf = (ctype * n)()
    values = np.ctypeslib.as_array(buf) if ctype is not c_bool else np.frombuffer(buf, dtype=np.bool_)
    view = store[first:first + n]
    copyto = np.copyto

    def get_values(t):
        status = fn(handle, vr, nvr, buf, *extra)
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
    """Slots of the stores and the per-instance exchange functions for a plan.

    After construction: store (float64), wide (int64; wide_u the same memory as uint64), objects (list), slot
    {(component, variable): slot in its store}, where {(component, variable): 'float' | 'wide' | 'object'},
    signals (the signal links, in slot order from signal_first), constant {(component, variable): slot},
    setters/getters/record_getters {name: t -> status} (getters read the connected sources only, record_getters
    every read variable), names {(name, 'set'|'get'): FMI function name for messages}, rec_src/rec_scale/
    rec_offset for the recorded columns of the float store (the others read `zero` there) and typed_columns
    [(column index, store, slot)] for the recorded columns of the wide and object stores.
    """

    def __init__(self, plan, instances):
        self.links_to = {l.to: l for l in plan.links}
        self.derivatives = None         # cosim.interpolation.DerivativeExchange, when the plan has one
        self.kinds = {}                 # (component, variable) -> canonical FMI type
        self.where = {}
        counts = self._read_slots(plan)
        n = counts["float"]
        self.signals = [l for l in plan.links if l.signal is not None]
        self.signal_first = n
        n += len(self.signals)
        counts["float"] = n
        counts = self._constant_slots(plan, counts)
        self.zero = counts["float"]            # a slot that stays 0.0: the float column of a typed recorded value
        self.store = np.zeros(counts["float"] + 1)
        self.wide = np.zeros(counts["wide"], dtype=np.int64)
        self.wide_u = self.wide.view(np.uint64)
        self.objects = [None] * counts["object"]
        self.wide_unsigned = np.zeros(len(self.wide), dtype=bool)   # wide slots holding a UInt64
        for table, where in ((self.slot, self.where), (self.constant, self.constant_where)):
            for cv, s in table.items():
                if where[cv] == "wide" and self.kind(plan, *cv) == "UInt64":
                    self.wide_unsigned[s] = True
        for (c, v), s in self.constant.items():
            self.write(c, v, plan.components[c].start_value(v))
        self.signal_slot = {id(l): self.signal_first + i for i, l in enumerate(self.signals)}
        self.inputs = {}                # (component, variable) -> (Inputs, index)
        self.setters, self.getters, self.record_getters, self.names = {}, {}, {}, {}
        self.clocked_setters, self.clocked_getters = {}, {}   # (component, clock) -> t -> status (cosim.clocks)
        self.continuous_setters = {}    # Model Exchange instances: the setter of their continuous inputs only
        self.group_setters = {}         # (component, 'start' | 'end'): the inputs of a step set in two parts
        self.discrete_inputs = {}       # ... and the Inputs of their discrete ones (set in event mode)
        for inst in instances:
            self._wire(plan, inst)
        self._recording(plan)

    def kind(self, plan, c, v):
        k = self.kinds.get((c, v))
        if k is None:
            k = self.kinds[(c, v)] = plan.components[c].kind(v)
        return k

    def _read_slots(self, plan):
        """Slots of every read variable (float slot 0 = time), grouped by access type; returns the next free
        slot of each store."""
        comps = plan.components
        self.slot = {}                          # (component, variable) -> slot of a read variable
        reads = {name: [] for name in comps}    # per component: connected sources first, then recorded-only
        for l in plan.links:                    # variables, not elements: an array is read whole
            base = comps[l.source[0]].flat_index(l.source[1])[0] if l.source else None
            if l.source and base not in reads[l.source[0]]:
                reads[l.source[0]].append(base)
        self.connected = {name: set(variables) for name, variables in reads.items()}
        for _, c, v in plan.outputs:
            base = comps[c].flat_index(v)[0]
            if self.kind(plan, c, v) == "Clock":   # a clock's column counts its ticks (clock_slot)
                continue
            if comps[c].info.variables[v].causality != "input" and base not in reads[c]:
                reads[c].append(base)
        self.read_groups = {}
        self.sizes = {}                         # (component, variable) -> number of values (arrays: > 1)
        counts = {"float": 1, "wide": 0, "object": 0}
        for name, variables in reads.items():
            groups = {}
            for v in variables:   # a clocked variable is read when its clock ticks: a group per clock
                clock = comps[name].clock_of(v) if comps[name].clocked else None
                key = access(comps[name].info, v) + ((clock,) if clock else ())
                groups.setdefault(key, []).append(v)
            self.read_groups[name] = groups
            for group in groups.values():
                where = store_of(self.kind(plan, name, group[0]))
                for v in group:
                    size = self.sizes[(name, v)] = comps[name].size(v)
                    for k, e in enumerate(comps[name].elements(v)):
                        self.slot[(name, e)] = counts[where] + k
                        self.where[(name, e)] = where
                    self.slot[(name, v)], self.where[(name, v)] = counts[where], where
                    counts[where] += size
        return counts

    def _constant_slots(self, plan, counts):
        """Slots of inputs overridden by events or recorded without a driver; returns the next free slots."""
        comps = plan.components
        self.constant = {}
        self.clock_slot = {}            # (component, clock) -> float slot counting its ticks (a recorded clock)
        for _, c, v in plan.outputs:
            if self.kind(plan, c, v) == "Clock" and (c, v) not in self.clock_slot:
                self.clock_slot[(c, v)] = counts["float"]
                counts["float"] += 1
        wanted = [(e.component, e.variable) for e in plan.events if e.kind == "input"]
        wanted += [(c, v) for _, c, v in plan.outputs if comps[c].info.variables[v].causality == "input"
                   and (c, v) not in self.links_to and (c, v) not in self.clock_slot]
        # an array input is set whole: its elements nothing drives keep their start values in constant slots
        self.fillers = set()
        for c, v in list(self.links_to) + [(e.component, e.variable) for e in plan.events if e.kind == "input"]:
            base, i = comps[c].flat_index(v)
            if i is not None:
                self.fillers |= {(c, e) for e in comps[c].elements(base) if (c, e) not in self.links_to}
        wanted += sorted(self.fillers)
        self.constant_where = {}
        for cv in wanted:
            if cv not in self.constant:
                where = store_of(self.kind(plan, *cv))
                self.constant[cv] = counts[where]
                self.constant_where[cv] = where
                counts[where] += 1
        return counts

    def write(self, component, variable, value):
        """Write a typed value into the constant slot of an input (an event, or its start value)."""
        s = self.constant[(component, variable)]
        where = self.constant_where[(component, variable)]
        if where == "float":
            self.store[s] = float(value)
        elif where == "wide":
            if value >= 2 ** 63:
                self.wide_u[s] = value
            else:
                self.wide[s] = value
        else:
            self.objects[s] = value

    def wide_value(self, slot):
        """The exact Python int in a wide slot: its int64 value, or its uint64 value when it holds a UInt64."""
        return int(self.wide_u[slot]) if self.wide_unsigned[slot] else int(self.wide[slot])

    def _source(self, l):
        """(store, slot) the value of link `l` comes from."""
        if l.source:
            return self.where[l.source], self.slot[l.source]
        return "float", self.signal_slot[id(l)]

    def _wire(self, plan, inst):
        """The setter (inputs each step), getter (connected sources) and record getter of one instance."""
        name = inst.name
        entries, checked = {}, {}
        me = getattr(inst, "model_exchange", False)

        comp = plan.components[name]
        schedule = getattr(plan, "schedule", None)
        phases = schedule.groups.get(name) if schedule is not None else None

        def key_of(v):
            """The setter group of input v: its access type; for Model Exchange also whether it is continuous
            (discrete inputs are set in event mode only, cosim.model_exchange); for a clocked input its clock;
            for a component whose inputs are set in two parts (cosim.rates), the part ('start' for inputs no
            connection drives)."""
            key = access(inst.info, v)
            key = key + (inst.info.variables[v].variability == "continuous",) if me else key
            if phases is not None:
                return key + ("phase", phases.get(v, "start"))
            clock = comp.clock_of(v) if comp.clocked else None
            return key + ("clock", clock) if clock else key
        for l in plan.links:
            if l.to[0] == name:
                where, src = self._source(l)
                scale, offset = (l.scale, l.offset) if l.source else (1.0, 0.0)
                key = key_of(l.to[1])
                entries.setdefault(key, []).append((l.to[1], where, src, scale, offset))
                # values that need rounding or a range check: signals and declared conversions
                checked[key] = checked.get(key, False) or l.signal is not None or bool(getattr(l, "convert", False))
        for (c, v), s in self.constant.items():
            if c == name and (c, v) not in self.links_to and ((c, v) in self.fillers or any(
                    e.variable == v and e.component == c for e in plan.events)):
                entries.setdefault(key_of(v), []).append((v, self.constant_where[(c, v)], s, 1.0, 0.0))
        comp = plan.components[name]
        position = {}
        for items in entries.values():   # an array's values together, in its row-major order
            for v, *_ in items:
                position.setdefault(comp.flat_index(v)[0], len(position))
            items.sort(key=lambda item: (position[comp.flat_index(item[0])[0]], comp.flat_index(item[0])[1] or 0))
        fmi3 = inst.version == 3
        setters, continuous, clocked, parts = [], [], {}, {}
        self.discrete_inputs[name] = []
        for key, items in entries.items():
            kind, ctype = key[:2]
            clock = key[-1] if len(key) > 2 and key[-2] == "clock" else None
            rows = [(inst.info.variables[v].valueReference, w, s, k, o) for v, w, s, k, o in items]
            inputs = Inputs(ctype, rows, kind=self.kind(plan, name, items[0][0]), checked=checked.get(key))
            for i, item in enumerate(items):
                self.inputs[(name, item[0])] = (inputs, i)
            setter = make_setter(inst.raw(f"{inst.prefix}Set{kind}"), inst.handle, inputs, self.store, fmi3, self,
                                 f"{name}: {inst.prefix}Set{kind}")
            if clock:   # set only when its clock ticks (cosim.clocks)
                clocked.setdefault(clock, []).append(setter)
                continue
            setters.append(setter)
            if phases is not None:
                parts.setdefault(key[-1], []).append(setter)
            if me and key[2]:
                continuous.append(setters[-1])
            elif me:
                self.discrete_inputs[name].append(inputs)
        for clock, functions in clocked.items():
            self.clocked_setters[(name, clock)] = chain(functions)
        for part, functions in parts.items():
            self.group_setters[(name, part)] = chain(functions)
        getters, record_getters = [], []
        for key, variables in self.read_groups[name].items():
            kind, ctype = key[:2]
            vrs = [inst.info.variables[v].valueReference for v in variables]
            first = self.slot[(name, variables[0])]
            where = self.where[(name, variables[0])]
            fn = inst.raw(f"{inst.prefix}Get{kind}")
            count = sum(self.sizes[(name, v)] for v in variables)
            getter = make_getter(fn, inst.handle, vrs, ctype, self.store, first, fmi3, self, where, count)
            if len(key) > 2:   # clocked: read when its clock ticks (cosim.clocks)
                self.clocked_getters[(name, key[2])] = chain([self.clocked_getters[(name, key[2])], getter]) \
                    if (name, key[2]) in self.clocked_getters else getter
                continue
            record_getters.append(getter)
            wired = [(v, vr) for v, vr in zip(variables, vrs) if v in self.connected[name]]   # a prefix
            if wired:
                getters.append(make_getter(fn, inst.handle, [vr for _, vr in wired], ctype, self.store, first, fmi3,
                                           self, where, sum(self.sizes[(name, v)] for v, _ in wired)))
        self.setters[name] = chain(setters)
        if me:
            self.continuous_setters[name] = chain(continuous)
        self.getters[name] = chain(getters)
        self.record_getters[name] = chain(record_getters)
        self.names[(name, "set")] = inst.prefix + "Set" + "/".join(dict.fromkeys(k[0] for k in entries))
        self.names[(name, "get")] = inst.prefix + "Get" + "/".join(dict.fromkeys(k[0] for k in self.read_groups[name]))

    def _recording(self, plan):
        """Recorded column j = store[rec_src[j]] * rec_scale[j] + rec_offset[j], in the plan's boundary unit
        (a contract's, for a block: plan.boundary); column 0 is time. Columns held in the wide or object store
        read the zero slot here and are listed in typed_columns."""
        rec = [(0, 1.0, 0.0)]
        self.recorded_input = {}
        self.record_boundary = {}
        self.typed_columns = []           # (column index j >= 1, store, slot)
        self.column_kinds = []            # per recorded column (time excluded): canonical FMI type
        for j, (_, c, v) in enumerate(plan.outputs, start=1):
            k, o = self.record_boundary[(c, v)] = plan.boundary(c, v)
            self.column_kinds.append(self.kind(plan, c, v))
            if (c, v) in self.clock_slot:
                where, src = "float", self.clock_slot[(c, v)]
            elif (c, v) in self.slot:
                where, src = self.where[(c, v)], self.slot[(c, v)]
            elif (c, v) in self.links_to:
                l = self.links_to[(c, v)]
                where, src = self._source(l)
                if l.source:
                    k, o = k * l.scale, k * l.offset + o
                self.recorded_input[(c, v)] = j
            else:
                where, src = self.constant_where[(c, v)], self.constant[(c, v)]
                self.recorded_input[(c, v)] = j
            if where == "float":
                rec.append((src, k, o))
            else:
                rec.append((self.zero, 1.0, 0.0))
                self.typed_columns.append((j, where, src))
        self.rec_src = np.array([r[0] for r in rec], dtype=np.intp)
        self.rec_scale = np.array([r[1] for r in rec])
        self.rec_offset = np.array([r[2] for r in rec])

    def override_input(self, component, variable, value):
        """An event: the input takes `value` from now on (source becomes its constant slot)."""
        s = self.constant[(component, variable)]
        where = self.constant_where[(component, variable)]
        self.write(component, variable, value)
        inputs, i = self.inputs[(component, variable)]
        inputs.retarget(i, where, s)
        j = self.recorded_input.get((component, variable))
        if j is not None:
            if where == "float":
                self.rec_src[j] = s
                self.rec_scale[j], self.rec_offset[j] = self.record_boundary[(component, variable)]
            else:
                self.rec_src[j], self.rec_scale[j], self.rec_offset[j] = self.zero, 1.0, 0.0
                self.typed_columns = [(jj, w, ss) if jj != j else (j, where, s) for jj, w, ss in self.typed_columns]
