"""The master's own compiled libraries (the stepping kernel, the Model Exchange partition): where each one is,
and its compilation on first use.

A library is compiled from one C source, one translation unit with the headers beside it that it includes, and
carries the hash of those files (a function returning it), so a library built from another version of any of them
is never used. It is the file an environment variable names, else the one beside the master's code (cosim/build/,
where a clone's build step puts it) when it carries the hash of these sources, else the copy in the user's cache
folder (cosim.memo.cache_dir()/<name>/<source hash>/), compiled there on first use with $CC, cc or gcc, under a
lock so that concurrent processes (sweep workers) compile it once.
Without a compiler, or when the compilation fails, `load()` gives None and `unavailable` says why.
"""
import ctypes
import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

BUILD_DIR = Path(__file__).resolve().parent / "build"
CFLAGS = ["-std=c99", "-O2", "-fPIC", "-shared", "-ffp-contract=off", "-fvisibility=hidden", "-Wall", "-Wextra"]


def compiler():
    """$CC, else cc or gcc on the PATH, else None."""
    return os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")


class Library:
    """One compiled library of the master: source, file name, the macro its hash is compiled in as, the function
    that returns it, the environment variable that names another file (or None), and the file names of the headers
    beside the source that it includes (`#include "name.h"`)."""

    def __init__(self, source, name, macro, function, env=None, what="library", includes=(), signatures=None):
        self.source, self.name, self.macro, self.function, self.env, self.what = \
            Path(source), name, macro, function, env, what
        self.includes = [self.source.parent / header for header in includes]
        self.signatures = signatures or {}   # function name -> (argtypes, restype)
        self.unavailable = None   # why it could not be compiled here (once per process)
        self._loaded = None

    def source_hash(self):
        """SHA-1 of the source and its headers (each after its name): the library must have been compiled from
        these very files. Without headers, the SHA-1 of the source alone."""
        digest = hashlib.sha1(self.source.read_bytes())
        for header in self.includes:
            digest.update(b"\0" + header.name.encode() + b"\0" + header.read_bytes())
        return digest.hexdigest()

    def stamp(self, path):
        """The source hash the library at `path` carries, or None (no such file, or not this library)."""
        if not Path(path).is_file():
            return None
        try:
            lib = ctypes.CDLL(str(path))
        except OSError:
            return None
        function = getattr(lib, self.function, None)
        if function is None:
            return None
        function.restype = ctypes.c_char_p
        return function().decode()

    def path(self):
        """The file this process uses (it may not exist yet)."""
        if self.env and os.environ.get(self.env):
            return Path(os.environ[self.env])
        beside = BUILD_DIR / self.name
        if self.stamp(beside) == self.source_hash():
            return beside
        from .memo import cache_dir
        return cache_dir() / Path(self.name).stem / self.source_hash()[:16] / self.name

    def build(self, cc, out_dir=BUILD_DIR):
        """Compile the source into out_dir with the compiler `cc`; returns the path."""
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        target = out_dir / self.name
        tmp = out_dir / (self.name + ".tmp")
        cmd = [cc] + CFLAGS + [f'-D{self.macro}="{self.source_hash()}"', str(self.source), "-o", str(tmp), "-lm"]
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"{self.source.stem}: compilation failed:\n{' '.join(cmd)}\n{done.stderr}")
        tmp.replace(target)
        return target

    def load(self):
        """The loaded library, compiled into the cache on first use; None when it cannot be had."""
        path = self.path()
        if not path.exists() and not (self.env and os.environ.get(self.env)) and self.unavailable is None:
            self._first_use(path)
        if self.stamp(path) != self.source_hash():
            return None
        return ctypes.CDLL(str(path))

    def loaded(self):
        """The library of load() with its functions' signatures set, kept for the process; None when it cannot
        be had (why_not says why)."""
        if self._loaded is None:
            lib = self.load()
            if lib is None:
                return None
            for function, (argtypes, restype) in self.signatures.items():
                getattr(lib, function).argtypes = argtypes
                getattr(lib, function).restype = restype
            self._loaded = lib
        return self._loaded

    def forget(self):
        """Drop the kept library: the next loaded() looks for the file again."""
        self._loaded = None

    def _first_use(self, path):
        import fcntl
        cc = compiler()
        if cc is None:
            self.unavailable = "no C compiler ($CC, cc or gcc) to compile it on first use"
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path.parent / ".lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if path.exists():
                return
            print(f"note: compiling the {self.what} into {path.parent} (first use)", file=sys.stderr)
            try:
                self.build(cc, path.parent)
            except (RuntimeError, OSError) as e:
                errors = [line for line in str(e).splitlines() if "error" in line] or str(e).splitlines()
                self.unavailable = f"compiling it failed: {errors[0]}"

    def why_not(self):
        """Why load() gives None, as a clause."""
        where = self.path()
        names = " or ".join(path.name for path in [self.source, *self.includes])
        why = self.unavailable or ("not built" if not where.exists() else f"built from another {names}")
        return f"{where}: {why}"
