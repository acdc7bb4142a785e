"""Block declarations: every FMU variable (name, causality, unit, rules, dependencies), without pythonfmu.

``DECLARATIONS[block]`` is the single declaration that the pythonfmu slaves register, that ``build.py``
writes into their modelDescription and that the native build turns into C headers: each block's descriptor's
(fmus.blocks), built when first read: only the ECU's needs its default design (scipy, about 1.5 s to import),
which the other blocks' FMUs would otherwise pay at every load. The variables' mechanism is fmus.variables.
"""
from fmus.blocks import BLOCKS, ecu_default
from fmus.variables import (POSITIVE_MIN, RULE_MIN, BlockDeclaration, Var, contract_vars,  # noqa: F401
                            params_vars, BuiltOnFirstRead)

DECLARATIONS = BuiltOnFirstRead({name: block.declaration for name, block in BLOCKS.items()})


def __getattr__(name):
    if name == "ECU_DEFAULT":
        return ecu_default()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
