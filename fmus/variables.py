"""FMU variables and how a block's are made: from its port contract and from ``models.params`` metadata.

The mechanism only; which variables each block has is its descriptor's (fmus.blocks).
"""
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field

from fmus.contracts_io import load_contract


@dataclass
class Var:
    """One FMU variable. ``enum`` (item names) makes it an FMI Enumeration, values 1..n."""
    name: str
    causality: str
    unit: str = "1"
    description: str = ""
    start: object = 0.0
    variability: str = None
    min: float = None
    max: float = None
    enum: tuple = None
    depends_on: tuple = ()  # inputs an output depends on directly (direct feedthrough)
    attr: str = field(default=None)

    def __post_init__(self):
        if self.variability is None:
            self.variability = "continuous" if self.causality in ("input", "output") else "fixed"
        if self.attr is None:
            self.attr = attribute_name(self.name)


def attribute_name(name):
    """The Python attribute of a variable in a slave: K[1] -> K_1, Le[1,2] -> Le_1_2."""
    return name.replace("[", "_").replace(",", "_").replace("]", "")


def c_name(name):
    """C identifier of a variable name (the native build's VR_<name>): K[1] -> K_1, der(x3[2]) -> der_x3_2."""
    return re.sub(r"\W+", "_", name).strip("_")


POSITIVE_MIN = math.ulp(0.0)  # the smallest double above 0: rule "positive" as a declared min (FMI's min is inclusive)
RULE_MIN = {"nonnegative": 0.0, "positive": POSITIVE_MIN}


def contract_vars(block):
    """Vars for the contract's ports; each output's direct feedthrough is the contract's ``depends_on``."""
    c = load_contract(block)
    out = [Var(p["name"], "input", p["unit"], p["description"], 0.0, min=p.get("min"), max=p.get("max"))
           for p in c["inputs"]]
    out += [Var(p["name"], "output", p["unit"], p["description"], 0.0, depends_on=tuple(p.get("depends_on", ())))
            for p in c["outputs"]]
    return out


def params_vars(described, prefix=""):
    """Parameter Vars from ``models.params.describe`` metadata; a rule becomes the variable's declared min, so
    that an importer checks it before the run."""
    out = []
    for name, meta in described.items():
        desc = meta["description"]
        low = RULE_MIN.get(meta["rule"])
        out.append(Var(prefix + name, "parameter", meta["unit"], desc, float(meta["default"]), min=low))
    return out


@dataclass(frozen=True)
class BlockDeclaration:
    description: str
    variables: list


class BuiltOnFirstRead(Mapping):
    """{key: value}, each value built by its function when first read."""

    def __init__(self, builders):
        self._builders, self._built = builders, {}

    def __getitem__(self, key):
        if key not in self._built:
            self._built[key] = self._builders[key]()
        return self._built[key]

    def __iter__(self):
        return iter(self._builders)

    def __len__(self):
        return len(self._builders)
