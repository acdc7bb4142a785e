"""Golden results of every shipped scenario: small decimated CSVs that the tests compare against.

Regenerate them on purpose only, after a change that is meant to move the numbers (a newly shipped scenario
needs its own file first):

    python tests/golden.py --write            # all scenarios
    python tests/golden.py --write torque_estimation

Without --write it only prints how far the current outputs are from the committed files.
"""
import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "cosim" / "scenarios"
GOLDEN = Path(__file__).with_name("golden")
EVERY = 0.1  # s between kept rows: the recorded rows at whole multiples of it
# every shipped scenario: report.yaml and accuracy.yaml are specs of `cosim report` and `bench --accuracy`
NAMES = tuple(sorted(p.stem for p in SCENARIOS.glob("*.yaml") if p.stem not in ("report", "accuracy")))
# Tolerance, per column: RTOL of the value plus ATOL_OF_MAX of the column's largest |value|. The runs are
# deterministic; what moves them, in units of this tolerance (measured): the pythonfmu FMUs (numpy) against the
# native C ones, up to 4.4e-4 (dc_gain), and 0.25 under step control, whose step choices amplify
# (closed_loop_lqr_step_control); the last-digit drift of the code since a file was written, up to 3.1e-4 (the
# six oldest files, from ee3a2b7); numpy 2.1.3 / scipy 1.13.0 (pyproject's lowest) instead of the newest leave
# the native results bit for bit the same and move the pythonfmu ones by 7e-14 of a column's largest value.
# Another BLAS/LAPACK moves the designed gains in their last digits (1e-16 relative), 11 orders below the q1
# change below. What it must catch is far above it: Jacobi for Gauss-Seidel 1.4e4, the step-control tolerance
# 8e-7 -> 7.9e-7 7.9e3, the LQR's q1 3 -> 3.0001 65, CVode rtol 1e-8 -> 1e-7 11.
RTOL, ATOL_OF_MAX = 1e-6, 1e-7


def run_decimated(name, overrides=None, backend=None):
    """(columns, rows) of a scenario's recorded outputs every EVERY seconds (backend: python | native)."""
    sys.path.insert(0, str(ROOT))
    import cosim
    import yaml
    with open(SCENARIOS / f"{name}.yaml") as f:
        data = yaml.safe_load(f)
    for comp in data["components"].values():
        if backend and "block" in comp:
            comp["backend"] = backend
    # The golden files hold held-input (order-0) runs: pinned, so that they do not follow run.input_derivatives'
    # default (0 today).
    data["run"]["input_derivatives"] = 0
    r = cosim.run(cosim.from_dict(data, base_dir=SCENARIOS, overrides=overrides))
    if not r.ok:
        raise RuntimeError(f"{name}: {r.error}")
    # by time, not by stride: a step-controlled run need not record at uniform times
    keep = np.abs(r.time - EVERY * np.round(r.time / EVERY)) <= 1e-9
    if np.count_nonzero(keep) < 2:
        raise RuntimeError(f"{name}: fewer than two recorded rows at multiples of {EVERY} s")
    return ["time"] + r.columns, np.column_stack([r.time, r.data])[keep]


def path(name):
    return GOLDEN / f"{name}.csv"


def read(name):
    with open(path(name)) as f:
        columns = f.readline().strip().split(",")
    return columns, np.loadtxt(path(name), delimiter=",", skiprows=1, ndmin=2)


def write(name):
    columns, rows = run_decimated(name)
    GOLDEN.mkdir(exist_ok=True)
    np.savetxt(path(name), rows, delimiter=",", header=",".join(columns), comments="", fmt="%.12g")
    return path(name)


def deviation(name, columns, rows):
    """{column: max |current - golden| / (ATOL_OF_MAX * max|golden| + RTOL * |golden|)}; <= 1 passes."""
    g_cols, g_rows = read(name)
    if columns != g_cols or rows.shape != g_rows.shape:
        raise AssertionError(f"{name}: columns or rows differ from {path(name)}")
    out = {}
    for j, c in enumerate(columns):
        g = g_rows[:, j]
        tol = ATOL_OF_MAX * np.max(np.abs(g)) + RTOL * np.abs(g) + 1e-12
        out[c] = float(np.max(np.abs(rows[:, j] - g) / tol))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--write", action="store_true", help="overwrite the golden files")
    ap.add_argument("names", nargs="*", metavar="SCENARIO", help=f"any of {', '.join(NAMES)} (default all)")
    args = ap.parse_args(argv)
    unknown = [n for n in args.names if n not in NAMES]
    if unknown:
        ap.error(f"unknown scenario {unknown[0]!r}: choose from {', '.join(NAMES)}")
    for name in args.names or NAMES:
        if args.write:
            print(f"wrote {write(name).relative_to(ROOT)}")
        else:
            worst = max(deviation(name, *run_decimated(name)).items(), key=lambda kv: kv[1])
            print(f"{name}: worst column {worst[0]} at {worst[1]:.3g} of its tolerance")


if __name__ == "__main__":
    main()
