"""The toolkit as an installed user has it: the wheel in a fresh virtual environment with the base dependencies
only, used from an empty folder outside the clone; where each component's FMU comes from; which registry a
scenario's folder sees."""
import hashlib
import json
import os
import subprocess
import sys
import textwrap
import venv
from pathlib import Path

import pytest

import cosim

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "fixtures"))
from cosim_testkit import run_cli  # noqa: E402

OWN_SCENARIO = """\
components:
  column: {block: SteeringColumn}
  tire: {block: LuGreTire, backend: python}
connections:
  - {from: column.delta, to: tire.delta}
  - {from: column.delta_dot, to: tire.delta_dot}
  - {from: tire.tau_load, to: column.tau_load}
inputs:
  - {to: column.tau_driver, type: step, height: 0.5}
  - {to: tire.v, type: constant, value: 5.0}
run: {stop: 1.0, step: 0.001}
"""


def test_a_parent_folders_table_does_not_decide_what_a_scenario_loads(fmu_dir, tmp_path):
    """Another user's pyproject.toml in a parent folder names other contracts and FMUs: a scenario in a child
    folder still loads the installed blocks, and validate says where each FMU came from."""
    parent = tmp_path / "shared"
    (parent / "theirs").mkdir(parents=True)
    (parent / "pyproject.toml").write_text('[tool.cosim.blocks]\ncontracts = "theirs"\nfmus = "theirs"\n')
    child = parent / "me"
    child.mkdir()
    (child / "own.yaml").write_text(OWN_SCENARIO)
    r = run_cli("validate", "own.yaml", cwd=child)
    assert r.returncode == 0, r.stderr
    origin = [line for line in r.stdout.splitlines() if line.startswith("column: ")]
    assert origin and "from entry point cosim.blocks:eps (fmus.distribution:blocks)" in origin[0]
    assert str(parent / "theirs") not in r.stdout
    # the same table in the scenario's own folder is an explicit override
    (child / "pyproject.toml").write_text('[tool.cosim.blocks]\ncontracts = "theirs"\nfmus = "theirs"\n')
    (child / "theirs").mkdir()
    r = run_cli("validate", "own.yaml", cwd=child)
    assert r.returncode == 2 and "unknown block 'SteeringColumn'" in r.stderr


def test_metrics_json_records_where_each_fmu_came_from(fmu_dir, tmp_path):
    (tmp_path / "own.yaml").write_text(OWN_SCENARIO)
    r = run_cli("run", tmp_path / "own.yaml", "--quiet", "--no-plots", "--out", tmp_path / "out", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    components = json.loads((tmp_path / "out" / "metrics.json").read_text())["components"]
    assert set(components) == {"column", "tire"}
    for origin in components.values():
        assert origin["registry"] == "entry point cosim.blocks:eps (fmus.distribution:blocks)"
        assert origin["sha256"] == hashlib.sha256(Path(origin["path"]).read_bytes()).hexdigest()
    assert components["tire"]["path"].endswith("python/LuGreTire.fmu")


def test_a_shipped_scenario_runs_by_name_and_examples_are_copied(fmu_dir, tmp_path):
    r = run_cli("run", "closed_loop_lqr", "--quiet", "--no-plots", "--set", "run.stop=1.0", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "results" / "closed_loop_lqr" / "results.csv").is_file()
    r = run_cli("run", "closed_lqr", cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.startswith("error: scenario: no file 'closed_lqr', and no shipped scenario "
                                                     "of that name (did you mean 'closed_loop_lqr'")
    r = run_cli("run", "xyzzy", cwd=tmp_path)      # nothing close: the list of runnable ones, not the report specs
    listed = r.stderr.split("(shipped: ", 1)[1].rstrip().rstrip(")").split(", ")
    assert r.returncode == 2 and "closed_loop_lqr" in listed and "report" not in listed and "accuracy" not in listed
    r = run_cli("examples", tmp_path / "ex", cwd=tmp_path)
    assert r.returncode == 0
    copied = {p.name for p in (tmp_path / "ex").iterdir()}
    assert {"closed_loop_lqr.yaml", "tire_speed.yaml", "tire_steer_rate.csv"} <= copied
    r = run_cli("run", tmp_path / "ex" / "tire_speed.yaml", "--quiet", "--no-plots", "--set", "run.stop=0.5",
                "--out", tmp_path / "tire", cwd=tmp_path)   # its table file came along
    assert r.returncode == 0, r.stderr


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """A fresh virtual environment with the wheel and the base dependencies only: (its python, an empty folder,
    the environment to run in, with its own cache folder)."""
    work = tmp_path_factory.mktemp("installed")
    wheels = work / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "-q", "-w", str(wheels)],
                   check=True, capture_output=True, timeout=600)
    env_dir = work / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    python = env_dir / "bin" / "python"
    wheel = next(wheels.glob("eps_cosim-*.whl"))
    subprocess.run([str(python), "-m", "pip", "install", "-q", "--disable-pip-version-check", str(wheel)],
                   check=True, capture_output=True, timeout=900)
    empty = work / "empty"
    empty.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "COSIM_KERNEL", "EPS_FMU_DIR",
                                                            "EPS_CONTRACTS_DIR")}
    env.update(COSIM_CACHE_DIR=str(work / "cache"), PATH=f"{env_dir / 'bin'}:{env['PATH']}")
    return python, empty, env


def _in(installed, *argv, timeout=600):
    python, empty, env = installed
    return subprocess.run([str(Path(python).parent / "cosim"), *map(str, argv)], cwd=empty, env=env,
                          capture_output=True, text=True, timeout=timeout)


def test_the_wheel_alone_runs_from_an_empty_folder(installed):
    python, empty, env = installed
    extras = subprocess.run([str(python), "-c", "import importlib.util as u; print([m for m in ('dask', 'pytest', "
                             "'hypothesis', 'pyarrow') if u.find_spec(m)])"], capture_output=True, text=True, env=env)
    assert extras.stdout.strip() == "[]"   # the base install only
    first = _in(installed, "run", "closed_loop_lqr", "--no-plots")
    assert first.returncode == 0, first.stderr
    assert "note: building the FMUs of entry point cosim.blocks:eps" in first.stderr   # on first use, into the cache
    assert "note: compiling the cosim stepping kernel" in first.stderr
    check = _in(installed, "validate", "closed_loop_lqr")
    assert "stepping loop: kernel (fixed-step loop with held inputs in C)" in check.stdout, check.stdout
    assert str(Path(env["COSIM_CACHE_DIR"]) / "blocks") in check.stdout
    metrics = json.loads((empty / "results" / "closed_loop_lqr" / "metrics.json").read_text())
    assert metrics["status"] == "ok" and metrics["metrics"]["theta_sw_release_overshoot"] == 0.0
    (empty / "own.yaml").write_text(OWN_SCENARIO)
    own = _in(installed, "run", "own.yaml", "--no-plots", "--quiet")
    assert own.returncode == 0, own.stderr
    fmus = _in(installed, "fmus", "exported")
    assert fmus.returncode == 0, fmus.stderr
    exported = sorted((empty / "exported").rglob("*.fmu"))
    assert len(exported) == 12 and (empty / "exported" / "contracts" / "EpsEcu.yaml").is_file()
    for fmu in exported:
        done = subprocess.run([str(python), "-m", "fmpy", "validate", str(fmu)], capture_output=True, text=True,
                              env=env)
        assert done.returncode == 0 and done.stdout.strip() == "No problems found.", (fmu, done.stdout, done.stderr)
    certified = _in(installed, "certify", "EpsEcu", empty / "exported" / "native" / "fmi3" / "EpsEcu.fmu")
    assert certified.returncode == 0, certified.stdout
    assert certified.stdout.splitlines()[-1] == ("EpsEcu.fmu passes 10 of 10 cases of block EpsEcu (profile "
                                                 "assist_controller, torque_observer)")
    sweep = _in(installed, "sweep", "closed_loop_lqr", "--grid", "run.stop=1,2")
    assert sweep.returncode == 2 and "pip install 'eps-cosim[sweep]'" in sweep.stderr


def test_cosim_build_rebuilds_into_the_cache(installed):
    done = _in(installed, "build")
    assert done.returncode == 0, done.stderr
    assert "cosim stepping kernel" in done.stdout and "native/fmi3/EpsEcu.fmu" in done.stdout
    assert "cosim Model Exchange partition" in done.stdout   # its headers came with the wheel
