"""docs/vendor_ecu.md, run as a user would: every command of the page in a new empty folder outside the clone,
and every line the page quotes from a command's output found in what it prints (`...` stands for lines left out).
The one edit the page asks for (the ecu entry of closed_loop_lqr.yaml) is made with the page's own YAML."""
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "vendor_ecu.md"


def steps(text):
    """[(command, [quoted output lines] or None, YAML block before it or None)] in the page's order."""
    out, lines, i, yaml_block = [], text.splitlines(), 0, None
    while i < len(lines):
        line = lines[i]
        if line.startswith("```yaml"):
            j = lines.index("```", i + 1)
            yaml_block = "\n".join(lines[i + 1:j]) + "\n"
            i = j + 1
            continue
        if line.startswith("    ") and line.strip().split()[0] in ("cosim", "python"):
            quoted = None
            k = i + 1
            while k < len(lines) and not lines[k].strip():
                k += 1
            if k < len(lines) and lines[k] == "```":
                end = lines.index("```", k + 1)
                quoted = lines[k + 1:end]
            out.append((line.strip(), quoted, yaml_block))
            yaml_block = None
        i += 1
    return out


def test_the_vendor_ecu_walkthrough_runs_as_written(fmu_dir, tmp_path):
    folder = tmp_path / "mine"
    folder.mkdir()
    env = dict(os.environ, PYTHONPATH="", COSIM_NO_CACHE="1")
    cosim = [sys.executable, "-m", "cosim"]
    found = steps(PAGE.read_text())
    assert [c.split()[:2] for c, _, _ in found][:4] == [["python", "CLONE/tests/vendor/kit.py"],
                                                         ["cosim", "check-block"], ["cosim", "certify"],
                                                         ["cosim", "certify"]]
    ports = re.search(r"```yaml\n(omega_sw_meas: .*?)```", PAGE.read_text(), re.S).group(1)
    (folder / "ports.yaml").write_text(ports)
    for command, quoted, yaml_block in found:
        words = command.split()
        if words[0] == "python":
            argv = [sys.executable, words[1].replace("CLONE", str(ROOT))] + words[2:]
        else:
            argv = cosim + words[1:]
        if words[:2] == ["cosim", "run"] and words[2] == "lqr_acme.yaml":
            shipped = (folder / "examples" / "closed_loop_lqr.yaml").read_text()
            entry = re.search(r"^  ecu:\n(?:    .*\n)+", shipped, re.M).group(0)
            (folder / "lqr_acme.yaml").write_text(shipped.replace(entry, yaml_block))   # the page's ecu entry
        done = subprocess.run(argv, cwd=folder, env=env, capture_output=True, text=True, timeout=600)
        failing = "FAILS" in (quoted or [""])[-1]
        assert done.returncode == (1 if failing else 0), (command, done.stdout, done.stderr)
        printed = done.stdout.splitlines()
        position = 0
        for line in quoted or []:
            if line.strip() == "...":
                continue
            assert line in printed[position:], (command, line, done.stdout)
            position = printed.index(line, position) + 1
    ours = np.loadtxt(folder / "results" / "closed_loop_lqr" / "results.csv", delimiter=",", skiprows=1)
    theirs = np.loadtxt(folder / "results" / "lqr_acme" / "results.csv", delimiter=",", skiprows=1)
    scale = np.maximum(np.max(np.abs(ours), axis=0), 1e-300)
    assert np.all(np.abs(ours - theirs) <= 1e-11 * scale)
    assert (folder / "cert" / "junit.xml").is_file()
    shutil.rmtree(folder)
