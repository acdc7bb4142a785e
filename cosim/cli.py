"""Command line: python -m cosim {run, validate, info, check-block, bench} ...

Subcommands live in the COMMANDS table: name -> (help, add_arguments(parser), handler(args) -> exit code).
Exit codes: 0 ok, 1 run failure (or not a drop-in), 2 user error (printed as 'error: <message>').
"""
import argparse
import sys
import time as clock
from pathlib import Path

from .errors import ScenarioError


class Progress:
    """A throttled one-line progress bar on stderr; silent when disabled or stderr is not a terminal."""

    def __init__(self, enabled=True, width=30, interval=0.1):
        self.enabled = enabled and sys.stderr.isatty()
        self.width = width
        self.interval = interval
        self.last = 0.0
        self.start = clock.perf_counter()

    def __call__(self, fraction, t):
        if not self.enabled:
            return
        now = clock.perf_counter()
        if now - self.last < self.interval and fraction < 1.0:
            return
        self.last = now
        filled = int(self.width * fraction)
        bar = "#" * filled + "." * (self.width - filled)
        sys.stderr.write(f"\r[{bar}] {fraction * 100:5.1f}%  t = {t:.3f} s  {now - self.start:.1f} s wall")
        if fraction >= 1.0:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _load(args):
    from .scenario import load_scenario
    return load_scenario(args.scenario, getattr(args, "set", None) or None)


# run -------------------------------------------------------------------------------------------------------------
def _add_run(p):
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("--out", help="output folder (default results/<scenario stem>)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a scenario key (dotted path, value parsed as YAML); repeatable")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")


def _run(args):
    from .master import simulate
    from .plan import build_plan
    from .results import write_all
    from .units import recorded_units
    wall0 = clock.perf_counter()
    scenario = _load(args)
    plan = build_plan(scenario)
    for w in plan.warnings:
        print(f"warning: {w}", file=sys.stderr)
    result = simulate(plan, progress=Progress(not args.quiet))
    result.units = recorded_units(plan)
    out = Path(args.out) if args.out else Path("results") / Path(args.scenario).stem
    write_all(result, out, plots=not args.no_plots)
    wall = clock.perf_counter() - wall0
    if not args.quiet:
        print(f"{result.status}: {result.steps} steps, {result.simulated_time:g} s simulated in {wall:.2f} s "
              f"wall time (checks, run, metrics and writing; stepping loop {result.loop_time:.2f} s, "
              f"real-time factor of the loop {result.simulated_time / max(result.loop_time, 1e-12):.1f}) -> {out}")
        for name, value in result.metrics.items():
            print(f"  {name} = {value:.6g}")
    if result.status == "failed":
        print(f"error: {result.error}", file=sys.stderr)
        return 1
    if result.status == "terminated":
        print(f"note: {result.error}", file=sys.stderr)
    return 0


# validate --------------------------------------------------------------------------------------------------------
def _add_validate(p):
    p.add_argument("scenario")
    p.add_argument("--set", action="append", metavar="KEY=VALUE")


def _validate(args):
    from .plan import build_plan
    plan = build_plan(_load(args))
    for w in plan.warnings:
        print(f"warning: {w}", file=sys.stderr)
    print(f"{args.scenario}: ok ({len(plan.components)} components, {len(plan.links)} drivers, "
          f"{plan.steps} steps of {plan.step:g} s, {plan.algorithm} order {' -> '.join(plan.order)})")
    return 0


# info ------------------------------------------------------------------------------------------------------------
def _add_info(p):
    p.add_argument("fmu")


def _info(args):
    from .fmu import describe
    print(describe(args.fmu))
    return 0


# check-block -----------------------------------------------------------------------------------------------------
def _add_check_block(p):
    p.add_argument("block", help="block name with a contract in fmus/contracts")
    p.add_argument("fmu")
    p.add_argument("--ports", help="port map: YAML/JSON file or inline contract=fmu_var,...")


def _check_block(args):
    from .blocks import check_block, format_check, parse_port_map
    ok, rows = check_block(args.block, args.fmu, parse_port_map(args.ports))
    print(format_check(args.block, args.fmu, ok, rows))
    return 0 if ok else 1


# bench -----------------------------------------------------------------------------------------------------------
def _add_bench(p):
    p.add_argument("scenario")
    p.add_argument("--steps", type=int, default=2000, help="macro steps to time (default 2000)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE")
    p.add_argument("--vs", action="append", metavar="KEY=VALUE",
                   help="also time the scenario with these overrides (added to --set), side by side in one run")


def _bench(args):
    from .benchmark import bench, format_bench
    from .scenario import load_scenario
    try:
        base = bench(_load(args), args.steps)
        print(format_bench(base))
        if args.vs:
            other = bench(load_scenario(args.scenario, (args.set or []) + args.vs), args.steps)
            print(f"with {' '.join(args.vs)}:")
            print(format_bench(other))
            print(f"speed-up of the first over the second: {other['master_us'] / base['master_us']:.1f}x "
                  "(master per macro step)")
    except RuntimeError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


def _add_report(p):
    p.add_argument("--spec", default=None, help="report spec YAML (default cosim/scenarios/report.yaml)")
    p.add_argument("--out", default="report", help="output folder (default report/)")
    p.add_argument("--quick", action="store_true", help="runs, claims and figures only: no reference comparisons and no convergence studies")


def _report(args):
    from .report import DEFAULT_SPEC, make_report
    make_report(args.spec or DEFAULT_SPEC, args.out, args.quick)
    return 0


COMMANDS = {
    "run": ("run a scenario and write results.csv, metrics.json and plots", _add_run, _run),
    "validate": ("check a scenario without running it", _add_validate, _validate),
    "info": ("show an FMU's variables and capabilities", _add_info, _info),
    "check-block": ("check that an FMU is a drop-in for a block contract", _add_check_block, _check_block),
    "bench": ("time the master against the bare doStep cost", _add_bench, _bench),
    "report": ("run a report spec: scenarios, reference errors, figures and claims", _add_report, _report),
}


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m cosim", description="Generic FMI co-simulation master")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (help_text, add_arguments, _) in COMMANDS.items():
        add_arguments(sub.add_parser(name, help=help_text, description=help_text))
    args = parser.parse_args(argv)
    try:
        return COMMANDS[args.command][2](args)
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
