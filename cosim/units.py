"""Unit resolution and conversion.

A unit is an SI base-unit exponent vector (kg, m, s, A, K, mol, cd, rad) with factor and offset, as in the FMI
UnitDefinitions: value_SI = factor * value + offset. A unit name is looked up first in the FMU's UnitDefinitions,
then parsed from Modelica-style unit strings ("N.m", "km/h", "rad/s2", "kN.m") with the table below.
"""
import math
import re
from collections import namedtuple

Unit = namedtuple("Unit", "exponents factor offset")

BASE_NAMES = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def _unit(factor=1.0, offset=0.0, **exponents):
    return Unit(tuple(exponents.get(b, 0) for b in BASE_NAMES), factor, offset)


# symbols known without UnitDefinitions
SYMBOLS = {
    "1": _unit(),
    "%": _unit(0.01),
    "g": _unit(1e-3, kg=1),
    "m": _unit(m=1),
    "s": _unit(s=1),
    "A": _unit(A=1),
    "K": _unit(K=1),
    "mol": _unit(mol=1),
    "cd": _unit(cd=1),
    "rad": _unit(rad=1),
    "deg": _unit(math.pi / 180.0, rad=1),
    "rev": _unit(2.0 * math.pi, rad=1),
    "rpm": _unit(2.0 * math.pi / 60.0, rad=1, s=-1),
    "min": _unit(60.0, s=1),
    "h": _unit(3600.0, s=1),
    "Hz": _unit(s=-1),
    "N": _unit(kg=1, m=1, s=-2),
    "J": _unit(kg=1, m=2, s=-2),
    "W": _unit(kg=1, m=2, s=-3),
    "Pa": _unit(kg=1, m=-1, s=-2),
    "bar": _unit(1e5, kg=1, m=-1, s=-2),
    "V": _unit(kg=1, m=2, s=-3, A=-1),
    "Ohm": _unit(kg=1, m=2, s=-3, A=-2),
    "degC": _unit(1.0, 273.15, K=1),
}

PREFIXES = {"G": 1e9, "M": 1e6, "k": 1e3, "h": 1e2, "d": 1e-1, "c": 1e-2, "m": 1e-3, "u": 1e-6, "n": 1e-9, "p": 1e-12}

_TOKEN = re.compile(r"^([A-Za-z%]+|1)(-?\d+)?$")


def _symbol(symbol):
    if symbol in SYMBOLS:
        return SYMBOLS[symbol]
    if len(symbol) > 1 and symbol[0] in PREFIXES and symbol[1:] in SYMBOLS:
        base = SYMBOLS[symbol[1:]]
        return Unit(base.exponents, base.factor * PREFIXES[symbol[0]], 0.0)
    return None


def parse_unit(name):
    """Parse a unit string like 'kN.m', 'km/h', 'rad/s2' into a Unit, or return None if it is not understood."""
    if not name:
        return None
    parts = name.strip().split("/")
    exponents = [0] * len(BASE_NAMES)
    factor = 1.0
    offset = 0.0
    tokens = 0
    for i, part in enumerate(parts):
        sign = 1 if i == 0 else -1
        for token in part.split("."):
            match = _TOKEN.match(token)
            if not match:
                return None
            unit = _symbol(match.group(1))
            if unit is None:
                return None
            power = int(match.group(2) or 1) * sign
            exponents = [e + power * u for e, u in zip(exponents, unit.exponents)]
            factor *= unit.factor ** power
            offset = unit.offset
            tokens += 1
    if tokens > 1 or len(parts) > 1:
        offset = 0.0  # offsets only apply to a lone unit such as degC
    return Unit(tuple(exponents), factor, offset)


def unit_definitions(model_description):
    """{unit name: Unit} from an fmpy ModelDescription's UnitDefinitions (units with a BaseUnit only)."""
    units = {}
    for u in model_description.unitDefinitions:
        b = u.baseUnit
        if b is None:
            continue
        units[u.name] = Unit(tuple(int(getattr(b, n)) for n in BASE_NAMES), float(b.factor), float(b.offset))
    return units


def resolve(name, definitions=None):
    """The Unit for `name`: from `definitions` ({name: Unit}) if defined there, else parsed; None if unknown."""
    if definitions and name in definitions:
        return definitions[name]
    return parse_unit(name)


class UnitMismatch(Exception):
    """Two units cannot be converted into each other; str() says why."""


def conversion(from_unit, to_unit, from_definitions=None, to_definitions=None):
    """(scale, offset) so that value_to = scale * value_from + offset.

    A missing unit on either end, or the same unit name on both ends, converts as identity (1.0, 0.0).
    Raises UnitMismatch for unknown units or different dimensions.
    """
    if not from_unit or not to_unit or from_unit == to_unit:
        return 1.0, 0.0
    a = resolve(from_unit, from_definitions)
    b = resolve(to_unit, to_definitions)
    for name, unit in ((from_unit, a), (to_unit, b)):
        if unit is None:
            raise UnitMismatch(f"unknown unit '{name}'")
    if a.exponents != b.exponents:
        raise UnitMismatch("different dimensions")
    scale = a.factor / b.factor
    offset = (a.offset - b.offset) / b.factor
    if abs(scale - 1.0) < 1e-15:
        scale = 1.0
    if abs(offset) < 1e-15:
        offset = 0.0
    return scale, offset


def recorded_units(plan):
    """{recorded column: unit, or None} of a Plan: the contract's unit for a block's port (results are
    recorded in it), else the FMU's own."""
    return {column: plan.components[comp].scenario_unit(var) for column, comp, var in plan.outputs}
