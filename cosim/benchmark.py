"""Timing the master against the bare doStep cost of the same FMUs."""
import copy
import time as clock

from .instance import FmiFailure, Instance, failure_text as _failure_text
from .master import simulate
from .plan import build_plan


def bench(scenario, steps=2000):
    """Time `steps` macro steps of `scenario` and each FMU's bare doStep.

    Returns {'steps', 'master_us', 'real_time_factor', 'dostep_us' (sum over FMUs), 'per_fmu_us' {name: us},
    'ratio' (master / bare doStep)}. The master time covers the stepping loop only (no initialization).
    """
    plan = build_plan(scenario)
    plan.steps = min(steps, plan.steps) if steps else plan.steps
    plan.events = [e for e in plan.events if e.tick < plan.steps]
    result = simulate(plan)
    if result.status == "failed":
        raise RuntimeError(result.error)
    n = max(result.steps, 1)
    master_us = result.loop_time / n * 1e6
    per_fmu = {name: _bare_dostep(comp, plan, n) for name, comp in plan.components.items()
               if comp.interface != "model_exchange"}   # ME components have no doStep of their own
    bare = sum(per_fmu.values())
    return {"steps": n, "master_us": master_us,
            "real_time_factor": plan.step / (master_us * 1e-6) if master_us > 0 else float("inf"),
            "dostep_us": bare, "per_fmu_us": per_fmu, "ratio": master_us / bare if bare > 0 else float("inf")}


def _bare_dostep(component, plan, steps):
    """Microseconds per raw doStep of one FMU stepped alone (inputs left at their start values)."""
    inst = Instance(component)
    try:
        inst.instantiate()
        values = dict(component.start)
        values.update(component.parameters)
        if values:
            inst.set_values(values)
        inst.setup(plan.start, plan.stop)
        inst.exit_initialization()
        step = inst.stepper(plan.step)
        t0, h = plan.start, plan.step
        begin = clock.perf_counter()
        for n in range(steps):
            if step(t0 + n * h) > 1:
                raise RuntimeError(f"{component.name}: doStep failed at t = {t0 + n * h:g} when stepped alone")
        return (clock.perf_counter() - begin) / steps * 1e6
    except FmiFailure as f:
        raise RuntimeError(_failure_text(f, f.time)) from None
    finally:
        inst.close()


def format_bench(b):
    lines = [f"master:  {b['master_us']:.2f} us per macro step, real-time factor {b['real_time_factor']:.1f} "
             f"({b['steps']} steps)",
             f"doStep:  {b['dostep_us']:.2f} us per step, bare, sum over FMUs ("
             + ", ".join(f"{k} {v:.2f}" for k, v in b["per_fmu_us"].items()) + ")",
             f"ratio:   {b['ratio']:.2f} (master / bare doStep)"]
    return "\n".join(lines)
