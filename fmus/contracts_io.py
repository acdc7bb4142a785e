"""Read the block port contracts (``fmus/contracts/*.yaml``); fmus.declarations turns them into variables."""
from pathlib import Path

import yaml

CONTRACTS = Path(__file__).with_name("contracts")


def load_contract(block):
    """The contract dict of a block: {'block', 'description', 'inputs', 'outputs'}."""
    path = CONTRACTS / f"{block}.yaml"
    with open(path) as f:
        return yaml.safe_load(f)

