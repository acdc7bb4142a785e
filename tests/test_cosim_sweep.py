"""cosim sweep: grid and Monte-Carlo cases on a dask LocalCluster, one tidy table, failed cases recorded."""
import csv
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
from cosim_testkit import run_cli  # noqa: E402

import cosim  # noqa: E402
from cosim.errors import ScenarioError  # noqa: E402
from cosim.sweep import make_cases, parse_grid, parse_samples, split_values  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "cosim" / "scenarios"
STOP = 6.0


def test_grid_values_keep_commas_inside_brackets():
    assert split_values("1, 2,[3, 4],{a: 1, b: 2}") == ["1", "2", "[3, 4]", "{a: 1, b: 2}"]
    assert parse_grid(["design.args.observer_poles=[-100,-110,-120],[-300,-330,-360]", "run.step=1e-3"]) == [
        ("design.args.observer_poles", [[-100, -110, -120], [-300, -330, -360]]), ("run.step", [0.001])]


@pytest.mark.parametrize("items, message", [
    (["ten", "a=uniform(0,1)"], "--samples: the first value must be the number of samples, got 'ten'"),
    (["3"], "--samples: give at least one KEY=DIST after the number of samples"),
    (["3", "a=gauss(0,1)"], "--samples a: expected uniform(LO,HI), normal(MEAN,SD) or tolerance(F), got 'gauss(0,1)'"),
    (["3", "a=uniform(2,1)"], "--samples a: uniform(LO,HI) needs LO < HI, got (2.0, 1.0)"),
    (["3", "a=tolerance(0.1,2)"], "--samples a: tolerance() takes 1 number(s), got 2"),
])
def test_bad_samples_name_the_key(items, message):
    with pytest.raises(ScenarioError) as e:
        parse_samples(items)
    assert str(e.value) == message


def test_monte_carlo_draws_stay_within_the_tolerance_of_the_nominal_values(fmu_dir):
    plan = cosim.validate(SCENARIOS / "closed_loop_lqr.yaml")
    count, dists = parse_samples(["200"] + [f"components.column.parameters.{p}=tolerance(0.1)"
                                            for p in ("Jv", "k", "Bv", "Bm")])
    cases = make_cases(plan, [], count, dists, seed=1)
    assert len(cases) == 200 and cases == make_cases(plan, [], count, dists, seed=1)
    for p in ("Jv", "k", "Bv", "Bm"):
        nominal = float(plan.components["column"].info.variables[p].start)
        ratio = np.array([c[f"components.column.parameters.{p}"] for c in cases]) / nominal
        assert 0.9 <= ratio.min() < 0.92 and 1.08 < ratio.max() <= 1.1   # uniform over +-10 %


def test_speed_sweep_on_a_local_cluster_matches_the_seven_tire_run_and_records_failures(fmu_dir, tmp_path):
    """Fig. 6 as a sweep (3 speeds) crossed with run.abort_above: the 1e-12 limit fails every case at once,
    the others go on and give the seven-tire scenario's numbers."""
    out = tmp_path / "sweep"
    r = run_cli("sweep", SCENARIOS / "tire_speed.yaml", "--grid", "inputs[2].value=0.5,10,30",
                "--grid", "run.abort_above=1e-12,1e6", "--set", f"run.stop={STOP}", "--workers", "2",
                "--out", out, timeout=300)
    assert r.returncode == 1, r.stderr      # some cases failed (--allow-failures: 0)
    assert "6 cases (3 failed) on 2 worker processes" in r.stdout
    assert r.stderr.endswith("error: 3 of 6 cases failed (--allow-failures to exit 0)\n"), r.stderr
    import pyarrow.parquet as pq
    table = pq.read_table(out / "sweep.parquet").to_pylist()
    with open(out / "sweep.csv") as f:
        rows = list(csv.DictReader(f))
    assert [row["case"] for row in table] == [int(row["case"]) for row in rows] == list(range(6))
    assert list(rows[0]) == ["case", "inputs[2].value", "run.abort_above", "status", "error", "M_st", "M_sa",
                             "steps", "run_time_s", "worker_pid", "finished", "results"]
    seven = cosim.run(SCENARIOS / "tire_speed_sweep.yaml", overrides={"run.stop": STOP})
    assert seven.ok
    for row in table:
        assert (out / row["results"] / "metrics.json").is_file()
        if row["run.abort_above"] == 1e-12:
            assert row["status"] == "failed" and "run.abort_above" in row["error"]
            continue
        assert row["status"] == "ok" and row["steps"] == round(STOP / 0.001)
        tag = {0.5: "0p5", 10: "10", 30: "30"}[row["inputs[2].value"]]
        assert row["M_st"] == pytest.approx(seven.metrics[f"M_st_{tag}"], rel=1e-12)
        assert row["M_sa"] == pytest.approx(seven.metrics[f"M_sa_{tag}"], rel=1e-12)
        assert (out / row["results"] / "results.csv").is_file()
    assert len({row["worker_pid"] for row in table}) == 2     # each worker process ran several cases


def test_sweep_without_cases_is_a_user_error(tmp_path):
    r = run_cli("sweep", SCENARIOS / "tire_speed.yaml", "--out", tmp_path)
    assert (r.returncode, r.stderr) == (2, "error: sweep: give --grid KEY=V1,V2,... and/or --samples N KEY=DIST\n")
    r = run_cli("sweep", SCENARIOS / "tire_speed.yaml", "--grid", "inputs[2].value", "--out", tmp_path)
    assert (r.returncode, r.stderr) == (2, "error: --grid: expected KEY=V1,V2,..., got 'inputs[2].value'\n")
    r = run_cli("sweep", SCENARIOS / "tire_speed.yaml", "--grid", "inputs[2].value=1,2", "--time-workers", "2",
                "--out", tmp_path)
    assert (r.returncode, r.stderr) == (2, "error: --time-workers: give two or more worker counts >= 1, got '2'\n")


def test_sweep_on_an_existing_cluster_by_scheduler_address(fmu_dir, tmp_path):
    from dask.distributed import LocalCluster
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        r = run_cli("sweep", SCENARIOS / "tire_speed.yaml", "--grid", "inputs[2].value=5,20", "--set", "run.stop=1.0",
                    "--scheduler", cluster.scheduler_address, "--out", tmp_path, timeout=300)
        worker_pids = {nanny.pid for nanny in cluster.workers.values()}
    assert r.returncode == 0, r.stderr
    assert "2 cases (0 failed) on 1 worker processes" in r.stdout
    with open(tmp_path / "sweep.csv") as f:
        rows = list(csv.DictReader(f))
    assert [row["status"] for row in rows] == ["ok", "ok"]
    assert {int(row["worker_pid"]) for row in rows} == worker_pids      # the cases ran on that cluster
