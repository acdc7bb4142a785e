"""Timing the master: the compiled kernel, the Python loop and a C floor of the same FMI calls, in one run."""
import copy
import dataclasses
import time as clock

from .. import kernel
from ..interpolation import with_derivatives
from ..instance import FmiFailure, Instance, failure_text as _failure_text
from ..master import simulate, start
from ..plan import build_plan


def bench(scenario, steps=2000):
    """Time `steps` macro steps of `scenario` in the kernel, in the Python loop, in the C floor, and each FMU's
    bare doStep, all in this one call.

    Returns {'steps', 'step', 'loop' ('kernel' or 'python': the path `cosim run` takes), 'reason', 'master_us' (that
    path), 'real_time_factor', 'kernel_us' and 'floor_us' (None without the kernel), 'python_us', 'dostep_us'
    (sum over FMUs), 'per_fmu_us' {name: us}, 'dostep_timed_in' ('C' or 'Python'), 'ratio' (master / bare
    doStep)}. Loop times cover the stepping loop only (no initialization). The C floor makes the same FMI calls
    in plan order with no gathering, recording or checks.
    A multi-rate plan (cosim.rates) also gives 'single_rate_us', the loop per tick with every component stepped at
    every tick (the components' own steps and exchange removed, run.step the base tick), in the same path, and
    'single_rate_reason' when that plan cannot be built (an FMU with a fixed step); 'steps_per_tick' {name: steps}.
    """
    plan = _bench_plan(scenario, steps)
    loop, reason = kernel.path(plan)
    python_plan = _bench_plan(_forced_python(scenario), steps)
    n, python_us = _loop_us(python_plan)
    kernel_us = floor_us = None
    if loop == "kernel":
        _, kernel_us = _loop_us(plan)
        # the C floor makes the CS components' own calls; a Model Exchange partition's step is its own floor
        floor_us = _floor_us(plan, n) if not plan.me_order else None
    master_us = kernel_us if loop == "kernel" else python_us
    in_c = kernel.library() is not None
    per_fmu = {name: _bare_dostep(comp, plan, n, in_c) for name, comp in plan.components.items()
               if comp.interface != "model_exchange"}   # ME components have no doStep of their own
    bare = sum(per_fmu.values())
    single = _single_rate(scenario, plan, steps, loop) if plan.schedule is not None else {}
    return {**single, "steps": n, "step": plan.step, "loop": loop, "reason": reason, "master_us": master_us,
            "real_time_factor": plan.step / (master_us * 1e-6) if master_us > 0 else float("inf"),
            "kernel_us": kernel_us, "python_us": python_us, "floor_us": floor_us,
            "dostep_us": bare, "per_fmu_us": per_fmu, "dostep_timed_in": "C" if in_c else "Python",
            "ratio": master_us / bare if bare > 0 else float("inf")}


def _single_rate(scenario, plan, steps, loop):
    """The multi-rate fields of bench: the same system with every component stepped every tick."""
    from ..errors import ScenarioError
    flat = copy.copy(scenario)
    flat.data = copy.deepcopy(scenario.data)
    for spec in flat.data["components"].values():
        spec.pop("step", None)
        spec.pop("exchange", None)
    flat.data["run"]["step"] = plan.step
    if loop != "kernel":
        flat.data["run"]["kernel"] = False
    out = {"steps_per_tick": {n: 1 / p for n, p in plan.schedule.spans.items()}, "single_rate_us": None,
           "single_rate_reason": None}
    try:
        single = _bench_plan(flat, steps)
    except ScenarioError as e:
        out["single_rate_reason"] = str(e)
        return out
    _, out["single_rate_us"] = _loop_us(single)
    return out


def _bench_plan(scenario, steps):
    plan = build_plan(scenario)
    plan.steps = min(steps, plan.steps) if steps else plan.steps
    plan.events = [e for e in plan.events if e.tick < plan.steps]
    return plan


def _forced_python(scenario):
    forced = copy.copy(scenario)
    forced.data = copy.deepcopy(scenario.data)
    forced.data["run"]["kernel"] = False
    return forced


def _loop_us(plan):
    """(steps done, microseconds per macro step of the stepping loop) of one run of `plan`."""
    result = simulate(plan)
    if result.status == "failed":
        raise RuntimeError(result.error)
    n = max(result.steps, 1)
    return n, result.loop_time / n * 1e6


def _floor_us(plan, steps):
    """Microseconds per macro step of the C floor on freshly initialized instances of `plan`."""
    instances = []
    try:
        for name in plan.components:
            instances.append(Instance(plan.components[name]))
        layout, recorder, _ = start(plan, instances)
        by_name = {i.name: i for i in instances}
        with_derivatives(plan, by_name, layout, [])   # the floor makes the derivative calls too
        compiled = kernel.CompiledLoop(plan, by_name, layout, recorder)
        return compiled.floor(0, steps) * 1e6
    except FmiFailure as f:
        raise RuntimeError(_failure_text(f, f.time)) from None
    finally:
        for inst in reversed(instances):
            inst.close()


def _bare_dostep(component, plan, steps, in_c):
    """Microseconds per raw doStep of one FMU stepped alone (inputs left at their start values), timed inside
    C when the kernel is built (no ctypes call per step), else in Python. An isolated component is timed in this
    process: the figure is the FMU's own cost."""
    inst = Instance(dataclasses.replace(component, isolate=False))
    try:
        inst.instantiate()
        values = dict(component.start)
        values.update(component.parameters)
        if values:
            inst.set_values(values)
        inst.setup(plan.start, plan.stop)
        inst.exit_initialization()
        t0, h = plan.start, plan.step
        if in_c:
            return kernel.bare_dosteps(inst, t0, h, steps) * 1e6
        step = inst.stepper(h)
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
    def rtf(us):
        return b["step"] / (us * 1e-6) if us > 0 else float("inf")
    lines = []
    if b["kernel_us"] is not None:
        lines.append(f"kernel:  {b['kernel_us']:.2f} us per macro step, real-time factor {rtf(b['kernel_us']):.1f} "
                     f"({b['steps']} steps)")
    else:
        lines.append(f"kernel:  not used ({b['reason']})")
    lines.append(f"python:  {b['python_us']:.2f} us per macro step, real-time factor {rtf(b['python_us']):.1f} "
                 f"({b['steps']} steps)")
    if b["floor_us"] is not None:
        lines.append(f"C floor: {b['floor_us']:.2f} us per macro step (the same FMI calls in a bare C loop)")
    if b["per_fmu_us"]:
        lines.append(f"doStep:  {b['dostep_us']:.2f} us per step, bare, timed in {b['dostep_timed_in']}, sum over FMUs ("
                     + ", ".join(f"{k} {v:.2f}" for k, v in b["per_fmu_us"].items()) + ")")
    else:
        lines.append("doStep:  none (only Model Exchange components: the partition has no doStep)")
    ratios = []
    if b["floor_us"]:
        ratios += [f"kernel / C floor {b['kernel_us'] / b['floor_us']:.2f}",
                   f"python / C floor {b['python_us'] / b['floor_us']:.2f}"]
    if b["kernel_us"]:
        ratios.append(f"python / kernel {b['python_us'] / b['kernel_us']:.2f}")
    if b["per_fmu_us"]:
        ratios.append(f"{b['loop']} / bare doStep {b['ratio']:.2f}")
    lines.append("ratios:  " + ", ".join(ratios))
    if "steps_per_tick" in b:
        per_tick = ", ".join(f"{k} {v:g}" for k, v in b["steps_per_tick"].items())
        if b["single_rate_us"] is None:
            lines.append(f"multi-rate: {b['master_us']:.2f} us per tick of {b['step']:g} s (steps per tick: "
                         f"{per_tick}); single-rate not timed: {b['single_rate_reason']}")
        else:
            lines.append(f"multi-rate: {b['master_us']:.2f} us per tick of {b['step']:g} s (steps per tick: {per_tick}) "
                         f"against {b['single_rate_us']:.2f} us with every component stepped every tick ({b['loop']}): "
                         f"ratio {b['master_us'] / b['single_rate_us']:.2f}")
    return "\n".join(lines)

