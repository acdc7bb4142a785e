"""FMI value types: which store a value lives in, what a connection may convert, scenario values, CSV cells.

Every FMI 2 and FMI 3 type keeps its value exactly through the master:
- the float store (float64) holds Float64/Real and every type whose values a float64 holds exactly: Float32,
  the integers up to 32 bits (FMI 2 Integer is Int32), Boolean (0/1) and FMI 2 Enumeration;
- the wide store (int64, UInt64 as its bit pattern) holds Int64, UInt64 and FMI 3 Enumeration (accessed as Int64);
- the object store (a list) holds String (str) and Binary (bytes).

A connection between two types of one family is implicit when the input's type holds every value of the
output's (Int16 -> Int32, UInt8 -> Int16, Float32 -> Float64); any other numeric pair (Float64 -> Float32,
Int64 -> Int32, Integer -> Real, Boolean -> Integer) needs `convert: true` on the connection:
floats are rounded to the nearest value of the input's type, and a value outside the input's range (or NaN into
an integer) stops the run naming it. String and Binary connect only to their own type.
"""
import math

INT_RANGES = {"Int8": (-2 ** 7, 2 ** 7 - 1), "UInt8": (0, 2 ** 8 - 1), "Int16": (-2 ** 15, 2 ** 15 - 1),
              "UInt16": (0, 2 ** 16 - 1), "Int32": (-2 ** 31, 2 ** 31 - 1), "UInt32": (0, 2 ** 32 - 1),
              "Int64": (-2 ** 63, 2 ** 63 - 1), "UInt64": (0, 2 ** 64 - 1)}
FLOAT_MANTISSA = {"Float32": 24, "Float64": 53}   # integers up to 2**bits are exact
WIDE = {"Int64", "UInt64"}


def canonical(v, fmi_version):
    """The FMI 3 name of a variable's type: FMI 2 Real -> Float64, Integer -> Int32; 'Enumeration2' for an FMI 2
    enumeration (Int32 values), 'Enumeration' for FMI 3 (Int64 values)."""
    t = v.type
    if t == "Real":
        return "Float64"
    if t == "Integer":
        return "Int32"
    if t == "Enumeration" and fmi_version == 2:
        return "Enumeration2"
    return t


def family(kind):
    """'float', 'int', 'bool', 'enum', 'string', 'binary' or 'clock' of a canonical type."""
    if kind in FLOAT_MANTISSA:
        return "float"
    if kind in INT_RANGES:
        return "int"
    return {"Boolean": "bool", "Enumeration": "enum", "Enumeration2": "enum", "String": "string",
            "Binary": "binary", "Clock": "clock"}.get(kind, kind)


def store_of(kind):
    """'float', 'wide' or 'object': the store that holds values of a canonical type."""
    if kind in WIDE or kind == "Enumeration":
        return "wide"
    if kind in ("String", "Binary"):
        return "object"
    return "float"


def value_range(kind):
    """(lowest, highest) value of an integer-valued canonical type, or None for floats and the others."""
    if kind in INT_RANGES:
        return INT_RANGES[kind]
    if kind == "Enumeration":
        return INT_RANGES["Int64"]
    if kind == "Enumeration2":
        return INT_RANGES["Int32"]
    if kind == "Boolean":
        return (0, 1)
    return None


def holds(source, target):
    """Whether every value of canonical type `source` is a value of `target` (the connection is then exact)."""
    if source == target or {source, target} <= {"Enumeration", "Enumeration2"}:
        return True
    fs, ft = family(source), family(target)
    if fs == "float" and ft == "float":
        return FLOAT_MANTISSA[source] <= FLOAT_MANTISSA[target]
    if fs == "int" and ft == "int":
        lo, hi = INT_RANGES[source]
        tlo, thi = INT_RANGES[target]
        return tlo <= lo and hi <= thi
    return False   # another family (Integer -> Real, Boolean -> Integer): declared with convert: true


def convertible(source, target):
    """Whether `convert: true` makes a connection between the two canonical types possible."""
    numeric = {"float", "int", "bool", "enum"}
    return family(source) in numeric and family(target) in numeric


def parse_binary(value):
    """bytes of a scenario Binary value: hex digits, optionally after '0x', spaces allowed ("0x48 65 6c")."""
    if not isinstance(value, str):
        raise ValueError("expected a string of hex digits like \"0x48656c6c6f\"")
    text = value.strip()
    if text[:2].lower() == "0x":
        text = text[2:]
    try:
        return bytes.fromhex(text)
    except ValueError:
        raise ValueError(f"{value!r} is not hex digits (write Binary values like \"0x48656c6c6f\")") from None


def typed(kind, value, items=None):
    """A scenario value as the Python value of canonical type `kind` (float, int, bool, str or bytes); raises
    ValueError naming the constraint. items: {name: value} of an enumeration."""
    is_int = isinstance(value, int) and not isinstance(value, bool)
    is_number = is_int or isinstance(value, float)
    fam = family(kind)
    if fam == "float" and is_number:
        x = float(value)
        if kind == "Float32" and math.isfinite(x) and abs(x) > 3.4028234663852886e38:
            raise ValueError(f"{value!r} is outside the range of Float32")
        return x
    if fam == "int" and (is_int or isinstance(value, float) and value.is_integer()):
        lo, hi = INT_RANGES[kind]
        if not lo <= int(value) <= hi:
            raise ValueError(f"{value!r} is outside the range of {kind} ({lo} .. {hi})")
        return int(value)
    if fam == "bool" and isinstance(value, bool):
        return value
    if fam == "string" and isinstance(value, (str, int, float)) and not isinstance(value, bool):
        return str(value)
    if fam == "binary":
        return parse_binary(value)
    if fam == "enum":
        items = items or {}
        if isinstance(value, str) and value in items:
            return items[value]
        if is_int and (value in items.values() or not items):
            return value
        raise ValueError(f"{value!r} is not an item ({', '.join(items)})")
    expected = {"float": "a number", "int": "an integer", "bool": "true or false", "string": "a string"}
    raise WrongType(expected.get(fam, fam), value)


class WrongType(ValueError):
    """A scenario value of another kind than the variable's type takes (a string for a number, ...)."""

    def __init__(self, expected, value):
        self.expected, self.value = expected, value
        super().__init__(f"expected {expected}, got {value!r}")


def start_value(v, kind):
    """The model description's start value of a scalar variable as its Python value (0 / '' / b'' if none)."""
    return parse_start(v.start, kind)


def parse_start(text, kind):
    """A start attribute's text (one value) as the Python value of canonical type `kind`."""
    fam = family(kind)
    if fam == "string":
        return text or ""
    if fam == "binary":
        return bytes.fromhex(text) if text else b""
    if text is None:
        return 0.0 if fam == "float" else 0
    if fam == "bool":
        return 1 if text in ("true", "1") else 0
    if fam == "float":
        return float(text)
    try:
        return int(text)
    except ValueError:
        return int(float(text))


# --- results.csv cells ------------------------------------------------------------------------------------------

def csv_kind(kind):
    """How results.csv writes a column of canonical type `kind`: 'float' (shortest repr that reads back bit for
    bit), 'float32' (the shortest Float32 text), 'int', 'string' (quoted) or 'binary' (0x and hex)."""
    if kind == "Float32":
        return "float32"
    fam = family(kind)
    if fam == "float":
        return "float"
    if fam in ("string", "binary"):
        return fam
    return "int"


def quote(text):
    """A CSV cell for a string: always quoted, quotes doubled."""
    return '"' + text.replace('"', '""') + '"'


def hex_cell(data):
    return "0x" + bytes(data).hex()
