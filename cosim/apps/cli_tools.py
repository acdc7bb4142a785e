"""The command line's tool commands: bench, export-ssp, sweep and report (cosim.apps.cli)."""
import importlib.util
import sys
import time as clock
from pathlib import Path
from statistics import median_high

from ..errors import ScenarioError
from .cli_common import add_reliability_options, load_scenario_arg


def _add_bench(p):
    p.add_argument("scenario", nargs="?", help="scenario to time (not with --accuracy)")
    p.add_argument("--accuracy", metavar="SPEC", help="the accuracy-cost table of the options in SPEC "
                   "(e.g. cosim/scenarios/accuracy.yaml; cosim.apps.accuracy), written to --out")
    p.add_argument("--out", help="with --accuracy: the Markdown file to write")
    p.add_argument("--repeat", type=int, default=3, help="with --accuracy: pairs per row (default 3)")
    p.add_argument("--steps", type=int, default=2000, help="macro steps to time (default 2000)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE")
    p.add_argument("--vs", action="append", metavar="KEY=VALUE",
                   help="also time the scenario with these overrides (added to --set), side by side in one run")


def _bench(args):
    from .benchmark import bench, format_bench
    if args.accuracy:
        from .accuracy import main as accuracy
        command = f"python -m cosim bench --accuracy {args.accuracy}" + (f" --out {args.out}" if args.out else "")
        accuracy(args.accuracy, args.out, args.repeat, command)
        return 0
    if not args.scenario:
        print("error: bench needs a scenario (or --accuracy SPEC)", file=sys.stderr)
        return 2
    try:
        base = bench(load_scenario_arg(args), args.steps)
        print(format_bench(base))
        if args.vs:
            other = bench(load_scenario_arg(args, args.vs), args.steps)
            print(f"with {' '.join(args.vs)}:")
            print(format_bench(other))
            print(f"speed-up of the first over the second: {other['master_us'] / base['master_us']:.1f}x "
                  "(master per macro step)")
    except RuntimeError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


# export-ssp ------------------------------------------------------------------------------------------------------
def _add_export_ssp(p):
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("--out", required=True, help="the .ssp archive to write")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario key; repeatable")


def _export_ssp(args):
    from ..plan import build_plan
    from .ssp_export import export_ssp
    if not args.out.endswith(".ssp"):
        raise ScenarioError("--out", f"expected a file name ending in .ssp, got '{args.out}'")
    for line in export_ssp(build_plan(load_scenario_arg(args)), args.out):
        warn = line.startswith(("NOT EXPORTED", "warning: "))
        print(("warning: " if line.startswith("NOT EXPORTED") else "") + line, file=sys.stderr if warn else sys.stdout)
    print(f"-> {args.out}")
    return 0


# sweep -----------------------------------------------------------------------------------------------------------
def _add_sweep(p):
    p.add_argument("scenario", help="scenario YAML file or SSP archive")
    p.add_argument("--grid", action="append", metavar="KEY=V1,V2,...",
                   help="sweep a scenario key over these values (YAML; commas inside [...] stay); repeatable: product")
    p.add_argument("--samples", nargs="+", metavar="N KEY=DIST",
                   help="N random draws of each KEY: uniform(LO,HI), normal(MEAN,SD) or tolerance(F) (nominal +-F)")
    p.add_argument("--seed", type=int, default=0, help="random seed of --samples (default 0)")
    p.add_argument("--out", help="output folder (default results/<scenario stem>_sweep)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="dask scheduler of an existing cluster (default: a "
                                                          "LocalCluster, one worker process per core)")
    p.add_argument("--workers", type=int, help="LocalCluster worker processes (default: the number of cores)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario key in every case")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--max-cases", type=int, default=None, metavar="N",
                   help="refuse a sweep of more than N cases (default 10000)")
    p.add_argument("--allow-failures", action="store_true", help="exit 0 even when some cases failed")
    add_reliability_options(p, "each case")
    p.add_argument("--time-workers", metavar="N1,N2",
                   help="benchmark: run the sweep on LocalClusters of these worker counts in turn, print the speed-up")
    p.add_argument("--repeat", type=int, default=3, help="runs per worker count of --time-workers (default 3)")


def _sweep(args):
    missing = [m for m in ("dask", "distributed", "pyarrow") if importlib.util.find_spec(m) is None]
    if missing:
        raise ScenarioError("sweep", f"needs {', '.join(missing)}: install the sweep extra, "
                                     f"pip install 'eps-cosim[sweep]'")
    from ..plan import build_plan
    from ..scenario import parse_override
    from .sweep_cases import (MAX_CASES, check_count, check_keys, check_seed, make_cases, parse_grid,
                              parse_samples)
    from .sweep import Cluster, per_worker, spread, sweep
    from .sweep_bundle import prepare
    if not args.grid and not args.samples:
        raise ScenarioError("sweep", "give --grid KEY=V1,V2,... and/or --samples N KEY=DIST")
    if args.workers is not None and args.workers < 1:
        raise ScenarioError("--workers", f"must be >= 1, got {args.workers}")
    limit = MAX_CASES if args.max_cases is None else args.max_cases
    if limit < 1:
        raise ScenarioError("--max-cases", f"must be >= 1, got {limit}")
    check_seed(args.seed)
    count, dists = parse_samples(args.samples)
    grid = parse_grid(args.grid)
    overrides = dict(parse_override(o) for o in args.set or [])
    check_keys(grid, dists, overrides)
    check_count(grid, count, limit)
    out = Path(args.out) if args.out else Path("results") / f"{Path(args.scenario).stem}_sweep"
    from .sweep import check_out
    check_out(out)
    wall0 = clock.perf_counter()
    scenario = load_scenario_arg(args)
    cases = make_cases(build_plan(scenario), grid, count, dists, args.seed)
    prepared = prepare(scenario, cases, sampled={key for key, _, _ in dists})   # checked before the cluster starts
    if args.time_workers:
        return _time_workers(args, prepared, out)
    table, interrupted = sweep(prepared, out, Cluster(args.scheduler, args.workers), not args.quiet, args.timeout)
    failed = [row for row in table if row["status"] != "ok"]
    workers = len({row["worker_pid"] for row in table if row["worker_pid"]})
    print(f"{len(table)} cases ({len(failed)} failed) on {workers} worker processes in "
          f"{clock.perf_counter() - wall0:.1f} s -> {out / 'sweep.parquet'}, {out / 'sweep.csv'}")
    for pid, times in per_worker(table).items():
        print(f"  worker {pid}: {len(times)} cases, first {times[0]:.2f} s, then median "
              f"{median_high(times[1:]) if len(times) > 1 else float('nan'):.2f} s per case")
    for name, (lo, mean, hi, std) in (spread(table, cases).items() if table else ()):
        print(f"  {name}: min {lo:.6g}, mean {mean:.6g}, max {hi:.6g}, std {std:.3g}")
    for row in failed[:5]:
        print(f"  case {row['case']} {row['status']}: {row['error']}", file=sys.stderr)
    if interrupted:
        print(f"error: interrupted (Ctrl-C): the table holds the {len(table)} of {len(cases)} cases that "
              f"finished", file=sys.stderr)
        return 130
    if failed and not args.allow_failures:
        print(f"error: {len(failed)} of {len(table)} cases failed (--allow-failures to exit 0)", file=sys.stderr)
        return 1
    return 0


def _time_workers(args, prepared, out):
    """The sweep benchmark: the same cases on LocalClusters of each worker count in turn."""
    from .sweep import time_workers
    try:
        counts = [int(x) for x in args.time_workers.split(",")]
    except ValueError:
        raise ScenarioError("--time-workers", f"expected worker counts like 1,2, got '{args.time_workers}'") from None
    if args.repeat < 1:
        raise ScenarioError("--repeat", f"must be >= 1, got {args.repeat}")
    if len(counts) < 2 or min(counts) < 1:
        raise ScenarioError("--time-workers", f"give two or more worker counts >= 1, got '{args.time_workers}'")
    times = time_workers(prepared, out, counts, args.repeat)
    print(f"{len(prepared.cases)} cases, {args.repeat} runs per worker count in turn, wall seconds with cluster "
          f"start-up:")
    for n, t in times.items():
        print(f"  {n} workers: median {median_high(t):.2f} s (runs: {', '.join(f'{x:.2f}' for x in t)})")
    first = times[counts[0]]
    for n in counts[1:]:
        ratios = sorted(a / b for a, b in zip(first, times[n]))
        print(f"  speed-up of {n} workers over {counts[0]}: median {median_high(ratios):.2f}x "
              f"(pairs: {', '.join(f'{r:.2f}' for r in ratios)})")
    return 0


def _add_report(p):
    p.add_argument("--spec", default=None, help="report spec YAML (default cosim/scenarios/report.yaml)")
    p.add_argument("--out", default="report", help="output folder (default report/)")
    p.add_argument("--quick", action="store_true", help="runs, claims and figures only: no reference comparisons and no convergence studies")


def _report(args):
    from .report import DEFAULT_SPEC, make_report
    make_report(args.spec or DEFAULT_SPEC, args.out, args.quick)
    return 0


# name -> (help, add_arguments(parser), handler(args) -> exit code); cosim.apps.cli merges the tables
COMMANDS = {
    "bench": ("time the master against the bare doStep cost", _add_bench, _bench),
    "export-ssp": ("write the scenario as an SSP 1.0 archive (FMUs, parameter sets, signal source)",
                   _add_export_ssp, _export_ssp),
    "sweep": ("run a scenario over a grid and/or random samples on dask; one tidy table per sweep",
              _add_sweep, _sweep),
    "report": ("run a report spec: scenarios, reference errors, figures and claims", _add_report, _report),
}
