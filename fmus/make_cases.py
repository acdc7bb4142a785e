"""Write the contracts' certification cases from ``models/``: run only on purpose.

    python -m fmus.make_cases [BLOCK ...]

Writes fmus/contracts/cases/<Block>/ for every block whose descriptor (fmus.blocks) has a case generator
(fmus/cases.py computes them; the format is described there and read by cosim/apps/certify.py).
"""
import argparse
import sys

from fmus.blocks import BLOCKS as DESCRIPTORS
from fmus.cases import ORDER, column_resonance_hz, ecu_loop  # noqa: F401  (read here by the tests)
from fmus.contracts_io import CONTRACTS

BLOCKS = {name: block.cases for name, block in DESCRIPTORS.items() if block.cases}
"""{block: function returning {file name: text} of its cases}."""


def generate(block):
    """{file name: text} of every case of `block`."""
    return BLOCKS[block]()


def cases_dir(block):
    return CONTRACTS / "cases" / block


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m fmus.make_cases", description=__doc__.split("\n\n")[0])
    ap.add_argument("blocks", nargs="*", metavar="BLOCK",
                    help=f"the blocks whose cases to write (default all: {', '.join(BLOCKS)})")
    blocks = ap.parse_args(argv).blocks or list(BLOCKS)
    unknown = [b for b in blocks if b not in BLOCKS]
    if unknown:   # checked here: argparse's choices refuse an empty list of positionals (Python < 3.12)
        ap.error(f"unknown block {', '.join(unknown)} (blocks with cases: {', '.join(BLOCKS)})")
    for block in blocks:
        folder = cases_dir(block)
        folder.mkdir(parents=True, exist_ok=True)
        for old in folder.iterdir():
            old.unlink()
        files = generate(block)
        for name, text in files.items():
            (folder / name).write_text(text)
        cases = sum(name.endswith(".yaml") for name in files)
        print(f"{block}: {cases} cases, {sum(len(t) for t in files.values()) / 1024:.0f} KiB -> {folder}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
