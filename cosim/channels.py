"""The raw setters and getters of one instance: values gathered from a store into preallocated ctypes
buffers and set in one call, or read in one call and scattered into a store, with unit conversion and the
range checks of FMI's declared bounds (cosim.exchange lays the stores out and builds these per instance)."""
from ctypes import POINTER, c_bool, c_char_p, c_double, c_float, c_size_t, c_uint, c_uint8, cast, string_at

import numpy as np

from .errors import Failure, Status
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
