"""The worker process of an isolated component (cosim.isolation): it loads one FMU and makes the FMI calls the
master sends it, so that a crash or a hang of the FMU ends this process, not the master.

Run as a script (not through the cosim package, whose imports it does not need):
    python fmu_worker.py READ_FD WRITE_FD PAGE_FD
Messages both ways are a 4-byte little-endian length and a pickle. Requests:
    ("load", fmi_version, interface, guid, unzip_directory, model_identifier, instance_name)
    ("instantiate",)
    ("calls", [(function name, encoded arguments), ...])   (the instance handle is this process's own)
    ("exit",)                                                (no reply)
Replies are ("ok", status, contents of the last call's argument buffers after it, log messages),
("deferred", index, status, log messages) when a call before the last failed (the rest were not made), or
("error", text, log messages). Before each call of a batch its index goes into the shared page PAGE_FD (4 bytes, little-endian), so that the
master knows which call a crash or a hang happened in. Arguments are encoded by cosim.isolation.encode: ("A", element type, length, bytes) for a ctypes
array, ("S", values) for an array of strings, ("R", type, bytes) for byref(object), ("V", type, value) for a
ctypes value and ("P", value) for a plain Python value. Ctrl-C is ignored here: the master decides.
"""
import ctypes
import mmap
import os
import pickle
import signal
import sys

LOG = []   # (status, category, message) since the last reply
WARNING = 1   # cosim.errors.Status.WARNING (not imported: the worker runs without the package); above it a call failed


class Pipe:
    """Length-prefixed pickles over a pair of file descriptors, reading ahead into a buffer."""

    def __init__(self, fd_in, fd_out):
        self.fd_in, self.fd_out = fd_in, fd_out
        self.buffer = bytearray()

    def receive(self):
        while len(self.buffer) < 4 or len(self.buffer) < 4 + int.from_bytes(self.buffer[:4], "little"):
            chunk = os.read(self.fd_in, 1 << 16)
            if not chunk:
                raise EOFError
            self.buffer += chunk
        n = int.from_bytes(self.buffer[:4], "little")
        message = pickle.loads(self.buffer[4:4 + n])
        del self.buffer[:4 + n]
        return message

    def send(self, message):
        payload = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
        data = memoryview(len(payload).to_bytes(4, "little") + payload)
        while data:
            data = data[os.write(self.fd_out, data):]


def _text(x):
    return x.decode("utf-8", "replace") if isinstance(x, bytes) else str(x or "")


def _log(status, category, message):
    LOG.append((int(status), _text(category), _text(message).strip()))


def decode(encoded):
    """(ctypes arguments, the objects whose contents go back) from the encoded arguments."""
    args, objects = [], []
    for item in encoded:
        kind = item[0]
        if kind == "A":
            _, etype, n, data = item
            obj = (etype * n).from_buffer_copy(data)
            args.append(obj)
        elif kind == "S":
            obj = (ctypes.c_char_p * len(item[1]))(*item[1])
            args.append(obj)
        elif kind == "R":
            obj = item[1].from_buffer_copy(item[2])
            args.append(ctypes.byref(obj))
        elif kind == "V":
            obj = None
            args.append(item[1](item[2]))
        else:
            obj = None
            args.append(item[1])
        objects.append((kind, obj))
    return args, objects


def contents(objects):
    out = []
    for kind, obj in objects:
        if kind == "S":
            out.append([obj[i] for i in range(len(obj))])
        elif obj is not None:
            out.append(bytes(obj))
        else:
            out.append(None)
    return out


class Worker:
    def __init__(self, progress):
        self.progress = progress
        self.fmu = None
        self.callbacks = None
        self.functions = {}

    def load(self, version, interface, guid, unzip, identifier, name):
        from fmpy.fmi2 import FMU2Model, FMU2Slave
        from fmpy.fmi3 import FMU3Model, FMU3Slave
        classes = {(2, "co_simulation"): FMU2Slave, (3, "co_simulation"): FMU3Slave,
                   (2, "model_exchange"): FMU2Model, (3, "model_exchange"): FMU3Model}
        self.version = version
        self.fmu = classes[version, interface](guid=guid, unzipDirectory=unzip, modelIdentifier=identifier,
                                               instanceName=name)

    def instantiate(self):
        """As cosim.instance.Instance.instantiate, with every log message kept for the next reply."""
        if self.version == 2:
            from fmpy import calloc, free
            from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                                   fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
            from fmpy.logging import addLoggerProxy
            callbacks = fmi2CallbackFunctions()
            callbacks.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, category, message:
                                                      _log(status, category, message))
            callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            addLoggerProxy(ctypes.byref(callbacks))
            self.callbacks = callbacks   # keep alive
            self.fmu.instantiate(callbacks=callbacks, loggingOn=True)
        else:
            self.fmu.instantiate(loggingOn=True, logMessage=lambda env, status, category, message:
                                 _log(status, category, message))
        return 0

    def calls(self, calls):
        """Make the calls in order: every one but the last was deferred by the master (it has no result but its
        status); the first of them that returns discard, error or fatal ends the batch."""
        last = len(calls) - 1
        for i, (name, encoded) in enumerate(calls):
            self.progress[:4] = i.to_bytes(4, "little")
            args, objects = decode(encoded)
            function = self.functions.get(name)
            if function is None:
                function = self.functions[name] = getattr(self.fmu.dll, name)
            status = function(self.fmu.component, *args)
            if i < last and status > WARNING:
                return ("deferred", i, status)
        return ("ok", status, contents(objects))


def main(fd_in, fd_out, fd_page):
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    pipe = Pipe(fd_in, fd_out)
    worker = Worker(mmap.mmap(fd_page, mmap.PAGESIZE))
    while True:
        try:
            message = pipe.receive()
        except EOFError:      # the master is gone
            return 0
        kind = message[0]
        try:
            if kind == "calls":
                reply = worker.calls(message[1])
            elif kind == "load":
                worker.load(*message[1:])
                reply = ("ok", 0, None)
            elif kind == "instantiate":
                reply = ("ok", worker.instantiate(), None)
            elif kind == "exit":
                return 0
            else:
                reply = ("error", f"unknown request {kind!r}")
        except Exception as e:
            reply = ("error", f"{type(e).__name__}: {e}")
        logs = LOG[:]
        LOG.clear()
        try:
            pipe.send(reply + (logs,))
        except BrokenPipeError:   # the master is gone
            return 0


if __name__ == "__main__":
    sys.exit(main(int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])))
