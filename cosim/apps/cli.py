"""Command line: `cosim COMMAND ...` (or `python -m cosim`); `cosim --help` lists the commands of the COMMANDS table.

`run` and `validate` also take an SSP archive (system.ssp) in place of a scenario YAML.

Subcommands live in the COMMANDS table: name -> (help, add_arguments(parser), handler(args) -> exit code).
Exit codes: 0 ok, 1 run failure or timeout (or not a drop-in), 2 user error (printed as 'error: <message>'),
130 interrupted (Ctrl-C).
"""
import argparse
import os
import sys
import time as clock
from pathlib import Path

from ..errors import ScenarioError
from . import cli_blocks, cli_tools
from .cli_common import Progress, add_reliability_options, load_scenario_arg, remove_unpacked


def _add_run(p):
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("--out", help="output folder (default results/<scenario stem>)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a scenario key (dotted path, value parsed as YAML); repeatable")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    add_reliability_options(p)


def _hung(out, plan):
    """StopRequest.on_hang of `run`: the loop is stuck in an FMU call past the timeout. Write the rows recorded so
    far and end the process (the stuck call cannot be interrupted in this process)."""
    from ..results import write_all

    def on_hang(stop):
        result = stop.partial()
        last = float(result.time[-1]) if len(result.time) else plan.start
        result.status = "timeout"
        result.error = (f"run.timeout: no step boundary reached {stop.grace:g} s after the {stop.timeout:g} s "
                        f"timeout: an FMU call has not returned (rows kept up to t = {last:.6g}); with --isolate a "
                        f"hung FMU is killed at the timeout and named")
        result.simulated_time = last - plan.start
        try:
            write_all(result, out, plots=False)
        finally:
            print(f"error: {result.error}", file=sys.stderr, flush=True)
            remove_unpacked()
            os._exit(1)
    return on_hang


def _run(args):
    from ..master import simulate
    from ..plan import build_plan
    from ..results import check_out_dir, write_all
    from ..stopping import StopRequest
    from ..units import recorded_units
    wall0 = clock.perf_counter()
    scenario = load_scenario_arg(args)
    plan = build_plan(scenario)
    out = Path(args.out) if args.out else Path("results") / Path(args.scenario).stem
    check_out_dir(out)
    for w in plan.warnings:
        print(f"warning: {w}", file=sys.stderr)
    from ..kernel import path as loop_of
    loop, reason = loop_of(plan)
    if loop == "python" and reason.startswith("the compiled kernel is not available"):
        print(f"warning: {reason}", file=sys.stderr)
    stop = StopRequest(plan.timeout, on_hang=_hung(out, plan))
    result = simulate(plan, progress=Progress(not args.quiet), stop=stop)
    result.units = recorded_units(plan)
    write_all(result, out, plots=not args.no_plots)
    wall = clock.perf_counter() - wall0
    if not args.quiet:
        print(f"{result.status}: {result.steps} steps, {result.simulated_time:g} s simulated in {wall:.2f} s "
              f"wall time (checks, run, metrics and writing; stepping loop {result.loop_time:.2f} s, "
              f"real-time factor of the loop {result.simulated_time / max(result.loop_time, 1e-12):.1f}) -> {out}")
        for name, value in result.metrics.items():
            print(f"  {name} = {value:.6g}")
    if result.status in ("failed", "timeout"):
        print(f"error: {result.error}", file=sys.stderr)
        return 1
    if result.status == "interrupted":
        print(f"error: {result.error}", file=sys.stderr)
        return 130
    if result.status == "terminated":
        print(f"note: {result.error}", file=sys.stderr)
    return 0


# validate --------------------------------------------------------------------------------------------------------
def _add_validate(p):
    p.add_argument("scenario")
    p.add_argument("--set", action="append", metavar="KEY=VALUE")


def _validate(args):
    from ..plan import build_plan
    plan = build_plan(load_scenario_arg(args))
    for w in plan.warnings:
        print(f"warning: {w}", file=sys.stderr)
    last = f", the last {plan.last_step:g} s" if plan.short_last_step else ""
    ticks = "ticks" if plan.schedule is not None else "steps"   # multi-rate: each component has its own step
    print(f"{args.scenario}: ok ({len(plan.components)} components, {len(plan.links)} drivers, "
          f"{plan.steps} {ticks} of {plan.step:g} s{last}, {plan.algorithm} order {' -> '.join(plan.order)})")
    for key, source in plan.defaults.items():
        print(f"run.{key} = {getattr(plan, {'stop': 'stop_time'}.get(key, key)):g} from the FMUs: {source}")
    if plan.iterate_loops is not None:
        from ..iteration import describe
        for line in describe(plan.iterate_loops):
            print(line)
    for line in _component_lines(plan):
        print(line)
    from ..kernel import path
    loop, reason = path(plan)
    print(f"stepping loop: {loop} ({reason})")
    for name, comp in plan.components.items():
        print(f"{name}: {comp.origin['path']} from {comp.origin['registry']} (sha256 {comp.origin['sha256'][:16]})")
    return 0


def _component_lines(plan):
    """Per component: its step and what its FMU declares about steps (with any conflict), how it is exchanged, and
    what fmpy validate says about its FMU."""
    from .. import rates
    from ..fmu import fmpy_line
    lines = []
    for name, comp in plan.components.items():
        key = f"components.{name}"
        if comp.interface != "co_simulation":
            lines.append(f"{key}: {comp.interface}; {comp.path.name}: {fmpy_line(comp.path)}")
            continue
        span = plan.schedule.spans[name] if plan.schedule is not None else 1
        step = plan.step * span
        how = ""
        if plan.schedule is not None and name in plan.schedule.sampled:
            how = ", sampled (inputs at the start of its step, outputs from its end)"
        elif plan.schedule is not None and name in plan.schedule.late:
            how = ", late (it reads the components before it at the end of its step)"
        lines.append(f"{key}: steps of {step:g} s{how}; {comp.path.name} {rates.capability(comp.info)}")
        for line in rates.conflicts(comp.info, step, "its step here", name):
            lines.append(f"{key}: note: {line}")
        if comp.contract and comp.contract.get("step"):
            for line in rates.conflicts(comp.info, float(comp.contract["step"]), "the contract's step", name):
                lines.append(f"{key}: note: {line}")
        lines.append(f"{key}: {comp.path.name}: {fmpy_line(comp.path)}")
    return lines


# info ------------------------------------------------------------------------------------------------------------
def _add_info(p):
    p.add_argument("fmu")


def _info(args):
    from ..fmu import describe
    print(describe(args.fmu))
    return 0


# check-block -----------------------------------------------------------------------------------------------------
COMMANDS = {
    "run": ("run a scenario and write results.csv, metrics.json and plots", _add_run, _run),
    "validate": ("check a scenario without running it", _add_validate, _validate),
    "info": ("show an FMU's variables and capabilities", _add_info, _info),
    **cli_blocks.COMMANDS,
    **cli_tools.COMMANDS,
}


def main(argv=None):
    parser = argparse.ArgumentParser(prog="cosim", description="Generic FMI co-simulation master")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (help_text, add_arguments, _) in COMMANDS.items():
        add_arguments(sub.add_parser(name, help=help_text, description=help_text))
    args = parser.parse_args(argv)
    try:
        return COMMANDS[args.command][2](args)
    except ScenarioError as e:
        text = str(e)
        if "\n" in text:          # a library's message inside ours (libxml2's span lines): a user error is one line
            text = " ".join(text.split())
        print(f"error: {text}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    finally:
        remove_unpacked()
