"""What this distribution registers with cosim (entry point group `cosim.blocks`, see pyproject.toml).

cosim reads this when no project folder declares blocks (a [tool.cosim.blocks] table in the scenario's folder or
the working directory): an installed user's scenarios then find the three EPS blocks, their contracts and cases,
the ECU's design hook and the shipped example scenarios. The FMUs are built for the machine they run on, on first
use, into the user's cache folder (the design memo's, cosim.memo.cache_dir: $COSIM_CACHE_DIR, else
$XDG_CACHE_HOME/cosim or ~/.cache/cosim), under blocks/eps-cosim-<version>-<hash of the sources>: a new version or
an edited source gets new FMUs, never stale ones. In a clone (a source checkout beside its pyproject.toml) the
FMUs are the clone's build/fmus, which build.py writes.
"""
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent   # the folder holding the packages models/, fmus/ and cosim/


def in_clone():
    """True in a source checkout (the packages beside pyproject.toml and build.py), False when installed."""
    return (ROOT / "pyproject.toml").is_file() and (ROOT / "build.py").is_file()


def fmu_dir():
    """Where this distribution's FMUs are built."""
    if in_clone():
        return ROOT / "build" / "fmus"
    from importlib.metadata import PackageNotFoundError, version
    from cosim.memo import cache_dir
    from fmus.builder import sources_hash
    try:
        release = version("eps-cosim")
    except PackageNotFoundError:
        release = "0"
    return cache_dir() / "blocks" / f"eps-cosim-{release}-{sources_hash()}" / "fmus"


def blocks():
    """The [tool.cosim.blocks]-style table of this distribution, with its root (cosim.registry); the
    implementations (the ECU's design hook) are the blocks' descriptors' (fmus.blocks)."""
    from fmus.blocks import BLOCKS
    return {
        "root": str(ROOT),
        "contracts": "fmus/contracts",
        "fmus": str(fmu_dir()),
        "contracts_env": "EPS_CONTRACTS_DIR",   # these environment variables replace the two folders
        "fmus_env": "EPS_FMU_DIR",
        "default_backend": "native",
        "backends": {"native": {"path": "native/fmi{fmi_version}/{block}.fmu", "fmi_versions": [2, 3]},
                     "python": {"path": "python/{block}.fmu", "fmi_versions": [2]},
                     # the FMI 2 native FMUs with Enumerations as Integers, for libcosim and Ecos
                     "native_integer": {"path": "native/fmi2-integer/{block}.fmu", "fmi_versions": [2]}},
        "build": "fmus.builder:build",
        "build_on_first_use": True,
        "build_command": "python build.py" if in_clone() else "cosim build",
        "scenarios": "cosim/scenarios",
        "implementations": {name: dict(block.implementation) for name, block in BLOCKS.items() if block.implementation},
    }
