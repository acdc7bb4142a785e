"""The order components step in (Gauss-Seidel by feedthrough, or run.order), the sampling form each ECU-like
component is given, and the Model Exchange partition."""

from . import graph
from .algorithms import ALGORITHMS
from . import registry as registries
from .errors import ScenarioError, close_names
from .components import fmu_variable
from .model_exchange import PARTITION
from .scenario import DEFAULT_ALGORITHM


def algorithm_of(run):
    """The algorithm class run.algorithm names (cosim.algorithms.ALGORITHMS)."""
    name = run.get("algorithm", DEFAULT_ALGORITHM)
    if name not in ALGORITHMS:   # the schema refuses it first; a plan built from unchecked data lands here
        raise ScenarioError("run.algorithm", f"{name!r} is not one of {', '.join(ALGORITHMS)}")
    return ALGORITHMS[name]


def step_order(components, links, algorithm, iterate=False, given=None):
    """(slave order, warnings); a direct-feedthrough loop is an error for an algorithm in which slaves use the
    outputs of those before them in the step (gauss_seidel), unless it is iterated; algorithm: its class.
    given: run.order, the scenario's order of the co-simulation components (checked and used as it is).

    The Model Exchange components count as one slave, the partition (cosim.model_exchange.PARTITION), whose
    outputs at the end of a step depend on its inputs over the step only: no direct feedthrough.
    """
    me = {n for n, c in components.items() if c.interface == "model_exchange"}
    slave = {n: (PARTITION if n in me else n) for n in components}
    names = list(dict.fromkeys(slave[n] for n in components))
    edges = [(slave[l.source[0]], l.source[1], slave[l.to[0]], l.to[1]) for l in links
             if l.source and not (l.source[0] in me and l.to[0] in me)]
    feedthrough = {c.name: c.feedthrough for c in components.values() if c.name not in me}
    loop = graph.algebraic_loop(edges, feedthrough)
    warnings = []
    if loop:
        shown = graph.format_loop(f"{n.partition('.')[0]}.{components[n.partition('.')[0]].display(n.partition('.')[2])}"
                                  for n in loop)
        message = f"algebraic loop through direct feedthrough: {shown}"
        if not algorithm.reads_previous_point and not iterate:
            raise ScenarioError("connections", f"{message}; declare output dependencies in the FMUs "
                                               f"(missing ones mean 'depends on all inputs'), state them with "
                                               f"components.<name>.feedthrough, solve the loop at every step "
                                               f"with run.iterate_loops, or use run.algorithm: jacobi")
        if algorithm.reads_previous_point and not iterate:
            warnings.append(message + " (jacobi delays every connection by one step)")
    if given is not None:
        return _given_order(given, names, me), warnings
    if algorithm.reads_previous_point:
        return names, warnings
    return graph.gauss_seidel_order(names, edges, feedthrough), warnings


def _given_order(given, names, me):
    """run.order: every co-simulation component once (the Model Exchange partition steps where it would)."""
    for i, name in enumerate(given):
        if name in me:
            raise ScenarioError(f"run.order[{i}]", f"'{name}' runs through Model Exchange: the partition is ordered "
                                                   f"by the master; list the co-simulation components only")
        if name not in names:
            raise ScenarioError(f"run.order[{i}]", f"unknown component '{name}'" + close_names(name, names))
    missing = [n for n in names if n not in given and n != PARTITION]
    if missing:
        raise ScenarioError("run.order", f"lists {len(given)} components but not {', '.join(missing)}: give every "
                                         f"co-simulation component once")
    order = list(given)
    if PARTITION in names:
        order.insert(names.index(PARTITION), PARTITION)
    return order


SAMPLING = ("start_of_step", "end_of_step")   # the items of an implementation's sampling parameter


def sampling_forms(components, links, order, algorithm, specs, base_dir):
    """Set the sampling parameter of a component (one with the items of SAMPLING): the scenario's
    components.X.sampling_parameter, else the one the block registry names for its implementation. end_of_step
    when the component is stepped after every component that drives the inputs it samples, those no output
    depends on directly (Gauss-Seidel, not marked sampled), so they are the values at the end of the step;
    start_of_step otherwise (Jacobi, exchange: sampled, or such a source stepped after it). A value the scenario
    gives wins. Returns {component: the parameter it set}."""
    project = registries.registry(base_dir)
    position = {name: i for i, name in enumerate(order)}
    chosen = {}
    for comp in components.values():
        implementation = project.implementations.get(comp.block) if comp.block and project else None
        var = comp.sampling_parameter or (implementation.sampling_parameter if implementation else None)
        if comp.sampling_parameter:
            key = f"components.{comp.name}.sampling_parameter"
            var = fmu_variable(comp, var, key)
            items = comp.info.enumeration_items(var) if comp.info.variables[var].causality == "parameter" else {}
            if not set(SAMPLING) <= set(items or {}):
                raise ScenarioError(key, f"'{comp.sampling_parameter}' is not an Enumeration parameter with the "
                                         f"items {' and '.join(SAMPLING)} in {comp.path.name}")
        if not var or var not in comp.info.variables or comp.interface != "co_simulation":
            continue
        items = comp.info.enumeration_items(var)
        if not set(SAMPLING) <= set(items) or var in specs[comp.name].get("parameters", {}):
            continue
        feeding = set().union(*comp.feedthrough.values()) if comp.feedthrough else set()
        sources = {l.source[0] for l in links if l.source and l.to[0] == comp.name and l.to[1] not in feeding}
        slave = {n: (PARTITION if c.interface == "model_exchange" else n) for n, c in components.items()}
        after = not algorithm.reads_previous_point and comp.exchange != "sampled" and bool(sources) and all(
            position[slave[s]] < position[comp.name] for s in sources)
        comp.parameters[var] = items[SAMPLING[1] if after else SAMPLING[0]]
        chosen[comp.name] = var
    return chosen


def model_exchange_partition(components, links, specs):
    """(ME components in feedthrough order, partition settings) or ([], None) without ME components."""
    me = [n for n, c in components.items() if c.interface == "model_exchange"]
    given = {}
    for name, spec in specs.items():
        if "solver" in spec and name not in me:
            raise ScenarioError(f"components.{name}.solver", "applies to interface: model_exchange only")
        if "solver" in spec:
            given[name] = spec["solver"]
    if not me:
        return [], None
    chosen = next(iter(given.values()), {})
    for name, solver in given.items():
        if solver != chosen:
            first = next(iter(given))
            raise ScenarioError(f"components.{name}.solver", f"differs from components.{first}.solver: all Model "
                                                             f"Exchange components are integrated by one solver")
    edges = [(l.source[0], l.source[1], l.to[0], l.to[1]) for l in links
             if l.source and l.source[0] in me and l.to[0] in me]
    feedthrough = {n: components[n].feedthrough for n in me}
    order = graph.gauss_seidel_order(me, edges, feedthrough)
    tolerances = [float(components[n].info.model_description.defaultExperiment.tolerance) for n in me
                  if components[n].info.model_description.defaultExperiment is not None
                  and components[n].info.model_description.defaultExperiment.tolerance is not None]
    rtol = chosen.get("rtol", min(tolerances) if tolerances else 1e-6)   # the FMUs' DefaultExperiment tolerance
    settings = {"solver": chosen.get("method", "cvode"), "rtol": float(rtol),
                "atol": float(chosen["atol"]) if "atol" in chosen else None,   # None: rtol x each state's nominal
                "loop_iterations": int(chosen.get("loop_iterations", 50)), "max_step": chosen.get("max_step"),
                "key": f"components.{next(iter(given))}.solver" if given else "components"}
    key = f"components.{next(iter(given))}.solver.method" if given else "components"
    with_indicators = [n for n in me if components[n].info.model_description.numberOfEventIndicators]
    if settings["solver"] != "cvode" and with_indicators:
        count = components[with_indicators[0]].info.model_description.numberOfEventIndicators
        raise ScenarioError(key, f"solver {settings['solver']} does not handle event indicators (component "
                                 f"{with_indicators[0]} has {count}); use method: cvode")
    return order, settings
