"""Session set-up: make sure the FMUs in build/fmus are built from the current sources."""
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import build  # noqa: E402

FMU_DIR = ROOT / "build" / "fmus"


def _stale():
    digest = build.content_hash(build.source_files())
    import zipfile
    for block in build.BLOCKS:
        for sub in ("native/fmi2", "native/fmi3"):
            if not (FMU_DIR / sub / f"{block}.fmu").exists():
                return True
        path = FMU_DIR / "python" / f"{block}.fmu"
        if not path.exists():
            return True
        with zipfile.ZipFile(path) as z:
            if not z.read("resources/slavemodule.txt").decode().endswith(digest):
                return True
    return False


@pytest.fixture(scope="session")
def fmu_dir():
    """build/fmus, rebuilt first if any FMU is missing or older than the sources."""
    if _stale():
        assert build.main([]) == 0, "build.py reported problems"
    return FMU_DIR


@pytest.fixture(scope="session")
def python_fmus(fmu_dir):
    """{block: path} of the pythonfmu FMUs."""
    return {b: fmu_dir / "python" / f"{b}.fmu" for b in build.BLOCKS}
