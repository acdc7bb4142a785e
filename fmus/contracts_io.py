"""Read the block port contracts (``fmus/contracts/*.yaml``) into FMU variable declarations."""
from pathlib import Path

import yaml

CONTRACTS = Path(__file__).with_name("contracts")


def load_contract(block):
    """The contract dict of a block: {'block', 'description', 'inputs', 'outputs'}."""
    path = CONTRACTS / f"{block}.yaml"
    with open(path) as f:
        return yaml.safe_load(f)


def contract_vars(block):
    """Vars for the contract's ports; each output's direct feedthrough is the contract's ``depends_on``."""
    from fmus.declarations import Var
    c = load_contract(block)
    out = [Var(p["name"], "input", p["unit"], p["description"], 0.0, min=p.get("min"), max=p.get("max"))
           for p in c["inputs"]]
    out += [Var(p["name"], "output", p["unit"], p["description"], 0.0, depends_on=tuple(p.get("depends_on", ())))
            for p in c["outputs"]]
    return out
