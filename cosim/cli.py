"""Command line: `cosim COMMAND ...` (or `python -m cosim`); `cosim --help` lists the commands of the COMMANDS table.

`run` and `validate` also take an SSP archive (system.ssp) in place of a scenario YAML.

Subcommands live in the COMMANDS table: name -> (help, add_arguments(parser), handler(args) -> exit code).
Exit codes: 0 ok, 1 run failure or timeout (or not a drop-in), 2 user error (printed as 'error: <message>'),
130 interrupted (Ctrl-C).
"""
import argparse
import importlib.util
import os
import sys
import time as clock
from pathlib import Path
from statistics import median_high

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


def _load(args, more=()):
    """The scenario file (YAML or .ssp) of args with its --set overrides and then `more`; --timeout and --isolate
    (where the command has them) set run.timeout and every component's isolate."""
    from .scenario import load_scenario, validate_data
    overrides = (getattr(args, "set", None) or []) + list(more)
    if getattr(args, "timeout", None) is not None:
        overrides.append(f"run.timeout={args.timeout!r}")
    args.scenario = scenario_file(args.scenario)
    if str(args.scenario).endswith(".ssp"):
        from .ssp_import import load_ssp
        scenario = load_ssp(args.scenario, overrides or None)
        for w in scenario.ssp_warnings:
            print(f"warning: {w}", file=sys.stderr)
        if not getattr(args, "quiet", False):
            for note in scenario.ssp_notes:
                print(f"note: {note}")
    else:
        scenario = load_scenario(args.scenario, overrides or None)
    if getattr(args, "isolate", False):
        for spec in scenario.data["components"].values():
            spec["isolate"] = True
        validate_data(scenario.data)
    return scenario


def scenario_file(text):
    """A scenario argument: a file, else the name of a shipped scenario (a registry's `scenarios` folder:
    `cosim run closed_loop_lqr` from any folder)."""
    path = Path(text)
    if path.exists() or path.suffix or len(path.parts) > 1:
        return text
    from . import registry as registries
    found = registries.registry()
    folders = [p.scenarios_dir for p in (found.parts if found else []) if p.scenarios_dir]
    for folder in folders:
        if (Path(folder) / f"{text}.yaml").is_file():
            return str(Path(folder) / f"{text}.yaml")
    names = sorted(f.stem for folder in folders for f in Path(folder).glob("*.yaml"))
    from .errors import close_names
    raise ScenarioError("scenario", f"no file '{text}', and no shipped scenario of that name"
                        + (close_names(text, names) or f" (shipped: {', '.join(names)})" if names else ""))


def _seconds(text):
    """--timeout: a number of seconds > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got '{text}'") from None
    from .stopping import MAX_TIMEOUT
    if not 0 < value <= MAX_TIMEOUT:
        raise argparse.ArgumentTypeError(f"must be > 0 and <= {MAX_TIMEOUT:g} seconds, got {text}")
    return value


def _add_reliability(p, what="the run"):
    p.add_argument("--timeout", type=_seconds, metavar="SECONDS",
                   help=f"stop {what} after this many seconds of wall time (sets run.timeout)")
    p.add_argument("--isolate", action="store_true",
                   help="run every FMU in a worker process of its own: a crash is reported by name, a hang is "
                        "killed at the timeout, the rows so far are kept")


# run -------------------------------------------------------------------------------------------------------------
def _add_run(p):
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("--out", help="output folder (default results/<scenario stem>)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a scenario key (dotted path, value parsed as YAML); repeatable")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    _add_reliability(p)


def _hung(out, plan):
    """StopRequest.on_hang of `run`: the loop is stuck in an FMU call past the timeout. Write the rows recorded so
    far and end the process (the stuck call cannot be interrupted in this process)."""
    from .results import write_all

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
            _cleanup()
            os._exit(1)
    return on_hang


def _cleanup():
    """Remove what this process unpacked (SSP imports); python -m cosim also removes the extracted FMUs."""
    if "cosim.ssp_import" in sys.modules:
        sys.modules["cosim.ssp_import"].remove_unpacked()


def _run(args):
    from .master import simulate
    from .plan import build_plan
    from .results import check_out_dir, write_all
    from .stopping import StopRequest
    from .units import recorded_units
    wall0 = clock.perf_counter()
    scenario = _load(args)
    plan = build_plan(scenario)
    out = Path(args.out) if args.out else Path("results") / Path(args.scenario).stem
    check_out_dir(out)
    for w in plan.warnings:
        print(f"warning: {w}", file=sys.stderr)
    from .kernel import path as loop_of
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
    from .plan import build_plan
    plan = build_plan(_load(args))
    for w in plan.warnings:
        print(f"warning: {w}", file=sys.stderr)
    last = f", the last {plan.last_step:g} s" if plan.short_last_step else ""
    ticks = "ticks" if plan.schedule is not None else "steps"   # multi-rate: each component has its own step
    print(f"{args.scenario}: ok ({len(plan.components)} components, {len(plan.links)} drivers, "
          f"{plan.steps} {ticks} of {plan.step:g} s{last}, {plan.algorithm} order {' -> '.join(plan.order)})")
    for key, source in plan.defaults.items():
        print(f"run.{key} = {getattr(plan, {'stop': 'stop_time'}.get(key, key)):g} from the FMUs: {source}")
    if plan.iterate_loops is not None:
        from .iteration import describe
        for line in describe(plan.iterate_loops):
            print(line)
    for line in _component_lines(plan):
        print(line)
    from .kernel import path
    loop, reason = path(plan)
    print(f"stepping loop: {loop} ({reason})")
    for name, comp in plan.components.items():
        print(f"{name}: {comp.origin['path']} from {comp.origin['registry']} (sha256 {comp.origin['sha256'][:16]})")
    return 0


def _component_lines(plan):
    """Per component: its step and what its FMU declares about steps (with any conflict), how it is exchanged, and
    what fmpy validate says about its FMU."""
    from . import rates
    from .fmu import fmpy_line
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
    from .fmu import describe
    print(describe(args.fmu))
    return 0


# check-block -----------------------------------------------------------------------------------------------------
def _add_check_block(p):
    p.add_argument("block", help="block name with a contract in the block registry's contracts folder")
    p.add_argument("fmu")
    p.add_argument("--ports", help="port map: YAML/JSON file or inline contract=fmu_var,...")
    p.add_argument("--profile", help="judge the verdict on this profile of the contract only")


def _check_block(args):
    from .blocks import check_block, format_check, parse_port_map
    check = check_block(args.block, args.fmu, parse_port_map(args.ports), args.profile)
    print(format_check(args.block, args.fmu, check))
    return 0 if check.verdict == "drop-in" else 1


# certify ---------------------------------------------------------------------------------------------------------
def _add_certify(p):
    p.add_argument("block", help="block name with a contract and certification cases")
    p.add_argument("fmu")
    p.add_argument("--ports", help="port map: YAML/JSON file or inline contract=fmu_var,...")
    p.add_argument("--design", action="append", metavar="NAME",
                   help="a design the FMU implements as configured: run its equivalence case (repeatable)")
    p.add_argument("--set", action="append", metavar="PARAMETER=VALUE",
                   help="an FMU parameter for every case (contract units for ports; value parsed as YAML)")
    p.add_argument("--out", help="write the certificate here: certificate.json and junit.xml")
    _add_reliability(p, "each certification case")


def _certify(args):
    from .blocks import parse_port_map
    from .certify import certify, format_certify, write_certificate
    from .scenario import parse_override
    parameters = dict(parse_override(item) for item in args.set or [])
    runner = isolated_runner(args.timeout) if args.timeout is not None or args.isolate else None
    cert = certify(args.block, args.fmu, parse_port_map(args.ports), args.design, parameters, runner=runner)
    print(format_certify(cert))
    if args.out:
        for path in write_certificate(cert, args.out):
            print(f"-> {path}")
    return 0 if cert.passed else 1


def isolated_runner(timeout=None):
    """certify's runner for --timeout/--isolate: each case in a child process of its own
    (cosim.isolation.call_out_of_process); a case whose FMU crashes, or that takes longer than `timeout` seconds,
    fails with the reason and the other cases run."""
    from .certify import CaseResult, run_case
    from .isolation import ChildLost, call_out_of_process

    def run(case, *args):
        try:
            return call_out_of_process(run_case, case, *args, timeout=timeout)
        except ChildLost as lost:
            return CaseResult(case.name, case.kind, False, problem=f"the case's {lost.detail.removeprefix('its ')}",
                              design=case.design, profile=case.profile)
    return run


# build, fmus, examples --------------------------------------------------------------------------------------------
def _add_build(p):
    p.add_argument("--kernel-only", action="store_true", help="compile the stepping kernel only")


def _build(args):
    """Compile the stepping kernel, and build every registry's FMUs that has a build callable, again."""
    import shutil
    from . import kernel
    from . import registry as registries
    compiler = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        raise ScenarioError("build", "no C compiler: set $CC or install cc/gcc")
    from . import me_kernel
    for module, what in ((kernel, "cosim stepping kernel"), (me_kernel, "cosim Model Exchange partition")):
        print(f"{module.build(compiler, module.library_path().parent)}  {what}")
    if args.kernel_only:
        return 0
    found = registries.registry()
    problems = 0
    for part in (found.parts if found else []):
        if part.build:
            print(f"building the FMUs of {part.source} into {part.fmu_dir}")
            problems += registries.build(part, say=print)
    return 1 if problems else 0


def _add_fmus(p):
    p.add_argument("out", help="folder to copy the built FMUs and their contracts into")


def _fmus(args):
    """Copy every registry's built FMUs (built first where they are missing) and contracts into OUT."""
    import shutil
    from . import registry as registries
    from .blocks import load_contracts, owner
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ScenarioError("out", f"{out} exists and is not a folder")
    found = registries.required("fmus")
    copied = 0
    for block in sorted(load_contracts()):
        part = owner(block, "fmus")
        for backend, spec in part.backends.items():
            for version in spec.fmi_versions:
                path = part.built_path(block, backend, version)
                registries.ensure_built(part, path, "fmus", block)
                target = out / Path(path).relative_to(part.fmu_dir)
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(path, target)
                print(target)
                copied += 1
    (out / "contracts").mkdir(parents=True, exist_ok=True)
    for part in found.parts:
        for contract_file in sorted(Path(part.contracts_dir).glob("*.yaml")):
            shutil.copy2(contract_file, out / "contracts" / contract_file.name)
    print(f"{copied} FMUs and their contracts -> {out}")
    return 0


def _add_examples(p):
    p.add_argument("out", help="folder to copy the shipped scenarios and their data files into")


def _examples(args):
    import shutil
    from . import registry as registries
    out = Path(args.out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ScenarioError("out", f"{out} is not an empty folder")
    found = registries.required("examples")
    folders = [p.scenarios_dir for p in found.parts if p.scenarios_dir]
    if not folders:
        raise ScenarioError("examples", f"{found.source} ships no scenarios")
    out.mkdir(parents=True, exist_ok=True)
    count = 0
    for folder in folders:
        for f in sorted(Path(folder).iterdir()):
            if f.is_file() and f.suffix in (".yaml", ".csv"):
                shutil.copy2(f, out / f.name)
                count += f.suffix == ".yaml"
    print(f"{count} scenarios and their data files -> {out}")
    return 0


# blocks ----------------------------------------------------------------------------------------------------------
def _add_blocks(p):
    p.add_argument("--out", help="write the catalog to this file (default: print it)")


def _blocks(args):
    from .catalog import catalog
    text = catalog()
    if args.out:
        Path(args.out).write_text(text)
        print(f"-> {args.out}")
    else:
        print(text, end="")
    return 0


# bench -----------------------------------------------------------------------------------------------------------
def _add_bench(p):
    p.add_argument("scenario", nargs="?", help="scenario to time (not with --accuracy)")
    p.add_argument("--accuracy", metavar="SPEC", help="the accuracy-cost table of the options in SPEC "
                   "(e.g. cosim/scenarios/accuracy.yaml; cosim.accuracy), written to --out")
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
        base = bench(_load(args), args.steps)
        print(format_bench(base))
        if args.vs:
            other = bench(_load(args, args.vs), args.steps)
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
    from .plan import build_plan
    from .ssp_export import export_ssp
    if not args.out.endswith(".ssp"):
        raise ScenarioError("--out", f"expected a file name ending in .ssp, got '{args.out}'")
    for line in export_ssp(build_plan(_load(args)), args.out):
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
    _add_reliability(p, "each case")
    p.add_argument("--time-workers", metavar="N1,N2",
                   help="benchmark: run the sweep on LocalClusters of these worker counts in turn, print the speed-up")
    p.add_argument("--repeat", type=int, default=3, help="runs per worker count of --time-workers (default 3)")


def _sweep(args):
    missing = [m for m in ("dask", "distributed", "pyarrow") if importlib.util.find_spec(m) is None]
    if missing:
        raise ScenarioError("sweep", f"needs {', '.join(missing)}: install the sweep extra, "
                                     f"pip install 'eps-cosim[sweep]'")
    from .plan import build_plan
    from .scenario import parse_override
    from .sweep import (MAX_CASES, Cluster, check_count, check_keys, check_seed, make_cases, parse_grid,
                        parse_samples, per_worker, prepare, spread, sweep)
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
    scenario = _load(args)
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


COMMANDS = {
    "run": ("run a scenario and write results.csv, metrics.json and plots", _add_run, _run),
    "validate": ("check a scenario without running it", _add_validate, _validate),
    "info": ("show an FMU's variables and capabilities", _add_info, _info),
    "check-block": ("check that an FMU is a drop-in for a block contract", _add_check_block, _check_block),
    "build": ("compile the stepping kernel and build the registered blocks' FMUs (again)", _add_build, _build),
    "fmus": ("copy the built FMUs and their contracts into a folder, for other tools", _add_fmus, _fmus),
    "examples": ("copy the shipped scenarios and their data files into a folder, to edit", _add_examples,
                 _examples),
    "blocks": ("the block catalog: every block's ports, profiles and design hook, as Markdown", _add_blocks,
               _blocks),
    "certify": ("run a block's certification cases on an FMU: equivalence and acceptance, by profile",
                _add_certify, _certify),
    "bench": ("time the master against the bare doStep cost", _add_bench, _bench),
    "export-ssp": ("write the scenario as an SSP 1.0 archive (FMUs, parameter sets, signal source)",
                   _add_export_ssp, _export_ssp),
    "sweep": ("run a scenario over a grid and/or random samples on dask; one tidy table per sweep",
              _add_sweep, _sweep),
    "report": ("run a report spec: scenarios, reference errors, figures and claims", _add_report, _report),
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
        _cleanup()
