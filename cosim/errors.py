"""The error types: ScenarioError for user errors, Failure for a failed call during a run; key-path formatting."""
import enum


class ScenarioError(Exception):
    """A user error in a scenario, an FMU choice or a command line.

    `key` is the key path into the scenario (e.g. ``connections[3].to``) or None; str() gives
    ``"<key>: <message>"`` on one line.
    """

    def __init__(self, key, message):
        self.key = key
        self.message = message
        super().__init__(f"{key}: {message}" if key else message)


class Status(enum.IntEnum):
    """An FMI status (fmi2Status, fmi3Status: ok to pending), or one of the master's pseudo statuses above them.

    A code no FMI standard defines (a misbehaving FMU) becomes an unnamed member with that value."""
    OK = 0
    WARNING = 1
    DISCARD = 2
    ERROR = 3
    FATAL = 4
    PENDING = 5
    TERMINATED = 100     # an FMU asked to terminate the simulation (FMI 3 terminateSimulation, ME terminateSimulation)
    EARLY_RETURN = 101   # an FMI 3 FMU returned early, which the master does not allow
    TIMED_OUT = 102      # an isolated FMU did not answer by the deadline; its process was killed
    CRASHED = 103        # the process of an isolated FMU died during the call

    @classmethod
    def _missing_(cls, value):
        if not isinstance(value, int):
            return None
        member = int.__new__(cls, value)
        member._name_, member._value_ = f"CODE_{value}", value
        return member

    @property
    def text(self):
        """The FMI name used in messages ('discard'), or the number for the others."""
        return self.name.lower() if Status.OK <= self <= Status.PENDING else str(int(self))


class Failure(Exception):
    """A call that failed during a run, from Python or from the C kernels alike.

    slave: the component's name, or None for a failure of the master's own (then `function` names the part,
    e.g. ``run.iterate_loops``, and `message` says what went wrong); function: the FMI function (``fmi2DoStep``);
    status: a Status; time: the communication point or None; message: the detail, or None.
    instance: the cosim.instance.Instance that failed, whose log the error text quotes (None when not an FMU).
    cosim.instance.failure_text gives the user's error text.
    """

    def __init__(self, slave, function, status, time=None, message=None, instance=None):
        self.slave, self.function, self.status = slave, function, Status(int(status))
        self.time, self.message, self.instance = time, message, instance
        super().__init__(function)

    def __repr__(self):
        return (f"Failure({self.slave!r}, {self.function!r}, {self.status.name}, time={self.time!r}, "
                f"message={self.message!r})")

    def discarded_step(self):
        """True for a doStep that returned discard (a shorter step may pass, or the FMU ended the simulation)."""
        return self.status == Status.DISCARD and self.function.endswith("DoStep")


def key_path(parts):
    """Format a sequence of keys and list indices as a key path: ('connections', 3, 'to') -> connections[3].to."""
    text = ""
    for part in parts:
        if isinstance(part, int):
            text += f"[{part}]"
        else:
            text += f".{part}" if text else str(part)
    return text


def close_names(name, candidates, hint="did you mean"):
    """A short ' (did you mean 'x'?)' suffix naming the candidates closest to `name`, or ''."""
    import difflib
    close = difflib.get_close_matches(name, list(candidates), n=3, cutoff=0.5)
    if not close:
        return ""
    return f" ({hint} " + " or ".join(f"'{c}'" for c in close) + "?)"
