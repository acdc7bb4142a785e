"""Malformed input is exit 2 with its key path; failures carry the failing FMU's own log; runs never corrupt each
other; FMU binaries are loaded once per process."""
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "fixtures"))
from cosim_testkit import REPO, fixture_fmus, run_cli  # noqa: E402

import cosim  # noqa: E402
import cosim.apps.cli  # noqa: E402
from cosim import master  # noqa: E402

OBSERVER = REPO / "cosim" / "scenarios" / "closed_loop_observer.yaml"
ALIAS_BOMB = "".join(f"  b{i}: &b{i} [{', '.join([f'*b{i - 1}'] * 10)}]\n" for i in range(1, 6))


def _cli(capsys, *argv):
    """(exit code, stderr) of `python -m cosim ARGV` run in this process (an exception would fail the test)."""
    code = cosim.apps.cli.main([str(a) for a in argv])
    return code, capsys.readouterr().err


def _scenario(tmp_path, text, name="s.yaml"):
    path = tmp_path / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return path


BASE = OBSERVER.read_text()
CASES = {  # name -> (scenario text or None for the shipped file, --set values, expected start of the message)
    "not utf-8": (b"name: \xff\n" + BASE.encode(), [], "s.yaml is not UTF-8 text (byte 0xff at offset 6)"),
    "deep nesting": ("components: " + "[" * 10000 + "]" * 10000, [], "s.yaml: nested deeper than 64 levels"),
    "huge integer": (None, ["run.stop=1" + "0" * 400], "run.stop: 1000"),
    "huge stop": (None, ["run.stop=1e300"], "run.step: (run.stop - run.start) / run.step = 1e+303 steps"),
    "tiny step": (None, ["run.step=1e-12"], "run.step: (run.stop - run.start) / run.step = 2e+13 steps, more "
                                            "than the limit 1e+09"),
    "record size": (None, ["run.step=1e-7", "run.output_interval=1e-7"],
                    "run: recording 200000001 rows x 9 columns = 1.8e+09 values, more than the limit 1e+08"),
    "date": (None, ["name=2024-01-01"], "name: !!timestamp values are not supported"),
    "binary": ("x: !!binary aGVsbG8=\n" + BASE, [], "x: !!binary values are not supported"),
    "set": (None, ["description=!!set {a, b}"], "description: !!set values are not supported"),
    "integer key top": ("1: x\n" + BASE, [], "1: keys must be strings, got int key '1'"),
    "integer key parameters": (None, ["components.ecu.parameters={3: 1.0}"],
                               "components.ecu.parameters.3: keys must be strings"),
    "integer key components": (BASE.replace("  column: {block", "  7: {block"), [], "components.7: keys must be"),
    "duplicate key": (BASE + "name: again\n", [], "name: duplicate key (line"),
    "alias bomb": ("bombs:\n  b0: &b0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]\n" + ALIAS_BOMB + BASE, [],
                   "s.yaml: expands to"),
    "invalid --set yaml": (None, ["run.stop=[1"], "--set run.stop: invalid YAML (line 1, column 3)"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_malformed_input_is_exit_2_with_the_key_path(case, tmp_path, capsys):
    text, sets, message = CASES[case]
    path = OBSERVER if text is None else _scenario(tmp_path, text)
    code, err = _cli(capsys, "validate", path, *[a for s in sets for a in ("--set", s)])
    assert code == 2
    assert err.startswith("error: " + message), err
    assert len(err.strip().splitlines()) == 1


def test_alias_expansion_is_refused_before_it_costs(tmp_path, capsys):
    import time
    path = _scenario(tmp_path, "bombs:\n  b0: &b0 [" + ", ".join(["1"] * 10) + "]\n"
                     + "".join(f"  b{i}: &b{i} [{', '.join([f'*b{i - 1}'] * 10)}]\n" for i in range(1, 9)) + BASE)
    t0 = time.perf_counter()
    code, err = _cli(capsys, "validate", path)
    assert code == 2 and "more than the limit 100000" in err
    assert time.perf_counter() - t0 < 2.0   # 10**9 nodes if expanded


def test_table_files(tmp_path, capsys):
    for name, content, message in (("ragged.csv", b"t,a,b\n0,1\n1,2\n", "table ragged.csv line 2 has 2 columns, "
                                                                       "the header 3"),
                                   ("latin.csv", b"t,a\n0,\xe9\n", "latin.csv is not UTF-8 text (byte 0xe9"),
                                   ("inf.csv", b"t,a\n0,1e400\n", "table inf.csv: every value must be a finite number")):
        (tmp_path / name).write_bytes(content)
        text = BASE.replace("{to: column.tau_driver, type: driver_profile, amplitude: 1.0, t_release: 16.0}",
                            f"{{to: column.tau_driver, type: table, file: {tmp_path / name}}}")
        code, err = _cli(capsys, "validate", _scenario(tmp_path, text))
        assert code == 2 and err.startswith("error: inputs[0].file: " + message), err


def test_design_hook_results(tmp_path, capsys):
    (tmp_path / "hooks13.py").write_text(textwrap.dedent("""
        import sys
        import numpy as np
        def array(): return np.zeros(3)
        def array_value(): return {"K[1]": np.zeros(3)}
        def leave(): sys.exit(0)
    """))
    key = "components.ecu.design.function"
    expected = {"array": f"{key}: hooks13:array returned ndarray, expected a dict",
                "array_value": f"{key} (returned 'K[1]'): expected a number, string or boolean, got "
                               "ndarray of shape (3,)",
                "leave": f"{key}: hooks13:leave raised SystemExit: 0"}
    for function, message in expected.items():
        design = "design: {args: {q1: 3.0, q2: 12.0, r: 1.0, observer_poles: [-300.0, -330.0, -360.0]}}"
        assert design in BASE  # the shipped scenario still has the design this test replaces
        text = BASE.replace(design, f'design: {{function: "hooks13:{function}", args: {{}}}}')
        code, err = _cli(capsys, "validate", _scenario(tmp_path, text))
        assert code == 2 and err.startswith("error: " + message), err


def test_long_component_names_give_safe_file_names(tmp_path):
    long = "e" + "x" * 299
    text = (BASE.replace("  ecu:", f"  {long}:").replace("ecu.", f"{long}.").replace("apply_to: ecu", f"apply_to: {long}"))
    out = tmp_path / "out"
    p = run_cli("run", _scenario(tmp_path, text), "--set", "run.stop=0.05", "--quiet", "--out", out)
    assert p.returncode == 0, p.stderr
    names = sorted(f.name for f in out.iterdir())
    assert names[0] == "column.png" and names[2:] == ["metrics.json", "results.csv"]
    assert len(names[1]) == len("x" * 89 + "-0123456789.png") and names[1].startswith("exx")


def _past_the_checks(sets, **parameters):
    """Run OBSERVER with column parameters the plan refuses (below the declared min), so that the FMU fails."""
    plan = cosim.validate(cosim.load_scenario(OBSERVER, sets))
    plan.components["column"].parameters.update(parameters)
    return master.simulate(plan)


def test_a_value_below_the_declared_min_is_refused_before_the_run(fmu_dir, capsys):
    code, err = _cli(capsys, "validate", OBSERVER, "--set", "components.column.parameters.k=-1")
    assert (code, err) == (2, "error: components.column.parameters.k: -1.0 is not > 0, as SteeringColumn.fmu "
                              "declares for 'k' (min = 5e-324, the smallest double above 0)\n")
    code, err = _cli(capsys, "validate", OBSERVER, "--set", "components.column.parameters.Bv=-0.5")
    assert (code, err) == (2, "error: components.column.parameters.Bv: -0.5 is below the minimum 0 that "
                              "SteeringColumn.fmu declares for 'Bv'\n")


def test_failure_names_the_failing_fmus_own_reason():
    # the column fails; before, every FMI 2 log message went to the last instance created (the ECU)
    for backend in ("native", "python"):
        sets = ["run.stop=0.05"] + [f"components.{c}.backend={backend}" for c in ("column", "ecu")]
        r = _past_the_checks(sets, Jv=0.0)
        assert r.status == "failed"
        assert r.error.startswith("column: fmi2"), r.error
        log = r.error.partition("; FMU log: ")[2]
        assert "Jv = 0" in log and "SteeringColumn" in log and "EpsEcu" not in log, r.error


def test_after_a_failure_only_calls_the_state_allows(monkeypatch):
    # the column fails in initialization mode; the ECU, also in initialization mode, must get no fmi2Terminate
    calls = []
    raw = master.Instance.raw
    monkeypatch.setattr(master.Instance, "raw", lambda self, name: calls.append((self.name, self.mode, name))
                        or raw(self, name))
    r = _past_the_checks(["run.stop=0.05"], Jv=0.0)
    assert r.status == "failed"
    ends = [c for c in calls if c[2].endswith(("Terminate", "FreeInstance"))]
    assert ("ecu", "initialization", "fmi2FreeInstance") in ends and ("column", "initialization", "fmi2FreeInstance") in ends
    assert not [c for c in ends if c[2] == "fmi2Terminate"], ends
    calls.clear()
    assert cosim.run(OBSERVER, ["run.stop=0.01"]).ok   # a good run: terminate then free, in step mode
    ends = [c for c in calls if c[2].endswith(("Terminate", "FreeInstance"))]
    assert ends == [(n, "step", f) for n in ("ecu", "column") for f in ("fmi2Terminate", "fmi2FreeInstance")]


def test_non_finite_recorded_values_fail_by_default():
    fmus = fixture_fmus()
    data = {"components": {"g": {"fmu": str(fmus["gain"]), "parameters": {"k": 1e10}}},
            "inputs": [{"to": "g.u", "type": "constant", "value": 1.0}],
            "events": [{"time": 0.3, "set": "g.u", "value": 1e300}],
            "run": {"stop": 1.0, "step": 0.1, "outputs": ["g.u", "g.y"]}}
    r = cosim.run(data)
    assert r.status == "failed" and r.error == "g.y = inf at t = 0.4: not a finite number (the run diverged or " \
                                               "an FMU returned it)"
    assert len(r.time) == 5 and np.all(np.isfinite(r.data[:4]))   # the rows before the failure are kept
    data["run"]["abort_above"] = 1e12    # finite bounds stay
    r = cosim.run(data)
    assert r.status == "failed" and r.error.startswith("g.u = 1e+300 at t = 0.3: magnitude above run.abort_above")


WRITER = """
import sys
import numpy as np
import cosim
from cosim.results import Result
tag, out = float(sys.argv[1]), sys.argv[2]
for i in range(int(sys.argv[3])):
    n = 20000
    r = Result(columns=["a.x", "a.y"], time=np.arange(n) * 1.0, data=np.full((n, 2), tag), scenario=str(tag))
    cosim.write_results(r, out, plots=False)
"""


def test_two_processes_on_one_out_folder_leave_one_whole_result(tmp_path):
    out = tmp_path / "out"
    procs = [subprocess.Popen([sys.executable, "-c", WRITER, str(tag), str(out), "15"], cwd=REPO)
             for tag in (1.0, 2.0)]
    assert [p.wait(timeout=120) for p in procs] == [0, 0]
    table = np.loadtxt(out / "results.csv", delimiter=",", skiprows=1)
    tags = set(np.unique(table[:, 1:]))
    assert table.shape == (20000, 3) and len(tags) == 1
    assert json.loads((out / "metrics.json").read_text())["scenario"] == str(tags.pop())
    assert sorted(p.name for p in tmp_path.iterdir()) == [".out.lock", "out"]   # no temporary folder left


def test_an_out_folder_with_other_files_is_refused(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    code, err = _cli(capsys, "run", OBSERVER, "--set", "run.stop=0.01", "--out", tmp_path, "--quiet")
    assert code == 2 and err.startswith(f"error: --out: {tmp_path} holds files that are not cosim results (notes.txt)")
    assert (tmp_path / "notes.txt").read_text() == "mine"


REPEAT = """
import cosim, yaml
def rss_kb():
    return int(next(l for l in open("/proc/self/status") if l.startswith("VmRSS")).split()[1])
data = yaml.safe_load(open("cosim/scenarios/torque_estimation.yaml"))
data["components"]["ecu"].pop("design")   # the ECU's default gains: the LQR design would dominate the time of this test
data["run"]["stop"] = 0.01
scenario = cosim.from_dict(data, base_dir="cosim/scenarios")
for _ in range(10):
    assert cosim.run(scenario).ok
before = rss_kb()
for _ in range(100):
    assert cosim.run(scenario).ok
maps = sum(1 for l in open("/proc/self/maps") if l.rstrip().endswith("SteeringColumn.so") and " r-xp " in l)
print(rss_kb() - before, maps)
"""


def test_runs_in_one_process_reuse_the_binaries():
    p = subprocess.run([sys.executable, "-c", REPEAT], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    growth_kb, mappings = map(int, p.stdout.split())
    assert mappings == 1
    assert growth_kb < 2048, f"RSS grew {growth_kb} KiB over 100 runs"
