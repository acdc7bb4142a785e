"""Write docs/speed.md: the master's speed, measured now with `cosim bench`'s machinery (cosim.apps.benchmark): the
compiled kernel, the Python loop and the C floor side by side in one call per row, the multi-rate tick, the end-to-end
`cosim run`, isolated components and the sweep's speed-up of 2 workers over 1.

    python tests/speed_page.py [--out docs/speed.md] [--quick]

--quick times fewer steps and runs, and leaves out the sweep (tests/test_pages.py).
"""
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import cosim  # noqa: E402
import page_kit  # noqa: E402
from cosim.apps.benchmark import bench  # noqa: E402

SCENARIOS = page_kit.ROOT / "cosim" / "scenarios"
PYTHON_BLOCKS = {f"components.{c}.backend": "python" for c in ("column", "tire", "ecu")}
ISOLATED = {f"components.{c}.isolate": True for c in ("column", "tire", "ecu")}
ORDER_1 = {"run.input_derivatives": 1}
SWEEP_SAMPLES = ["16"] + [f"components.column.parameters.{p}=tolerance(0.1)" for p in ("Jv", "k", "Bv", "Bm")]
SWEEP_COMMAND = ("python -m cosim sweep cosim/scenarios/closed_loop_lqr.yaml --samples 16 "
                 + " ".join(f'components.column.parameters.{p}="tolerance(0.1)"' for p in ("Jv", "k", "Bv", "Bm"))
                 + " --time-workers 1,2 --repeat 3")

# (row label, scenario, overrides, steps in full, steps with --quick)
LOOP_ROWS = [
    ("torque_estimation (3 native FMUs), held inputs (the default)", "torque_estimation", {}, 20000, 2000),
    ("torque_estimation, `run.input_derivatives: 1`", "torque_estimation", ORDER_1, 20000, 2000),
    ("closed_loop_observer (2 native FMUs), held inputs", "closed_loop_observer", {}, 20000, 2000),
    ("closed_loop_observer, `run.input_derivatives: 1`", "closed_loop_observer", ORDER_1, 20000, 2000),
    ("torque_estimation, pythonfmu blocks (`backend: python`)", "torque_estimation", PYTHON_BLOCKS, 5000, 500),
]
MULTI_RATE = "torque_estimation_ecu_2ms"


def bench_median(name, overrides, steps, repeat):
    """cosim.apps.benchmark.bench of a shipped scenario `repeat` times: the first result with every time the median
    over the repeats, and 'python_per_kernel', 'kernel_per_floor' the medians of the ratios of each call."""
    runs = [bench(cosim.load_scenario(SCENARIOS / f"{name}.yaml", overrides or None), steps) for _ in range(repeat)]
    out = dict(runs[0])
    for key in ("kernel_us", "python_us", "floor_us", "dostep_us", "master_us", "single_rate_us"):
        if out.get(key) is not None:
            out[key] = statistics.median(r[key] for r in runs)
    if out["kernel_us"]:
        out["python_per_kernel"] = statistics.median(r["python_us"] / r["kernel_us"] for r in runs)
    if out["floor_us"]:
        out["kernel_per_floor"] = statistics.median(r["kernel_us"] / r["floor_us"] for r in runs)
    if out.get("single_rate_us"):
        out["multi_per_single"] = statistics.median(r["master_us"] / r["single_rate_us"] for r in runs)
    out["repeat"] = repeat
    return out


def _us(x):
    return "" if x is None else f"{x:.3g}" if x < 100 else f"{x:.0f}"


def _rtf(b, us):
    return b["step"] / (us * 1e-6)


def loop_table(results):
    rows = []
    for label, b in results:
        kernel = f"{_us(b['kernel_us'])} ({_rtf(b, b['kernel_us']):.0f})" if b["kernel_us"] else f"not used: {b['reason']}"
        rows.append([label, b["steps"], kernel, _us(b["python_us"]), _us(b["floor_us"]), _us(b["dostep_us"]),
                     f"{b['python_per_kernel']:.1f}" if b.get("python_per_kernel") else "",
                     f"{b['kernel_per_floor']:.2f}" if b.get("kernel_per_floor") else ""])
    return page_kit.table(["scenario", "steps", "kernel: us per macro step (real-time factor)", "Python loop",
                           "C floor", "bare doStep, sum over FMUs", "Python / kernel", "kernel / C floor"], rows)


def multi_rate_table(b):
    per_tick = ", ".join(f"{k} {v:g}" for k, v in b["steps_per_tick"].items())
    single = _us(b["single_rate_us"]) if b["single_rate_us"] is not None else f"not timed: {b['single_rate_reason']}"
    ratio = f"{b['multi_per_single']:.2f}" if b.get("multi_per_single") else ""
    return page_kit.table(["scenario", "loop", "steps per tick", "us per tick", "every component every tick, us",
                           "ratio"], [[MULTI_RATE, b["loop"], per_tick, _us(b["master_us"]), single, ratio]])


def end_to_end(quick, folder):
    """Wall seconds of `python -m cosim run torque_estimation.yaml` in a child process: the first run with an empty
    design memo, later runs, later runs with --no-plots; {label: [seconds]}."""
    env = dict(os.environ, COSIM_CACHE_DIR=str(folder / "memo"))
    later = 1 if quick else 3

    def run(*extra):
        t0 = time.perf_counter()
        r = subprocess.run([sys.executable, "-m", "cosim", "run", str(SCENARIOS / "torque_estimation.yaml"), "--out",
                            str(folder / "run"), "--quiet", *extra], env=env, capture_output=True, text=True,
                           timeout=600)
        took = time.perf_counter() - t0
        if r.returncode != 0:
            raise RuntimeError(f"cosim run failed: {r.stderr.strip()}")
        return took
    first = [run()]
    return {"first run, empty design memo (with plots)": first,
            "later runs (with plots)": [run() for _ in range(later)],
            "later runs, `--no-plots`": [run("--no-plots") for _ in range(later)]}


def end_to_end_table(times):
    rows = [[label, f"{statistics.median(t):.2f}", ", ".join(f"{x:.2f}" for x in t)] for label, t in times.items()]
    return page_kit.table(["`cosim run cosim/scenarios/torque_estimation.yaml`", "median wall s", "runs"], rows)


def isolation_table(held, isolated):
    per = (isolated["python_us"] - held["python_us"]) / len(ISOLATED)
    return page_kit.table(
        ["scenario", "kernel, us per step", "Python loop", "every component isolated", "isolated / Python loop",
         "isolated / kernel", "per isolated component, us per step"],
        [["torque_estimation (3 native FMUs)", _us(held["kernel_us"]), _us(held["python_us"]),
          _us(isolated["python_us"]), f"{isolated['python_us'] / held['python_us']:.1f}",
          f"{isolated['python_us'] / held['kernel_us']:.0f}", f"{per:.0f}"]])


def sweep_speedup(folder, repeat=3):
    """{workers: [wall seconds]} of the 16-case Monte-Carlo of closed_loop_lqr on LocalClusters of 1 and 2
    workers in turn (cosim.apps.sweep.time_workers, as `cosim sweep --time-workers 1,2`)."""
    from cosim.plan import build_plan
    from cosim.apps.sweep_cases import make_cases, parse_samples
    from cosim.apps.sweep_bundle import prepare
    from cosim.apps.sweep import time_workers
    scenario = cosim.load_scenario(SCENARIOS / "closed_loop_lqr.yaml")
    count, dists = parse_samples(SWEEP_SAMPLES)
    cases = make_cases(build_plan(scenario), [], count, dists, 0)
    prepared = prepare(scenario, cases, sampled={key for key, _, _ in dists})
    return time_workers(prepared, folder / "sweep", [1, 2], repeat)


def sweep_table(times):
    rows = [[f"{n} worker{'s' if n > 1 else ''}", f"{statistics.median(t):.2f}", ", ".join(f"{x:.2f}" for x in t)]
            for n, t in times.items()]
    pairs = sorted(a / b for a, b in zip(times[1], times[2]))
    rows.append(["speed-up of 2 workers over 1", f"{statistics.median(pairs):.2f}x",
                 "pairs " + ", ".join(f"{p:.2f}" for p in pairs)])
    return page_kit.table(["LocalCluster", "median wall s, with the cluster's start-up", "runs"], rows)


def page(argv, quick):
    started = time.perf_counter()
    machine = page_kit.machine()
    repeat = 1 if quick else 3
    loops = [(label, bench_median(name, overrides, quick_steps if quick else steps, repeat))
             for label, name, overrides, steps, quick_steps in LOOP_ROWS]
    multi = bench_median(MULTI_RATE, {}, 2000 if quick else 20000, repeat)
    isolated = bench_median("torque_estimation", ISOLATED, 200 if quick else 1000, repeat)
    held = loops[0][1]
    with tempfile.TemporaryDirectory(prefix="cosim-speed-page-") as tmp:
        e2e = end_to_end(quick, Path(tmp))
        sweep = None if quick else sweep_speedup(Path(tmp))
    took = time.perf_counter() - started
    lines = [
        "# Speed: the kernel, the Python loop and the C floor",
        "",
        "The fixed-step loop runs in a small C kernel (`cosim/kernel.c`; docs/cosim.md, \"The compiled kernel\") "
        "that calls the FMUs' own functions, order-1 input derivatives included, with results bit-identical to "
        "the Python loop, which runs what the kernel does not (Model Exchange in Python, real-time pacing, step "
        "control, iterated coupling, isolated components). `cosim bench SCENARIO --steps N` times the kernel, the "
        "Python loop and a C floor (the same FMI calls in a bare C loop, no gathering, recording or checks) in "
        "one run; `--vs KEY=VALUE` adds a second setting side by side. For what each option buys in accuracy at "
        "what cost, see [accuracy.md](accuracy.md).",
        "",
        f"Written by `{page_kit.command(argv, __file__)}` in {took:.0f} s. {machine}, {page_kit.load()} at the "
        f"end. The machine is shared: the figures move from run to run, ratios taken in one call less so. Each row "
        f"is the median of {repeat} `bench` call{'s' if repeat > 1 else ''}; a ratio is the median of the ratios "
        "within each call.",
        "",
        "## The stepping loop",
        "",
        "Microseconds per macro step of 1 ms (the loop only, no initialization); the real-time factor is simulated "
        "over wall time.",
        "",
        loop_table(loops),
        "",
        f"Order-1 input derivatives cost {loops[1][1]['kernel_us'] / held['kernel_us']:.1f}x held inputs in the "
        f"kernel for torque_estimation and {loops[3][1]['kernel_us'] / loops[2][1]['kernel_us']:.1f}x for "
        f"closed_loop_observer; the C floor grows {loops[1][1]['floor_us'] / held['floor_us']:.1f}x and "
        f"{loops[3][1]['floor_us'] / loops[2][1]['floor_us']:.1f}x: the FMUs make the derivative calls and work "
        f"on ramped inputs. With pythonfmu blocks the C floor is {loops[4][1]['floor_us'] / loops[4][1]['kernel_us']:.0%} "
        "of the kernel's time: the FMUs themselves dominate.",
        "",
        "## Multi-rate: the ECU at 2 ms",
        "",
        f"`cosim bench {MULTI_RATE}`: the loop per tick of the base step, against the same system with every "
        "component stepped every tick (in the same loop).",
        "",
        multi_rate_table(multi),
        "",
        "## End to end",
        "",
        "Wall time of the whole `cosim run` process (a child of the generator): Python and package imports, "
        "scenario checks, the design hook (its gains come from the disk memo after the first run: "
        "`cosim/memo.py`, `$COSIM_CACHE_DIR`, here a fresh folder), FMU loading, the 20 s run in the kernel, "
        "results.csv, metrics.json and the plots.",
        "",
        end_to_end_table(e2e),
        "",
        "## Isolated components",
        "",
        "`--isolate` (`components.X.isolate`) runs each FMU in a worker process of its own, so that a crash or a "
        "hang is reported by name; every call crosses a process boundary, and the plan runs in the Python loop. "
        "The kernel and Python loop columns are the held-input row above (the same run of this page).",
        "",
        isolation_table(held, isolated),
        "",
        "So isolate the FMU you do not trust, not every block.",
        "",
        "## Sweeps: 2 workers against 1",
        "",
    ]
    if sweep is None:
        lines += ["Not measured with --quick.", ""]
    else:
        lines += [f"`{SWEEP_COMMAND}`: the 16-case Monte-Carlo on LocalClusters of 1 and 2 workers in turn, each "
                  "time with its cluster's start-up (imports and first FMU loads on each worker, which a second "
                  "worker cannot share). A second worker helps only as far as a core is free: see the load "
                  "average above.", "", sweep_table(sweep), ""]
    return "\n".join(lines)


def main(argv=None):
    return page_kit.main(__doc__, page, "fewer steps and runs, no sweep (for the tests)", argv)


if __name__ == "__main__":
    sys.exit(main())
