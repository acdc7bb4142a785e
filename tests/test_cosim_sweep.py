"""cosim sweep: grid and Monte-Carlo cases on a dask LocalCluster, one tidy table, failed cases recorded."""
import csv
import os
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
from cosim_testkit import run_cli  # noqa: E402

import cosim  # noqa: E402
from cosim.errors import ScenarioError  # noqa: E402
from cosim.apps.sweep_cases import make_cases, parse_grid, parse_samples, split_values  # noqa: E402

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


# --- checked before the cluster starts ------------------------------------------------------------------------

def _sweep_cli(*argv):
    """(exit code, stderr) of python -m cosim sweep ARGV in this process (refusals come before any cluster)."""
    import contextlib
    import io
    import cosim.apps.cli
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = cosim.apps.cli.main(["sweep"] + [str(a) for a in argv])
    return code, err.getvalue()


TIRE = SCENARIOS / "tire_speed.yaml"
REFUSED = {
    "the same key twice": (["--grid", "run.stop=1,2", "--grid", "run.stop=3,4"],
                           "--grid run.stop: given twice; list all its values in one --grid"),
    "grid and samples": (["--grid", "run.stop=1,2", "--samples", "2", "run.stop=uniform(1,2)"],
                         "--samples run.stop: is swept by --grid too"),
    "grid and set": (["--grid", "run.stop=1,2", "--set", "run.stop=3"],
                     "--set run.stop: is swept too; leave it to --grid or --samples"),
    "10^8 samples": (["--samples", "100000000", "run.stop=uniform(1,2)"],
                     "--max-cases: the sweep has 100000000 cases, more than the limit 10000; raise --max-cases or "
                     "sweep fewer values"),
    "1000 x 1000 grid": (["--grid", "run.stop=" + ",".join(str(i + 1) for i in range(1000)),
                          "--grid", "inputs[2].value=" + ",".join(str(i) for i in range(1000))],
                         "--max-cases: the sweep has 1000000 cases, more than the limit 10000"),
    "own case limit": (["--grid", "run.stop=1,2,3", "--max-cases", "2"], "--max-cases: the sweep has 3 cases, more "
                                                                         "than the limit 2"),
    "infinite bounds": (["--samples", "2", "run.stop=uniform(-inf,inf)"],
                        "--samples run.stop: uniform() takes finite numbers, got -inf,inf"),
    "negative seed": (["--samples", "2", "run.stop=uniform(1,2)", "--seed", "-1"],
                      "--seed: must be an integer from 0 to 2**63 - 1, got -1"),
    "unknown key": (["--grid", "run.stpo=1,2"], "run.stpo: unknown key (allowed: "),
}


@pytest.mark.parametrize("case", list(REFUSED))
def test_bad_sweeps_are_refused_before_the_cluster_starts(case, tmp_path):
    argv, message = REFUSED[case]
    code, err = _sweep_cli(TIRE, *argv, "--out", tmp_path / "out")
    assert code == 2 and err.startswith(f"error: {message}"), err
    assert len(err.splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_out_must_be_a_folder_of_sweep_results(fmu_dir, tmp_path):
    (tmp_path / "file").write_text("x")
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("mine")
    assert _sweep_cli(TIRE, "--grid", "run.stop=1,2", "--out", tmp_path / "file") == (
        2, f"error: --out: {tmp_path / 'file'} exists and is not a folder\n")
    assert _sweep_cli(TIRE, "--grid", "run.stop=1,2", "--out", tmp_path / "mine") == (
        2, f"error: --out: {tmp_path / 'mine'} holds files that are not a sweep's (notes.txt); choose a new or empty "
           f"folder\n")


def test_an_ssp_base_sweeps_and_a_bad_later_case_fails_alone(fmu_dir, tmp_path):
    ssp = tmp_path / "lqr.ssp"
    r = run_cli("export-ssp", SCENARIOS / "closed_loop_lqr.yaml", "--out", ssp, "--set", "run.stop=1",
                "--set", "run.algorithm=jacobi", "--set", "run.input_derivatives=0")
    assert r.returncode == 0, r.stderr
    r = run_cli("sweep", ssp, "--grid", "components.column.parameters.k=90,-1,110", "--workers", "1",
                "--out", tmp_path / "out", "--set", "run.input_derivatives=0", timeout=300)
    assert r.returncode == 1, r.stderr
    with open(tmp_path / "out" / "sweep.csv") as f:
        rows = list(csv.DictReader(f))
    assert [row["status"] for row in rows] == ["ok", "failed", "ok"]
    assert rows[1]["error"].startswith("invalid case: components.column.parameters.k: -1.0 is not > 0")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["case_0000", "case_0002", "sweep.csv",
                                                                   "sweep.parquet"]
    direct = cosim.run(load_ssp_(ssp), ["components.column.parameters.k=110", "run.input_derivatives=0"])
    assert np.array_equal(np.loadtxt(tmp_path / "out" / "case_0002" / "results.csv", delimiter=",", skiprows=1),
                          np.loadtxt(_csv(direct, tmp_path / "direct"), delimiter=",", skiprows=1))


def load_ssp_(path):
    from cosim.apps.ssp_import import load_ssp
    return load_ssp(path, ["components.column.parameters.k=110", "run.input_derivatives=0"])


def _csv(result, folder):
    cosim.write_results(result, folder, plots=False)
    return folder / "results.csv"


# --- a cluster whose workers do not see the client's files ------------------------------------------------------

def _can_unshare():
    import shutil
    import subprocess
    if shutil.which("unshare") is None or os.geteuid() != 0:
        return False
    return subprocess.run(["unshare", "--mount", "true"], capture_output=True).returncode == 0


@pytest.mark.skipif(not _can_unshare(), reason="needs root and unshare (a private mount namespace per worker)")
def test_sweep_on_workers_that_cannot_see_the_clients_folder(fmu_dir, tmp_path):
    """Each worker runs in a mount namespace of its own with an empty tmpfs mounted over the user's folder: the
    scenario, its FMU, its table file and its design hook exist only on the client. Every case must run and every
    case folder must be on the client (a worker writing one would write it into its own tmpfs)."""
    import shutil
    import subprocess
    from dask.distributed import Client, LocalCluster
    from cosim_testkit import trouble_fixture
    fmu = trouble_fixture()
    if fmu is None:
        pytest.skip("no C compiler")
    user = tmp_path / "user"
    user.mkdir()
    shutil.copy(fmu, user / "clock.fmu")
    (user / "drive.csv").write_text("time,u\n0,0\n1,2\n")
    (user / "mydesign.py").write_text("def trigger(at):\n    return {'at': at}\n")
    (user / "col.yaml").write_text(
        "components:\n  clock: {fmu: clock.fmu}\ninputs:\n  - {to: clock.u, type: table, file: drive.csv}\n"
        "design: {function: 'mydesign:trigger', args: {at: 5.0}, apply_to: clock}\n"
        "run: {stop: 1.0, step: 0.01}\nmetrics: [{name: final_y, type: final, of: clock.y}, "
        "{name: mean_u, type: mean, of: clock.u}]\n")
    script = ('mount -t tmpfs -o size=8m tmpfs "$0" && cd / && exec "$1" -m distributed.cli.dask_worker "$2" '
              '--nthreads 1 --no-dashboard --death-timeout 30')
    with LocalCluster(n_workers=0, processes=True, dashboard_address=None) as cluster:
        workers = [subprocess.Popen(["unshare", "--mount", "--propagation", "private", "sh", "-c", script, str(user),
                                     sys.executable, cluster.scheduler_address],
                                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                    env=dict(os.environ, PYTHONPATH=str(ROOT))) for _ in range(2)]   # the master
        try:
            with Client(cluster.scheduler_address) as client:
                client.wait_for_workers(2, timeout=120)
                seen = client.run(os.path.exists, str(user / "col.yaml"))
                assert list(seen.values()) == [False, False]      # the workers do not see the user's folder
            r = run_cli("sweep", user / "col.yaml", "--grid", "design.args.at=0.3,0.6", "--grid", "run.stop=0.5,1",
                        "--scheduler", cluster.scheduler_address, "--out", user / "out", cwd=user, timeout=300)
        finally:
            for w in workers:
                w.kill()
                w.wait()
    assert r.returncode == 0, r.stderr
    assert "4 cases (0 failed) on 2 worker processes" in r.stdout
    with open(user / "out" / "sweep.csv") as f:
        rows = list(csv.DictReader(f))
    assert [row["status"] for row in rows] == ["ok"] * 4
    for row in rows:
        values = ["design.args.at=" + row["design.args.at"], "run.stop=" + row["run.stop"]]
        direct = cosim.run(user / "col.yaml", values)
        assert (user / "out" / row["results"] / "results.csv").read_bytes() == \
            _csv(direct, tmp_path / f"direct_{row['case']}").read_bytes()
        assert float(row["mean_u"]) == pytest.approx(float(row["run.stop"]), rel=1e-12)   # the table file arrived


# --- interrupts and hangs -------------------------------------------------------------------------------------------

def test_ctrl_c_in_a_sweep_writes_the_table_of_the_finished_cases(fmu_dir, tmp_path):
    import signal
    import subprocess
    import time
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-m", "cosim", "sweep", str(TIRE), "--grid",
                          "inputs[2].value=" + ",".join(str(v) for v in range(1, 9)), "--set", "run.stop=1",
                          "--set", "run.real_time=1", "--workers", "2", "--out", str(tmp_path / "out")],
                         cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         # Ctrl-C as in a terminal, also when the tests run in the background (SIGINT ignored there)
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:      # wait until at least one case is done (the tmp folder holds it)
        done = list(tmp_path.glob(".out.tmp-*/case_*"))
        if done:
            break
        time.sleep(0.2)
    time.sleep(0.5)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    with open(tmp_path / "out" / "sweep.csv") as f:
        rows = list(csv.DictReader(f))
    assert 1 <= len(rows) < 8 and {row["status"] for row in rows} == {"ok"}
    assert f"error: interrupted (Ctrl-C): the table holds the {len(rows)} of 8 cases that finished" in err
    assert sorted(p.name for p in (tmp_path / "out").iterdir() if p.is_dir()) == [row["results"] for row in rows]


@pytest.fixture
def hanging(tmp_path):
    import shutil
    from cosim_testkit import trouble_fixture
    fmu = trouble_fixture()
    if fmu is None:
        pytest.skip("no C compiler")
    shutil.copy(fmu, tmp_path / "clock.fmu")
    path = tmp_path / "h.yaml"
    path.write_text("components:\n  clock: {fmu: clock.fmu, parameters: {at: 0.5, mode: 0}}\n"
                    "run: {stop: 1.0, step: 0.01}\nmetrics: [{name: final_y, type: final, of: clock.y}]\n")
    return path


def test_a_hanging_case_with_isolate_is_killed_at_its_timeout_and_keeps_its_rows(hanging, tmp_path):
    r = run_cli("sweep", hanging, "--grid", "components.clock.parameters.mode=0,2,0", "--timeout", "2", "--isolate",
                "--workers", "2", "--out", tmp_path / "out", timeout=300)
    assert r.returncode == 1, r.stderr
    with open(tmp_path / "out" / "sweep.csv") as f:
        rows = list(csv.DictReader(f))
    assert [row["status"] for row in rows] == ["ok", "failed", "ok"]
    assert rows[1]["error"] == ("clock: fmi2DoStep did not return at t = 0.49: no answer by the run's timeout (2 s); "
                                "its process was killed")
    assert len((tmp_path / "out" / "case_0001" / "results.csv").read_text().splitlines()) == 51


def test_a_case_hanging_in_the_worker_process_gets_its_worker_restarted(hanging, tmp_path, monkeypatch):
    """Without --isolate the stuck FMU call holds the worker: the client restarts that worker after the
    timeout, the master's grace and HANG_MARGIN (shortened here), and the other cases finish."""
    import cosim.apps.sweep
    monkeypatch.setattr(cosim.apps.sweep, "HANG_MARGIN", 0.5)
    code, err = _sweep_cli(hanging, "--grid", "components.clock.parameters.mode=0,2,0,0", "--timeout", "1",
                           "--workers", "2", "--out", tmp_path / "out")
    assert code == 1, err
    with open(tmp_path / "out" / "sweep.csv") as f:
        rows = list(csv.DictReader(f))
    assert [row["status"] for row in rows] == ["ok", "timeout", "ok", "ok"]
    assert rows[1]["error"].startswith("run.timeout: no step boundary reached 2.5 s after the 1 s timeout: an FMU "
                                       "call has not returned; its worker was restarted")
    assert not (tmp_path / "out" / "case_0001").exists()


def test_two_sweeps_into_one_out_each_leave_a_whole_sweep(tmp_path):
    """The folder of a sweep is written beside OUT and put in place under OUT's lock: the one finishing last is
    kept whole, never a mix of both (as for run)."""
    from cosim.apps.sweep import Output
    first, second = Output(tmp_path / "out"), Output(tmp_path / "out")
    first.write_case(0, {"results.csv": b"first"})
    second.write_case(0, {"results.csv": b"second"})
    second.write_case(1, {"results.csv": b"second"})
    second.finish([{"case": 0, "status": "ok"}, {"case": 1, "status": "ok"}])
    first.finish([{"case": 0, "status": "ok"}])
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["case_0000", "sweep.csv", "sweep.parquet"]
    assert (tmp_path / "out" / "case_0000" / "results.csv").read_bytes() == b"first"
    assert sorted(p.name for p in tmp_path.iterdir()) == [".out.lock", "out"]    # no temporary folder left


def test_a_case_runs_as_the_scenario_does_with_what_its_blocks_own_fmus_offer(fmu_dir):
    """A case is self-contained (its bundle's own registry): the blocks' implementations travel with it, so our
    ECU gets the sampling form the master picks for the exchange (end_of_step here, Gauss-Seidel after the
    column) and the case's results equal a direct run's, byte for byte."""
    from cosim.apps.sweep_bundle import prepare, run_case
    scenario = cosim.load_scenario(SCENARIOS / "closed_loop_observer.yaml", ["run.stop=1.0"])
    scenario.data["metrics"] = []   # their windows lie after 1 s
    prepared = prepare(scenario, [{}])
    row, files = run_case(prepared.bundle.payload(), prepared.data[0])
    assert row["status"] == "ok", row["error"]
    direct = cosim.run(scenario)
    folder = cosim.write_results(direct, Path(tempfile.mkdtemp()) / "direct", plots=False)
    assert files["results.csv"] == (Path(folder) / "results.csv").read_bytes()
