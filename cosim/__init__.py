"""cosim: a generic fixed-step FMI 2.0 / 3.0 co-simulation master on fmpy; Model Exchange components are
integrated together as one partition (cosim.model_exchange).

Python API:
    scenario = cosim.load_scenario("scenario.yaml", overrides={"run.step": 0.0005})
    result = cosim.run(scenario)              # -> cosim.Result
    result.values("plant.y"), result.metrics, result.status
    cosim.validate(scenario)                  # all checks, no run -> Plan
    cosim.write_results(result, "results/x")  # results.csv, metrics.json, plots
User errors raise cosim.ScenarioError (str: "<key path>: <message>").
"""
from .blocks import check_block, parse_port_map
from .apps.certify import certify
from .errors import ScenarioError
from .plan import build_plan
from .results import Result, write_all as write_results
from .scenario import Scenario, from_dict, load_scenario

__all__ = ["ScenarioError", "Scenario", "Result", "load_scenario", "from_dict", "validate", "run",
           "write_results", "check_block", "certify", "parse_port_map", "bench", "build_plan"]


def validate(scenario):
    """Run every check of `scenario` (a Scenario, or a path to a YAML file) without running; returns the Plan."""
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    return build_plan(scenario)


def run(scenario, overrides=None, progress=None, observers=(), manipulators=()):
    """Check and run `scenario` (a Scenario, a path, or a dict relative to the cwd); returns a Result.

    overrides apply only when `scenario` is a path or a dict. FMU failures do not raise: the Result has
    status 'failed', an `error` text and the rows up to the failure. progress: callable(fraction, t).
    observers: cosim.observers.Observer instances the loop calls (they make the run take the Python loop).
    manipulators: cosim.manipulators.Manipulator instances, which set inputs before the steps (the same).
    """
    from .master import simulate
    if isinstance(scenario, dict):
        scenario = from_dict(scenario, overrides=overrides)
    elif not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario, overrides)
    from .units import recorded_units
    plan = build_plan(scenario)
    plan.observers.extend(observers)
    plan.manipulators.extend(manipulators)
    result = simulate(plan, progress=progress)
    result.units = recorded_units(plan)
    return result


def bench(scenario, steps=2000):
    """Master cost per macro step vs the bare doStep cost of the same FMUs; see cosim.apps.benchmark.bench."""
    from .apps.benchmark import bench as _bench
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    return _bench(scenario, steps)
