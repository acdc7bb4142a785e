"""Process-wide FMU state of the instance layer: extracted FMUs (so each binary is loaded once) and FMI 2 logging.

Binaries: every FMU file is extracted once per process, keyed by its resolved path, size and mtime. fmpy's
FMU2Slave/FMU3Slave load `binaries/.../<id>.so` from that folder with dlopen, which hands back the library
already mapped, so repeated runs reuse one copy of each binary (libraries are never unloaded: see
cosim.instance.Instance.close). The folders are removed when the process exits, or by remove_extracted() in
a process that leaves with os._exit (python -m cosim does, see cosim/__main__.py).

FMI 2 logging: fmpy's variadic-logger proxy (fmpy.logging.addLoggerProxy) keeps ONE Python logger for the
whole process, so a logger per instance would only ever reach the last one registered. Every FMI 2 instance
therefore gets the same process-wide logger and its own componentEnvironment token; the logger hands each
message to the instance that owns the token.
"""
import atexit
import itertools
import shutil
from ctypes import byref
from pathlib import Path

from fmpy import calloc, extract, free
from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                       fmi2CallbackLoggerTYPE)

_EXTRACTED = {}   # (resolved path, size, mtime_ns) -> extracted folder


def extracted(path):
    """The folder holding the extracted FMU at `path`: extracted on first use in this process, then reused."""
    path = Path(path).resolve()
    stat = path.stat()
    key = (str(path), stat.st_size, stat.st_mtime_ns)
    if key not in _EXTRACTED:
        _EXTRACTED[key] = extract(str(path))
    return _EXTRACTED[key]


@atexit.register
def remove_extracted():
    """Delete the extracted folders (the loaded binaries stay mapped); later runs extract again."""
    for folder in _EXTRACTED.values():
        shutil.rmtree(folder, ignore_errors=True)
    _EXTRACTED.clear()


_RECEIVERS = {}                  # componentEnvironment token -> receiver(status, category, message)
_TOKENS = itertools.count(1)


def _dispatch(environment, instance_name, status, category, message):
    receiver = _RECEIVERS.get(environment)
    if receiver is not None:
        receiver(status, category, message)


_LOGGER = fmi2CallbackLoggerTYPE(_dispatch)          # kept alive for the life of the process
_ALLOCATE = fmi2CallbackAllocateMemoryTYPE(calloc)
_FREE = fmi2CallbackFreeMemoryTYPE(free)


def fmi2_callbacks(receiver):
    """(callbacks, token): fmi2CallbackFunctions whose log messages go to `receiver` alone. Keep `callbacks`
    alive while the instance lives; call release(token) when it is freed."""
    from fmpy.logging import addLoggerProxy
    token = next(_TOKENS)
    _RECEIVERS[token] = receiver
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = _LOGGER
    callbacks.allocateMemory = _ALLOCATE
    callbacks.freeMemory = _FREE
    callbacks.componentEnvironment = token
    addLoggerProxy(byref(callbacks))   # formats the variadic message; then calls _LOGGER
    return callbacks, token


def release(token):
    """Stop delivering log messages for `token` (its instance was freed)."""
    _RECEIVERS.pop(token, None)
