"""Declarative parameter sets: each field carries its unit, description and validity rule.

The same metadata feeds validation here and the FMU variable descriptions in ``fmus/``.
"""
import dataclasses
import math

RULES = {
    "positive": (lambda x: x > 0, "must be > 0"),
    "nonnegative": (lambda x: x >= 0, "must be >= 0"),
    "any": (lambda x: True, "must be finite"),
}


def param(default, unit, description, rule="any", assumption=False):
    """A dataclass field with physical metadata."""
    return dataclasses.field(default=default, metadata={
        "unit": unit, "description": description, "rule": rule, "assumption": assumption})


def validate(obj):
    """Raise ValueError naming the first field that is not finite or breaks its rule."""
    for f in dataclasses.fields(obj):
        if "rule" not in f.metadata:
            continue
        value = getattr(obj, f.name)
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"{type(obj).__name__}.{f.name} = {value!r}: must be a number") from None
        check, text = RULES[f.metadata["rule"]]
        if not math.isfinite(value):
            raise ValueError(f"{type(obj).__name__}.{f.name} = {value!r}: must be finite")
        if not check(value):
            raise ValueError(f"{type(obj).__name__}.{f.name} = {value!r}: {text}")


def describe(cls):
    """{field name: metadata dict with 'default'} for a parameter dataclass."""
    return {f.name: dict(f.metadata, default=f.default) for f in dataclasses.fields(cls)
            if "unit" in f.metadata}
