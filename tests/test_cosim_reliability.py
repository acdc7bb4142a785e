"""Interrupts, timeouts, hangs and crashes (cosim.stopping, cosim.isolation), and the smaller findings of the
reliability issue: a malformed block registry, export-ssp errors, pacing, Model Exchange and iteration limits."""
import contextlib
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "fixtures"))
from cosim_testkit import REPO, trouble_fixture  # noqa: E402

import cosim  # noqa: E402
import cosim.apps.cli  # noqa: E402
from cosim.instance import CRASHED, TIMED_OUT  # noqa: E402
from cosim.isolation import ChildLost, call_out_of_process  # noqa: E402

SCENARIOS = REPO / "cosim" / "scenarios"


def cli(*argv):
    """(exit code, stderr) of python -m cosim ARGV in this process."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = cosim.apps.cli.main([str(a) for a in argv])
    return code, err.getvalue()


def start(*args, cwd=None, tmpdir=None):
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    if tmpdir is not None:
        env["TMPDIR"] = str(tmpdir)
    return subprocess.Popen([sys.executable, "-m", "cosim", *map(str, args)], cwd=cwd or REPO, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.fixture(scope="module")
def trouble(tmp_path_factory):
    """A scenario folder with the fixture FMU that aborts, hangs, segfaults or sleeps from t = 0.5 on."""
    fmu = trouble_fixture()
    if fmu is None:
        pytest.skip("no C compiler")
    folder = tmp_path_factory.mktemp("trouble")
    (folder / "trouble.fmu").write_bytes(Path(fmu).read_bytes())
    (folder / "s.yaml").write_text("components:\n  clock: {fmu: trouble.fmu, parameters: {at: 0.5, mode: 0}}\n"
                                   "run: {stop: 1.0, step: 0.01}\n")
    return folder / "s.yaml"


def metrics(folder):
    return json.loads((Path(folder) / "metrics.json").read_text())


def rows(folder):
    return len((Path(folder) / "results.csv").read_text().splitlines()) - 1


# --- Ctrl-C ---------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("sets", [["run.real_time=1.0"], ["run.stop=200000", "run.output_interval=1.0"]],
                         ids=["paced Python loop", "compiled kernel"])
def test_ctrl_c_stops_at_a_step_boundary_and_writes_the_rows(fmu_dir, tmp_path, sets):
    (tmp_path / "tmp").mkdir()
    p = start("run", SCENARIOS / "closed_loop_lqr.yaml", "--out", tmp_path / "out", "--no-plots", "--quiet",
              *[a for s in sets for a in ("--set", s)], tmpdir=tmp_path / "tmp")
    deadline = time.monotonic() + 60
    while not list((tmp_path / "tmp").iterdir()) and time.monotonic() < deadline:
        time.sleep(0.05)          # the FMUs are being extracted: the loop starts right after
    time.sleep(1.5)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    m = metrics(tmp_path / "out")
    assert m["status"] == "interrupted" and m["error"].startswith("interrupted (Ctrl-C) at t = ")
    assert err.strip().splitlines()[-1] == f"error: {m['error']}"
    assert 0 < m["simulated_time"] < (20.0 if "run.real_time=1.0" in sets else 200000)
    if "run.real_time=1.0" in sets:
        assert m["real_time"]["steps"] == m["steps"] > 300        # about 1.5 s of a paced 20 s run
        assert rows(tmp_path / "out") >= m["steps"]                # recorded every step, up to the stop
    else:
        assert rows(tmp_path / "out") >= 1


# --- timeouts and hangs -----------------------------------------------------------------------------------------

def test_a_slow_run_stops_at_its_timeout_with_its_rows(trouble, tmp_path):
    code, err = cli("run", trouble, "--out", tmp_path / "out", "--no-plots", "--quiet", "--timeout", "1",
                    "--set", "components.clock.parameters.mode=4", "--set", "components.clock.parameters.nap=0.05")
    m = metrics(tmp_path / "out")
    assert code == 1 and m["status"] == "timeout", err
    assert m["error"].startswith("run.timeout: stopped at t = ") and "after 1 s of wall time" in m["error"]
    assert 50 <= rows(tmp_path / "out") < 101     # 0.5 s fast, then 50 ms per step


def test_a_hanging_fmu_with_timeout_5_ends_within_seconds_with_its_rows(trouble, tmp_path):
    """Isolated (--timeout 5): the worker is killed at the timeout and the run ends normally. In the process (here
    with --timeout 2): the loop is stuck in fmi2DoStep (the kernel's C loop); the command writes the rows up to
    it 2 s after the timeout and ends the process."""
    for timeout, isolate in (("2", []), ("5", ["--isolate"])):
        wall0 = time.monotonic()
        p = start("run", trouble, "--out", tmp_path / "out", "--no-plots", "--quiet", "--timeout", timeout, *isolate,
                  "--set", "components.clock.parameters.mode=2", cwd=tmp_path)
        _, err = p.communicate(timeout=60)
        wall = time.monotonic() - wall0
        m = metrics(tmp_path / "out")
        assert p.returncode == 1, err
        assert rows(tmp_path / "out") == 50        # t = 0 .. 0.49: every step before the hang
        assert wall < float(timeout) + 2 + 8       # the timeout, the grace in the process, start-up
        if isolate:
            assert m["status"] == "failed"
            assert m["error"] == ("clock: fmi2DoStep did not return at t = 0.49: no answer by the run's timeout "
                                  "(5 s); its process was killed")
        else:
            assert m["status"] == "timeout"
            assert m["error"].startswith("run.timeout: no step boundary reached 2 s after the 2 s timeout: an FMU "
                                         "call has not returned (rows kept up to t = 0.49)")
        assert err.strip().splitlines()[-1] == f"error: {m['error']}"


# --- crashes ------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("mode, signal_name", [(1, "SIGABRT (signal 6)"), (3, "SIGSEGV (signal 11)")])
def test_a_crashing_fmu_under_isolation_is_reported_by_name_with_its_rows(trouble, tmp_path, mode, signal_name):
    code, err = cli("run", trouble, "--out", tmp_path / "out", "--no-plots", "--quiet", "--isolate",
                    "--set", f"components.clock.parameters.mode={mode}")
    m = metrics(tmp_path / "out")
    assert code == 1
    assert m["error"] == f"clock: fmi2DoStep crashed at t = 0.49: its process died of {signal_name}"
    assert rows(tmp_path / "out") == 50


def test_without_isolation_a_crash_takes_the_process(trouble, tmp_path):
    """What isolation is for: the abort ends the whole master (and the documentation says to isolate)."""
    p = start("run", trouble, "--out", tmp_path / "out", "--no-plots", "--quiet",
              "--set", "components.clock.parameters.mode=1")
    p.communicate(timeout=60)
    assert p.returncode == -signal.SIGABRT
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("name, sets", [
    ("closed_loop_lqr", ["run.stop=1"]),
    ("closed_loop_lqr", ["run.stop=1", "components.column.backend=python", "components.ecu.fmi_version=3"]),
    ("closed_loop_lqr_step_control", ["run.stop=0.5"]),           # FMU states saved and restored in the worker
    ("driver_arm_loop", ["run.stop=0.3"]),                        # iterated coupling, a pythonfmu driver arm
    ("torque_estimation_me", ["run.stop=0.05"]),                  # Model Exchange through the worker
])
def test_isolated_components_give_the_same_bytes(fmu_dir, tmp_path, name, sets):
    flags = [a for s in sets for a in ("--set", s)]
    assert cli("run", SCENARIOS / f"{name}.yaml", "--out", tmp_path / "a", "--no-plots", "--quiet", *flags)[0] == 0
    assert cli("run", SCENARIOS / f"{name}.yaml", "--out", tmp_path / "b", "--no-plots", "--quiet", "--isolate",
               *flags)[0] == 0
    assert (tmp_path / "a" / "results.csv").read_bytes() == (tmp_path / "b" / "results.csv").read_bytes()


def test_an_isolated_component_is_stepped_in_python_and_said_so(fmu_dir, capsys):
    code = cosim.apps.cli.main(["validate", str(SCENARIOS / "closed_loop_lqr.yaml"), "--set",
                           "components.ecu.isolate=true"])
    assert code == 0
    assert ("stepping loop: python (isolated components (ecu) are called in their worker processes from Python)"
            in capsys.readouterr().out)


# --- certify -------------------------------------------------------------------------------------------------------

def _abort():
    os.abort()


def test_call_out_of_process_returns_raises_and_reports_crashes_and_timeouts():
    assert call_out_of_process(sum, [1, 2, 3]) == 6
    with pytest.raises(ZeroDivisionError):
        call_out_of_process(divmod, 1, 0)
    with pytest.raises(ChildLost) as lost:
        call_out_of_process(_abort)
    assert lost.value.status == CRASHED and lost.value.detail == "its process died of SIGABRT (signal 6)"
    with pytest.raises(ChildLost) as lost:
        call_out_of_process(time.sleep, 30, timeout=0.5)
    assert lost.value.status == TIMED_OUT and "timeout (0.5 s)" in lost.value.detail


def test_certify_with_isolate_and_timeout_reports_a_crashing_case_and_runs_the_others(fmu_dir, monkeypatch, capsys):
    import importlib
    module = importlib.import_module("cosim.apps.certify")   # cosim.apps.certify is also the function
    real = module.run_case

    def run_case(case, *args):
        if case.name == "speeds":
            os.abort()
        return real(case, *args)
    monkeypatch.setattr(module, "run_case", run_case)
    code = cosim.apps.cli.main(["certify", "LuGreTire", str(fmu_dir / "native" / "fmi2" / "LuGreTire.fmu"),
                           "--isolate", "--timeout", "60"])
    out = capsys.readouterr().out
    assert code == 1
    assert "case speeds: FAIL (the case's process died of SIGABRT (signal 6))" in out, out
    assert "case standstill: pass" in out
    assert "LuGreTire.fmu FAILS" in out and "1 of 2 cases of block LuGreTire" in out, out


# --- the smaller findings -------------------------------------------------------------------------------------------

REGISTRY = '[tool.cosim.blocks]\ncontracts = "{contracts}"\nfmus = "{fmus}"\n'
BACKEND = '[tool.cosim.blocks.backends]\nnative = {{path = "{path}"{more}}}\n'
TABLES = {   # name -> (pyproject.toml text, expected error after the file name)
    "not UTF-8": (b"\xff\xfe[tool]\n", ": is not UTF-8 text (byte 0xff at offset 0)"),
    "blocks = 5": ("[tool.cosim]\nblocks = 5\n", " [tool.cosim.blocks]: must be a table, got int 5"),
    "tool = 5": ("tool = 5\n", " [tool]: must be a table, got int 5"),
    "fmi_versions = []": (REGISTRY + BACKEND.format(path="n/{block}.fmu", more=", fmi_versions = []"),
                          " [tool.cosim.blocks] backends.native.fmi_versions: must be a non-empty list of FMI "
                          "versions 2 and 3, got []"),
    "{nope}": (REGISTRY + BACKEND.format(path="n/{nope}/{block}.fmu", more=""),
               " [tool.cosim.blocks] backends.native.path: path pattern 'n/{nope}/{block}.fmu': {nope} is not "
               "allowed; the only fields are {block} and {fmi_version}"),
    "{0}": (REGISTRY + BACKEND.format(path="n/{0}.fmu", more=""), " [tool.cosim.blocks] backends.native.path: path "
                                                                  "pattern 'n/{0}.fmu': {0} is not allowed"),
    "unclosed brace": (REGISTRY + BACKEND.format(path="n/{block.fmu", more=""),
                       " [tool.cosim.blocks] backends.native.path: path pattern 'n/{block.fmu' is malformed"),
    "attribute access": (REGISTRY + BACKEND.format(path="n/{block.__class__.__name__}.fmu", more=""),
                         " [tool.cosim.blocks] backends.native.path: path pattern 'n/{block.__class__.__name__}.fmu': "
                         "{block.__class__.__name__} is not allowed"),
    "python_path = [5]": (REGISTRY + "python_path = [5]\n", " [tool.cosim.blocks] python_path[0]: must be a string "
                                                           "(a folder), got int"),
    "deep nesting": ("x = " + "[" * 5000 + "]" * 5000 + "\n", ": invalid TOML: nested too deeply"),
    "unknown key": (REGISTRY + 'contract = "x"\n', " [tool.cosim.blocks] contract: unknown key (allowed: contracts, "),
    "backend not a table": (REGISTRY + "[tool.cosim.blocks.backends]\nnative = 7\n",
                            " [tool.cosim.blocks] backends.native: needs path = "),
}


@pytest.mark.parametrize("case", list(TABLES))
def test_malformed_block_registry_is_one_line_error(case, tmp_path):
    text, message = TABLES[case]
    if isinstance(text, str):
        text = text.replace("{contracts}", str(REPO / "fmus" / "contracts")).replace("{fmus}", str(REPO / "build"
                                                                                                     / "fmus"))
    (tmp_path / "pyproject.toml").write_bytes(text if isinstance(text, bytes) else text.encode())
    (tmp_path / "s.yaml").write_text("components:\n  c: {block: SteeringColumn}\nrun: {stop: 0.01, step: 0.001}\n")
    code, err = cli("validate", tmp_path / "s.yaml")
    assert code == 2 and err.startswith(f"error: {tmp_path / 'pyproject.toml'}{message}"), err
    assert len(err.splitlines()) == 1


def test_export_ssp_refuses_a_folder_an_unwritable_path_and_a_failing_compiler(fmu_dir, tmp_path, monkeypatch):
    lqr = SCENARIOS / "closed_loop_lqr.yaml"
    (tmp_path / "dir.ssp").mkdir()
    (tmp_path / "file").write_text("")
    assert cli("export-ssp", lqr, "--out", tmp_path / "dir.ssp") == (
        2, f"error: --out: {tmp_path / 'dir.ssp'} is a folder; give the name of the .ssp file to write\n")
    assert cli("export-ssp", lqr, "--out", tmp_path / "file" / "a.ssp") == (
        2, f"error: --out: cannot write {tmp_path / 'file' / 'a.ssp'}: {tmp_path / 'file'} is not a folder\n")
    monkeypatch.setenv("CC", "false")
    assert cli("export-ssp", lqr, "--out", tmp_path / "a.ssp") == (
        2, "error: inputs: exporting input signals: compiling signal_source.c with false failed (exit 1); set CC to "
           "a working C compiler\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir.ssp", "file"]     # no archive, no partial one


@pytest.mark.parametrize("name, sets, message", [
    ("closed_loop_lqr", ["run.real_time=1e-300"], "run.real_time: a factor of 1e-300 paces the 20 s run over 2e+301 s "
                                                  "of wall time, more than the limit 1e+07 s (about 116 days)"),
    ("torque_estimation_me", ["components.column.solver.rtol=1e300"],
     "components.column.solver.rtol: must be a number > 0 and <= 0.1 (a relative tolerance above 10 % gives no "
     "meaningful solution), got 1e+300"),
    ("torque_estimation_me", ["components.column.solver.max_step=1e-300"],
     "components.column.solver.max_step: (run.stop - run.start) / max_step = 2e+301 solver steps at least, more than "
     "the limit 1e+09; raise max_step"),
    ("driver_arm_loop", ["run.iterate_loops.max_iterations=1000000000000"],
     "run.iterate_loops.max_iterations: must be an integer from 1 to 1000, got 1000000000000"),
    ("closed_loop_lqr", ["run.timeout=0"], "run.timeout: must be a number of seconds > 0 and <= 1e7, got 0"),
])
def test_limits_are_named_before_the_run(fmu_dir, name, sets, message):
    code, err = cli("validate", SCENARIOS / f"{name}.yaml", *[a for s in sets for a in ("--set", s)])
    assert (code, err) == (2, f"error: {message}\n")


def test_model_exchange_stops_calling_an_fmu_after_its_first_error_and_shows_it(fmu_dir):
    r = cosim.run(SCENARIOS / "torque_estimation_me.yaml", ["run.stop=0.1", "components.column.parameters.Jv=1e-300"])
    assert r.status == "failed"
    assert r.error.startswith("column: fmi2SetContinuousStates returned error at t = "), r.error
    assert "theta_sw) = inf: must be finite" in r.error and "not allowed in state Error" not in r.error
