"""Iterated coupling: algebraic loops through direct feedthrough solved at every step (run.iterate_loops).

A loop connection is one whose input reaches, through direct feedthrough and connections, the output that
drives it. In Gauss-Seidel order some loop connection always reads its source before the source has stepped:
those sources' store slots are the unknowns x. One evaluation G(x) restores the FMUs from the loop's first
member on (get/set FMU state) and the store, writes x into the slots, runs that part of the sweep and reads the
slots again. Newton's method solves F(x) = G(x) - x = 0, with a finite-difference Jacobian (one evaluation per
unknown) kept from step to step while the residual at least halves per iteration, recomputed when it does not.
A step converges when every |F_j| <= tolerance (1 + |x_j|) (an end derivative's F_j counts as h F_j against its
value's 1 + |x|: what it moves the input over the step); otherwise the run fails naming the loop variables.

That scheme (rollback) needs every FMU it re-runs to save its state. A loop through direct feedthrough can also be
solved at the communication point (scheme communication_point, PointLoops): before anyone steps from t_n, and
before the row of t_n is recorded, the loop's members set their inputs and return their outputs in turn, with no
doStep, until the loop's values agree (the same Newton iteration); then every FMU steps with those values held.
That needs no FMU state: a supplier FMU that cannot save its state closes the loop this way, under Gauss-Seidel
or Jacobi. run.iterate_loops.scheme chooses per loop (the loops are the groups of components their connections
join): auto (the default) takes rollback where every FMU it would re-run declares canGetAndSetFMUstate, else
communication_point.

With run.input_derivatives: 3 every cycle of connections is such a loop: each receiver sees its sources' values
at the step's end (an interpolating one through the cubic or line from the start, cosim.interpolation; another
holds the end value), so its outputs at the end depend on its sources' ends. The unknowns are then those
sources' end values and, where a cubic uses it, their end derivatives (the exchange's ``rates``); the first
guess is the value extrapolated with its derivative, and the derivative held.
"""
from dataclasses import dataclass, field

import numpy as np

from . import graph
from .algorithms import GaussSeidel
from .errors import Failure, ScenarioError, Status
from .interpolation import cubic
from .step_control import Snapshot

FUNCTION = "run.iterate_loops"   # names the master's own failure in the error text


SCHEMES = ("communication_point", "rollback")


@dataclass
class PointLoop:
    """One loop solved at the communication point: its members in the order they are evaluated, the unknowns
    (sources read before they are evaluated) and the loop connections for messages."""
    members: list
    sources: list
    names: list


@dataclass
class IterateLoops:
    tolerance: float
    max_iterations: int
    sources: list = field(default_factory=list)   # (component, output) read before stepped: the unknowns
    rate_sources: list = field(default_factory=list)  # ... whose end derivative is an unknown too (order 3)
    members: list = field(default_factory=list)   # components on the loops, in slave order
    names: list = field(default_factory=list)     # the loop connections, 'a.y -> b.u', for messages
    point: list = field(default_factory=list)     # PointLoop of each loop solved at the communication point
    schemes: list = field(default_factory=list)   # (loop connections, scheme, why) per loop, for validate

    @property
    def rollback(self):
        """Whether some loop is iterated over the step from the saved FMU states."""
        return bool(self.members)


def loop_links(links, feedthrough):
    """The connection links that lie on a direct-feedthrough loop."""
    connections = [(*l.source, *l.to) for l in links if l.source]
    edges = graph.variable_edges(connections, feedthrough)
    return [l for l in links if l.source and graph.path(edges, ".".join(l.to), ".".join(l.source)) is not None]


def settings(run, algorithm, components, links, order, interpolated=None):
    """IterateLoops from run.iterate_loops, or None without it; ScenarioError for what it cannot iterate.
    interpolated: None, or with run.input_derivatives: 3 its derivative links; then every loop of connections
    is iterated, with or without run.iterate_loops."""
    spec = run.get("iterate_loops")
    if spec is None and interpolated is None:
        return None
    asked = spec is not None
    spec = spec or {}
    key = "run.iterate_loops" if asked else "run.input_derivatives"
    scheme = spec.get("scheme", "auto")
    if interpolated is not None and scheme == "communication_point":
        raise ScenarioError(f"{key}.scheme", "communication_point does not combine with run.input_derivatives: 3, "
                                             "whose loops are iterated over the step (rollback)")
    if not algorithm.iterable and (interpolated is not None or scheme == "rollback"):
        raise ScenarioError(key, f"iterates Gauss-Seidel steps; run.algorithm is {algorithm.name}")
    if run.get("step_control") is not None:
        raise ScenarioError(key, "cannot be combined with run.step_control (yet): use one of them")
    tolerance, max_iterations = float(spec.get("tolerance", 1e-9)), int(spec.get("max_iterations", 20))
    if not tolerance > 0:
        raise ScenarioError(f"{key}.tolerance", f"{tolerance} must be > 0")
    if max_iterations < 1:
        raise ScenarioError(f"{key}.max_iterations", f"{max_iterations} must be >= 1")
    feedthrough = {n: {y: list(u) for y, u in c.feedthrough.items()} for n, c in components.items()}
    if interpolated is not None:   # every receiver sees its sources' end values: each input reaches each output
        for l in links:
            for y in {m.source[1] for m in links if m.source and m.source[0] == l.to[0]}:
                feedthrough[l.to[0]].setdefault(y, []).append(l.to[1])
    on_loop = loop_links(links, feedthrough)
    if not on_loop:
        if not asked:
            return None
        raise ScenarioError(key, "the scenario has no algebraic loop through direct feedthrough to iterate")
    position = {name: i for i, name in enumerate(order)}
    for l in on_loop:
        for comp in (l.source[0], l.to[0]):
            if comp not in position:
                raise ScenarioError(f"components.{comp}", f"'{comp}' runs through Model Exchange: {key} "
                                                          f"iterates co-simulation FMUs only")
    point, schemes, on_loop = _split_by_scheme(on_loop, scheme, algorithm, components, order, position,
                                               interpolated is not None)
    if not on_loop:   # every loop is solved at the communication point
        return IterateLoops(tolerance, max_iterations, point=point, schemes=schemes)
    members = sorted({c for l in on_loop for c in (l.source[0], l.to[0])}, key=position.get)
    for name in order[position[members[0]]:]:
        comp = components.get(name)
        if comp is None or comp.interface == "model_exchange":
            raise ScenarioError(key, f"the Model Exchange partition steps after the loop's first member "
                                     f"'{members[0]}': {key} cannot re-run it")
        if not getattr(comp.info.model_description.coSimulation, "canGetAndSetFMUstate", False):
            raise ScenarioError(f"components.{name}", f"{comp.info.path.name} does not declare "
                                                      f"canGetAndSetFMUstate: {key} re-runs it from its saved "
                                                      f"state at every iteration")
    back = [l for l in on_loop if position[l.source[0]] >= position[l.to[0]]]
    sources = list(dict.fromkeys(l.source for l in back))
    cubics = {id(l) for l in interpolated or () if cubic(components, l)}
    rate_sources = list(dict.fromkeys(l.source for l in back if id(l) in cubics))
    names = _names(on_loop, components)
    return IterateLoops(tolerance, max_iterations, sources=sources, rate_sources=rate_sources, members=members,
                        names=names, point=point, schemes=schemes)


def _names(links, components):
    return [f"{l.source[0]}.{components[l.source[0]].display(l.source[1])} -> "
            f"{l.to[0]}.{components[l.to[0]].display(l.to[1])}" for l in links]


def _stateful(components, name):
    comp = components.get(name)
    return comp is not None and comp.interface == "co_simulation" and bool(
        getattr(comp.info.model_description.coSimulation, "canGetAndSetFMUstate", False))


def _split_by_scheme(on_loop, scheme, algorithm, components, order, position, interpolated):
    """(PointLoops, [(loop connections, scheme, why)], the loop links left for rollback). The loops are the groups
    of components the loop links join; each takes `scheme`, or under auto rollback when every FMU from its first
    member on in the order can save its state (and the algorithm is Gauss-Seidel), else communication_point."""
    groups = []
    for l in on_loop:
        ends = {l.source[0], l.to[0]}
        joined = [g for g in groups if g[0] & ends]
        merged = (set(ends), [l])
        for g in joined:
            merged[0].update(g[0])
            merged[1].extend(g[1])
            groups.remove(g)
        groups.append(merged)
    point, schemes, rollback = [], [], []
    for members, links in groups:
        ids = {id(l) for l in links}
        links = [l for l in on_loop if id(l) in ids]
        names = _names(links, components)
        first = min(position[m] for m in members)
        lacking = [n for n in order[first:] if not _stateful(components, n)]
        if interpolated or scheme == "rollback":
            chosen, why = "rollback", "asked for" if scheme == "rollback" else "run.input_derivatives: 3"
        elif scheme == "communication_point":
            chosen, why = "communication_point", "asked for"
        elif not algorithm.iterable:
            chosen, why = "communication_point", f"{algorithm.name} steps from the communication point"
        elif lacking:
            chosen, why = "communication_point", (f"{lacking[0]} ({components[lacking[0]].path.name}) cannot save its "
                                                  f"state" if lacking[0] in components else f"{lacking[0]} follows it")
        else:
            chosen, why = "rollback", "every FMU it re-runs saves its state"
        schemes.append((names, chosen, why))
        if chosen == "rollback":
            rollback.extend(links)
            continue
        ordered = sorted(members, key=position.get)
        back = [l for l in links if position[l.source[0]] >= position[l.to[0]]]
        point.append(PointLoop(members=ordered, sources=list(dict.fromkeys(l.source for l in back)), names=names))
    ids = {id(l) for l in rollback}
    return point, schemes, [l for l in on_loop if id(l) in ids]


def describe(spec):
    """Lines for validate: each loop and the scheme that solves it, with why."""
    return [f"loop {'; '.join(names)}: {scheme} ({why})" for names, scheme, why in spec.schemes]


class PointLoops:
    """The loops solved at the communication point (scheme communication_point): settle(n, t) makes each loop's
    values agree at t, before anyone steps from t, by Newton's method on F(x) = G(x) - x, where G sets the
    members' inputs and reads their outputs in turn from the unknowns x (no doStep, no FMU state). Raises
    cosim.errors.Failure naming the loop when it does not converge."""

    def __init__(self, plan, slaves, layout):
        spec = plan.iterate_loops
        by_name = {s.name: s for s in slaves}
        store = layout.store
        tol, most = spec.tolerance, spec.max_iterations
        delta = np.sqrt(np.finfo(float).eps)
        stats = self.stats = {"scheme": "communication_point",
                              "method": "newton, finite-difference Jacobian, at each communication point",
                              "tolerance": tol, "unknowns": [f"{c}.{v}" for loop in spec.point for c, v in loop.sources],
                              "points": 0, "iterations": 0, "most_iterations_at_a_point": 0, "jacobians": 0,
                              "evaluations": 0, "worst_residual": 0.0}
        loops = []
        for loop in spec.point:
            calls = tuple(c for m in loop.members for c in ((by_name[m].set, m, by_name[m].set_name),
                                                            (by_name[m].get, m, by_name[m].get_name)))
            slots = np.array([layout.slot[src] for src in loop.sources], dtype=np.intp)
            loops.append((loop, calls, slots, [None]))

        def evaluate(t, calls, slots, x):
            store[slots] = x
            for f, who, function in calls:
                status = f(t)
                if status > Status.WARNING:
                    raise Failure(None, f"{who}: {function}", status, t,
                                     f"returned {status} while {FUNCTION} solved a loop at the communication point")
            stats["evaluations"] += 1
            return store[slots] - x

        def size(r, x):
            return float(np.max(np.abs(r) / (1.0 + np.abs(x)))) if len(x) else 0.0

        def settle(n, t):
            for loop, calls, slots, jacobian in loops:
                x = store[slots].copy()
                r = evaluate(t, calls, slots, x)
                iterations = 0
                try:
                    while not size(r, x) <= tol:   # a NaN residual is not converged
                        if iterations == most:
                            worst = int(np.argmax(np.abs(r) / (1.0 + np.abs(x))))
                            raise Failure(None, FUNCTION, Status.ERROR, t, (
                                f"the loop {'; '.join(loop.names)} did not converge at the communication point in "
                                f"{most} iterations: residual {size(r, x):.3g} (relative, tolerance {tol:g}) at "
                                f"{loop.sources[worst][0]}.{loop.sources[worst][1]}"))
                        if jacobian[0] is None:
                            jac = np.empty((len(x), len(x)))
                            for k in range(len(x)):
                                xp = x.copy()
                                xp[k] += delta * (1.0 + abs(x[k]))
                                jac[:, k] = (evaluate(t, calls, slots, xp) - r) / (xp[k] - x[k])
                            jacobian[0] = jac
                            stats["jacobians"] += 1
                        x_new = x - np.linalg.solve(jacobian[0], r)
                        r_new = evaluate(t, calls, slots, x_new)
                        if not np.linalg.norm(r_new) <= 0.5 * np.linalg.norm(r):
                            jacobian[0] = None
                        x, r = x_new, r_new
                        iterations += 1
                except np.linalg.LinAlgError:
                    raise Failure(None, FUNCTION, Status.ERROR, t,
                                  f"the loop {'; '.join(loop.names)} has a singular Jacobian: its unknowns do not "
                                  f"determine it") from None
                stats["iterations"] += iterations
                stats["most_iterations_at_a_point"] = max(stats["most_iterations_at_a_point"], iterations)
                stats["worst_residual"] = max(stats["worst_residual"], size(r, x))
            stats["points"] += 1
        self.settle = settle


class _LoopFailed(Exception):
    """A call inside one evaluation of the loop failed; args[0] is its cosim.errors.Failure."""


class IteratedGaussSeidel:
    """Gauss-Seidel with the loops' unknowns solved by Newton's method at every step (see the module): the
    unknowns x are the loops' source outputs at the end of the step (and, under order 3, their end derivatives);
    one evaluation re-runs the loop's members from the step's saved FMU state with x set, F(x) = G(x) - x."""

    def __init__(self, plan, slaves, instances, layout):
        spec = self.spec = plan.iterate_loops
        first = [s.name for s in slaves].index(spec.members[0])
        self.before = GaussSeidel(slaves[:first]).step if first else None   # the slaves ahead of the loop
        self.loop = GaussSeidel(slaves[first:]).step
        self.store = layout.store
        self.slots = np.array([layout.slot[s] for s in spec.sources], dtype=np.intp)
        self.exchange = layout.derivatives   # order 3: the end derivatives are unknowns too, and begin() is ours
        self.rates = self.exchange.rates if self.exchange is not None else np.zeros(0)
        self.rate_slots = np.array([layout.slot[s] for s in spec.rate_sources], dtype=np.intp)
        if self.exchange is not None:
            self.exchange.own_begin = True
        self.h, self.n_values = plan.step, len(self.slots)
        self.snapshot = Snapshot([instances[s.name] for s in slaves[first:]], self.store)
        self.close = self.snapshot.free
        self.n = len(self.slots) + len(self.rate_slots)
        self.delta = np.sqrt(np.finfo(float).eps)
        self.jacobian = None     # kept from step to step while Newton keeps halving the residual
        self.value_of_rate = np.array([spec.sources.index(src) for src in spec.rate_sources], dtype=np.intp)
        self.stats = {"method": "newton, finite-difference Jacobian", "tolerance": spec.tolerance,
                      "unknowns": [f"{c}.{v}" for c, v in spec.sources] +
                                  [f"d/dt {c}.{v}" for c, v in spec.rate_sources],
                      "steps": 0, "iterations": 0,
                      "most_iterations_in_a_step": 0, "jacobians": 0, "evaluations": 0,
                      "worst_residual": 0.0}

    def _evaluate(self, t, x, recording, restore=True):
        """F(x) = G(x) - x from the saved state."""
        if restore:
            self.snapshot.restore(t)
        store, rates = self.store, self.rates
        store[self.slots] = x[:self.n_values]
        rates[self.rate_slots] = x[self.n_values:]
        failure = self.loop(t, recording)
        self.stats["evaluations"] += 1
        if failure:
            raise _LoopFailed(failure)
        return np.concatenate([store[self.slots], rates[self.rate_slots]]) - x

    def _relative(self, r, x):
        """|r| against 1 + |value|; an end derivative's by what it moves its input over the step, h |r|."""
        values = x[:self.n_values]
        return np.abs(r) / np.concatenate([1.0 + np.abs(values), (1.0 + np.abs(values[self.value_of_rate])) / self.h])

    def _size(self, r, x):
        return float(np.max(self._relative(r, x)))

    def _jacobian(self, t, x, r, recording):
        """The finite-difference Jacobian of F at x, one evaluation per unknown."""
        jac = np.empty((self.n, self.n))
        for k in range(self.n):
            xp = x.copy()
            xp[k] += self.delta * (1.0 + abs(x[k]))
            jac[:, k] = (self._evaluate(t, xp, recording) - r) / (xp[k] - x[k])
        self.stats["jacobians"] += 1
        return jac

    def _solve(self, t, x, r, recording):
        """Newton from x (residual r) until the residual is within the tolerance; (x, r, iterations)."""
        spec, stats = self.spec, self.stats
        iterations = 0
        # at a signal break the first evaluation's receivers that step before their sources used the
        # sources' left-limit slopes (cosim.interpolation re-reads them during it): evaluate again
        again = self.exchange is not None and self.exchange.at_break
        while again or not self._size(r, x) <= spec.tolerance:   # a NaN residual is not converged
            again = False
            if iterations == spec.max_iterations:
                worst = int(np.argmax(self._relative(r, x)))
                raise Failure(None, FUNCTION, Status.ERROR, t, (
                    f"the loop {'; '.join(spec.names)} did not converge in {spec.max_iterations} iterations: "
                    f"residual {self._size(r, x):.3g} (relative, tolerance {spec.tolerance:g}) at "
                    f"{stats['unknowns'][worst]}"))
            if self.jacobian is None:
                self.jacobian = self._jacobian(t, x, r, recording)
            x_new = x - np.linalg.solve(self.jacobian, r)
            r_new = self._evaluate(t, x_new, recording)
            if not np.linalg.norm(r_new) <= 0.5 * np.linalg.norm(r):
                self.jacobian = None      # no longer a good model of the loop
            x, r = x_new, r_new
            iterations += 1
        return x, r, iterations

    def step(self, t, recording):
        """Advance from t; None or the Failure of the first failed call."""
        exchange, store, rates, stats = self.exchange, self.store, self.rates, self.stats
        if exchange is not None:
            exchange.begin(t)
        if self.before is not None:
            failure = self.before(t, recording)
            if failure:
                return failure
        self.snapshot.save(t)
        x = np.concatenate([store[self.slots] + (self.h * rates[self.slots] if exchange is not None else 0.0),
                            rates[self.rate_slots]])
        try:
            r = self._evaluate(t, x, recording, restore=False)
            x, r, iterations = self._solve(t, x, r, recording)
        except _LoopFailed as f:
            return f.args[0]
        except np.linalg.LinAlgError:
            raise Failure(None, FUNCTION, Status.ERROR, t,
                          f"the loop {'; '.join(self.spec.names)} has a singular Jacobian: its unknowns do not "
                          f"determine it") from None
        stats["steps"] += 1
        stats["iterations"] += iterations
        stats["most_iterations_in_a_step"] = max(stats["most_iterations_in_a_step"], iterations)
        stats["worst_residual"] = max(stats["worst_residual"], self._size(r, x))
        return None
