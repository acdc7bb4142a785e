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
import numpy as np

from .channels import Inputs, chain, make_getter, make_setter
from .instance import access
from .values import store_of
from .manipulators import manipulated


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
        # inputs that may be overridden during the run: by an input event, or by a user's manipulator
        self.overridable = list(dict.fromkeys([(e.component, e.variable) for e in plan.events if e.kind == "input"]
                                              + manipulated(plan)))
        wanted = list(self.overridable)
        wanted += [(c, v) for _, c, v in plan.outputs if comps[c].info.variables[v].causality == "input"
                   and (c, v) not in self.links_to and (c, v) not in self.clock_slot]
        # an array input is set whole: its elements nothing drives keep their start values in constant slots
        self.fillers = set()
        for c, v in list(self.links_to) + self.overridable:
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
            if c == name and (c, v) not in self.links_to and ((c, v) in self.fillers or (c, v) in self.overridable):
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
