"""A disk memo of design-hook results.

A hook's result is taken to be a pure function of the hook's name ("module:function"), its arguments and the
source code of the hook's top-level package. The memo key is exactly that: the name, the canonical JSON of the
arguments and a SHA-256 over every .py file of the package (found with importlib.util.find_spec, without
importing it); for a hook that is a plain module, over every .py file beside it (the siblings it may import).
A hit therefore imports nothing of the hook's package.

Entries are JSON files under $COSIM_CACHE_DIR (default: the user cache folder, e.g. ~/.cache/cosim), in
design/. COSIM_NO_CACHE=1 turns the memo off. A change in a library the hook calls (e.g. a new scipy) is not
part of the key, nor one in any other module or file the hook reads (another top-level package of the user's, a
data file): turn the memo off or delete the folder after one.
"""
import hashlib
import importlib.util
import json
import os
import sys
import tempfile
from pathlib import Path

FORMAT = 1   # bump when the entry layout changes: older entries then simply miss


def cache_dir():
    """The cache folder: $COSIM_CACHE_DIR, else the platform's user cache folder + cosim."""
    if os.environ.get("COSIM_CACHE_DIR"):
        return Path(os.environ["COSIM_CACHE_DIR"])
    if sys.platform == "win32":
        base = Path(os.environ.get("LOCALAPPDATA") or Path.home() / "AppData" / "Local")
    elif sys.platform == "darwin":
        base = Path.home() / "Library" / "Caches"
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "cosim"


def enabled():
    return os.environ.get("COSIM_NO_CACHE", "").strip() in ("", "0")


def source_hash(module_name):
    """SHA-256 over the .py files of the top-level package of `module_name` (or, when it is a plain module, of
    the folder it is in, not below), found on the current sys.path without importing it; None if there is no
    such source."""
    top = module_name.partition(".")[0]
    try:
        spec = importlib.util.find_spec(top)
    except (ImportError, ValueError):
        return None
    if spec is None:
        return None
    if spec.submodule_search_locations is not None:
        files = sorted((Path(root), f) for root in spec.submodule_search_locations for f in Path(root).rglob("*.py"))
    elif spec.has_location and spec.origin and spec.origin.endswith(".py"):
        folder = Path(spec.origin).parent
        files = sorted((folder, f) for f in folder.glob("*.py"))
    else:
        return None
    digest = hashlib.sha256()
    try:
        for root, f in files:
            digest.update(f.relative_to(root).as_posix().encode() + b"\0")
            digest.update(f.read_bytes() + b"\0")
    except OSError:
        return None
    return digest.hexdigest()


class DesignMemo:
    """The memo entry of one hook call; `key` is None when the call cannot be memoized (memo off, arguments
    that are not JSON, no source files to hash)."""

    def __init__(self, function, args):
        self.key = None
        if not enabled():
            return
        try:
            canonical = json.dumps(args, sort_keys=True, separators=(",", ":"))
        except (TypeError, ValueError):
            return
        source = source_hash(function.partition(":")[0])
        if source is None:
            return
        self.key = {"format": FORMAT, "function": function, "args": canonical, "source": source}
        name = hashlib.sha256(json.dumps(self.key, sort_keys=True).encode()).hexdigest()
        self.path = cache_dir() / "design" / f"{name}.json"

    def load(self):
        """The stored result, or None (no entry, or one that cannot be read or is not this key's)."""
        if self.key is None:
            return None
        try:
            with open(self.path, encoding="utf-8") as f:
                entry = json.load(f)
        except (OSError, ValueError):
            return None
        if not isinstance(entry, dict) or entry.get("key") != self.key or not isinstance(entry.get("values"), dict):
            return None
        return entry["values"]

    def store(self, values):
        """Write the entry atomically (a temporary file renamed over it); a folder that cannot be written is
        skipped silently: the memo only saves time."""
        if self.key is None:
            return
        tmp = None
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with tempfile.NamedTemporaryFile("w", encoding="utf-8", dir=self.path.parent, prefix=".tmp-",
                                             suffix=".json", delete=False) as f:
                tmp = f.name
                json.dump({"key": self.key, "values": values}, f)
            os.replace(tmp, self.path)
            tmp = None
        except (OSError, TypeError, ValueError):
            pass
        finally:
            if tmp is not None:
                try:
                    os.unlink(tmp)
                except OSError:
                    pass
