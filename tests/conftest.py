"""Session set-up: make sure the FMUs in build/fmus are built from the current sources; the design-hook memo
of the whole session (and of the processes tests start) goes to a temporary folder, never the user's cache."""
import os
import shutil
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import build  # noqa: E402

FMU_DIR = ROOT / "build" / "fmus"
CACHE_DIR = tempfile.mkdtemp(prefix="cosim-test-cache-")
os.environ["COSIM_CACHE_DIR"] = CACHE_DIR


def _stale():
    """True if an FMU is missing, or older than a source it is built from (models/, fmus/, build.py)."""
    fmus = [FMU_DIR / sub / f"{block}.fmu" for block in build.BLOCKS
            for sub in ("python", "native/fmi2", "native/fmi3", "native/fmi2-integer")]
    fmus += [FMU_DIR / "python" / f"{name}.fmu" for name in build.AUXILIARY]
    if not all(p.exists() for p in fmus):
        return True
    sources = [ROOT / "build.py"] + [f for pkg in ("models", "fmus") for f in (ROOT / pkg).rglob("*")
                                     if f.suffix in (".py", ".yaml", ".c", ".h")]
    return max(f.stat().st_mtime for f in sources) > min(p.stat().st_mtime for p in fmus)


@pytest.fixture(scope="session")
def fmu_dir():
    """build/fmus, rebuilt first if any FMU is missing or older than its sources."""
    if _stale():
        assert build.main([]) == 0, "build.py reported problems"
    return FMU_DIR


@pytest.fixture(scope="session")
def python_fmus(fmu_dir):
    """{block: path} of the pythonfmu FMUs."""
    return {b: fmu_dir / "python" / f"{b}.fmu" for b in build.BLOCKS}


_EXIT = {}


def pytest_sessionfinish(session, exitstatus):
    _EXIT["status"] = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    """Leave without tearing down the loaded FMU binaries: pythonfmu 0.7's library destructors can corrupt
    the heap at interpreter exit ("corrupted double-linked list"), which would turn a finished run into a
    crash. The summary is printed and every file is closed by now."""
    from cosim.loaded import remove_extracted
    remove_extracted()   # os._exit skips atexit
    if "cosim.apps.ssp_import" in sys.modules:
        sys.modules["cosim.apps.ssp_import"].remove_unpacked()
    shutil.rmtree(CACHE_DIR, ignore_errors=True)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(_EXIT.get("status", 0))
