"""The README is a front page: short, and its commands and its Python example run as written (in an empty folder
outside the clone)."""
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def test_the_readme_is_a_front_page():
    assert len(README.splitlines()) < 120
    for target in re.findall(r"\]\(([^)#]+)\)", README):   # every link points at a file of the clone
        assert (ROOT / target).exists(), target


def test_the_readme_commands_and_python_example_run(fmu_dir, tmp_path):
    env = dict(os.environ, PYTHONPATH="")
    own = README.split("## From a folder of your own", 1)[1].split("\n## ", 1)[0]
    commands = [line.split("#")[0].split() for line in own.splitlines() if line.startswith("    cosim ")]
    runnable = [c for c in commands if "supplier.fmu" not in c]    # a supplier's FMU is the user's own
    assert [c[1] for c in runnable] == ["run", "examples", "fmus", "export-ssp", "run"]
    for command in runnable:
        done = subprocess.run([sys.executable, "-m", "cosim", *command[1:]], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, (command, done.stderr)
    example = re.search(r"```python\n(.*?)```", README, re.S).group(1)
    done = subprocess.run([sys.executable, "-c", example], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr
    status, error = done.stdout.splitlines()[0].split()
    assert status == "ok" and 0 < float(error) < 0.2    # N.m: the driver-torque estimate's RMS error
    assert done.stdout.splitlines()[1] == "drop-in ['assist_controller', 'torque_observer']"
    assert (tmp_path / "results" / "torque" / "results.csv").is_file()
