"""FMI adapters of the EPS blocks: thin pythonfmu slaves over ``models/`` plus the shared glue.

``BLOCKS`` maps each block name to the module and class of its slave. ``AUXILIARY`` does the same for FMUs
that are not blocks (no contract, Python backend only): the driver arm of the iterated-coupling scenario.
Both are read from the blocks' descriptors (fmus.blocks) when first asked for, so that importing a light
module of the package (fmus.distribution, fmus.contracts_io) does not import models/.
"""


def __getattr__(name):
    if name in ("BLOCKS", "AUXILIARY"):
        from fmus import blocks
        return {block.name: block.slave for block in getattr(blocks, name).values()}
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
