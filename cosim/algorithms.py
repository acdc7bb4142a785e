"""Co-simulation algorithms: how the slaves advance one communication step together.

A slave is anything that sets its inputs from the store, steps, and writes its outputs back into the store
(an FMU instance through the exchange, or the Model Exchange partition). An algorithm is built once per run
from the slaves in plan order and the step size; its step(t, recording) advances every slave from t to t + h
and returns None, or the cosim.errors.Failure (slave name, FMI function, status, t) of the first call that failed.
A new algorithm is a class with the attributes of FixedSequence, registered with register(); run.algorithm names
it, and neither the loop in cosim.master nor the plan change. What the rest of the master needs to know about an
algorithm it asks the class (FixedSequence's attributes), never its name.
"""
from dataclasses import dataclass

from .errors import Failure, Status

WARNING = int(Status.WARNING)   # a raw call's status above this fails the step (a plain int: the hot path)


@dataclass
class Slave:
    """The raw functions of one slave, each t -> status, with the FMI function names used in messages."""
    name: str
    set: object
    step: object
    get: object              # reads the outputs other slaves use
    record_get: object       # reads every recorded variable too
    set_name: str
    step_name: str
    get_name: str


def fmu_slave(inst, layout, h, rollback=False, last=None):
    """An FMU instance (cosim.instance) as a slave: its exchange functions (cosim.exchange.Layout) and its doStep
    of size h (h a one-element list: variable steps); rollback: the algorithm may restore an earlier FMU state;
    last: (t_last, h_last) of a shorter last step."""
    name = inst.name
    return Slave(name=name, set=layout.setters[name], step=inst.stepper(h, rollback, last), get=layout.getters[name],
                 record_get=layout.record_getters[name], set_name=layout.names[(name, "set")],
                 step_name=f"{inst.prefix}DoStep", get_name=layout.names[(name, "get")])


class FixedSequence:
    """Fixed-step algorithms that run one fixed sequence of raw calls per step (Jacobi, Gauss-Seidel).

    Subclasses define sequence(slaves, get): the (function, slave name, FMI function) calls of one step.
    Steps ending on a recorded tick read every recorded variable; the others read connected sources only.

    The class attributes are what the plan, the exchange and the kernel ask of an algorithm:
    name: the value of run.algorithm that selects it.
    reads_previous_point: True when every slave sets its inputs from the outputs of the previous communication
      point (as Jacobi): the slaves' order is free and a direct-feedthrough loop only delays by one step. False
      when each slave uses the outputs of those before it in plan order within the step (as Gauss-Seidel): the
      plan orders the slaves by their connections, refuses an unsolved loop, steps multi-rate components late
      and interpolates between the two ends of the step.
    iterable: cosim.iteration may re-run its steps from saved FMU states to solve loops (run.iterate_loops with
      the rollback scheme, run.input_derivatives: 3), which it does with Gauss-Seidel sweeps.
    kernel_code: the number the compiled kernel (cosim/kernel.c, its `jacobi` flag) runs it by, or None when the
      kernel does not implement it (the Python loop runs it, and `validate` says why).
    """
    name = None
    reads_previous_point = False
    iterable = False
    kernel_code = None

    def __init__(self, slaves):
        plain_calls = self.sequence(slaves, lambda s: (s.get, s.name, s.get_name))
        record_calls = self.sequence(slaves, lambda s: (s.record_get, s.name, s.get_name))
        plain = tuple(c[0] for c in plain_calls)
        recording_ = tuple(c[0] for c in record_calls)

        def step(t, recording):
            """Advance every slave from t; None or the Failure of the first failed call."""
            functions = recording_ if recording else plain
            for f in functions:
                status = f(t)
                if status > WARNING:
                    calls = record_calls if recording else plain_calls
                    _, who, function = calls[functions.index(f)]
                    return Failure(who, function, status, t)
            return None
        self.step = step   # a closure: it runs once per communication step

    @staticmethod
    def sequence(slaves, get):
        raise NotImplementedError


class Jacobi(FixedSequence):
    """All slaves set their inputs from the values of the previous communication point, then all step."""
    name = "jacobi"
    reads_previous_point = True
    kernel_code = 1

    @staticmethod
    def sequence(slaves, get):
        return (tuple((s.set, s.name, s.set_name) for s in slaves) + tuple((s.step, s.name, s.step_name)
                for s in slaves) + tuple(get(s) for s in slaves))


class GaussSeidel(FixedSequence):
    """Slaves step one after the other in plan order, each using the outputs of those before it."""
    name = "gauss_seidel"
    iterable = True
    kernel_code = 0

    @staticmethod
    def sequence(slaves, get):
        return tuple(c for s in slaves for c in ((s.set, s.name, s.set_name), (s.step, s.name, s.step_name),
                                                 get(s)))


ALGORITHMS = {}   # run.algorithm -> the class: register()


def register(cls):
    """Register the algorithm class `cls` under cls.name, so that run.algorithm: <name> selects it; returns cls
    (usable as a class decorator).

    cls is built as cls(slaves) (cosim.algorithms.Slave, in plan order) and gives step(t, recording) -> None or
    the cosim.errors.Failure of the first failed call; it carries FixedSequence's class attributes (subclassing
    FixedSequence gives them, and its sequence() is then all there is to write). A name already registered for
    another class is refused (ValueError)."""
    name = getattr(cls, "name", None)
    if not isinstance(name, str) or not name:
        raise ValueError(f"{cls!r}: an algorithm needs a name (the value of run.algorithm that selects it)")
    if ALGORITHMS.get(name, cls) is not cls:
        raise ValueError(f"run.algorithm {name!r} is {ALGORITHMS[name].__qualname__} already")
    for attribute in ("reads_previous_point", "iterable", "kernel_code"):
        if not hasattr(cls, attribute):
            raise ValueError(f"{cls.__qualname__}: an algorithm says {attribute} (see cosim.algorithms.FixedSequence)")
    ALGORITHMS[name] = cls
    return cls


register(Jacobi)
register(GaussSeidel)


class Scheduled:
    """Multi-rate and sampled exchange (cosim.rates): each tick runs its entry of the plan's schedule.

    slaves: {name: Slave} whose steppers take the component's own step; parts: {(name, 'start'|'end'): setter}.
    The loop calls step(t, recording) once per tick, in order from tick 0; a get reads every recorded variable
    when a recorded tick falls before the component's next get (its outputs are held until then).
    """

    def __init__(self, plan, slaves, parts):
        from .rates import GET, SET, STEP
        schedule = plan.schedule
        t0, h, every, steps, hyper = plan.start, plan.step, plan.every, plan.steps, schedule.hyperperiod
        table = []
        for calls in schedule.ticks:
            entry = []
            for call, name, group, back in calls:
                s = slaves[name]
                if call == SET:
                    f = s.set if group == "all" else parts[(name, group)]
                    entry.append((0, f, None, 0, 0, name, s.set_name))
                elif call == STEP:
                    entry.append((1, s.step, None, 0, back, name, s.step_name))
                else:
                    entry.append((2, s.get, s.record_get, schedule.spans[name], 0, name, s.get_name))
            table.append(tuple(entry))
        tick = [0]

        def step(t, recording):
            """Run tick n's calls; None or the Failure of the first failed call."""
            n = tick[0]
            tick[0] = n + 1
            end = n + 1
            next_row = min(-(-end // every) * every, steps)   # the first recorded tick from the end of tick n
            for kind, f, f_record, span, back, who, function in table[n % hyper]:
                if kind == 2:
                    status = (f_record if next_row - end < span else f)(t)
                elif kind == 1 and back:
                    status = f(t0 + (n - back) * h)
                else:
                    status = f(t)
                if status > WARNING:
                    return Failure(who, function, status, t)
            return None
        self.step = step
