"""The generated docs pages: tests/speed_page.py and tests/interop_page.py run (--quick, into tmp_path), their tables
hold sane measured numbers, and the committed docs/speed.md and docs/interop.md list the same rows as a fresh run
(never the same numbers: timings vary, and floats in their last digits)."""
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
import interop_tools  # noqa: E402
import page_kit  # noqa: E402
import speed_page  # noqa: E402

SCENARIOS = ROOT / "cosim" / "scenarios"


def _generate(script, tmp_path):
    out = tmp_path / f"{Path(script).stem}.md"
    r = subprocess.run([sys.executable, str(ROOT / "tests" / script), "--quick", "--out", str(out)], cwd=ROOT,
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr
    return out.read_text()


def _committed(name):
    return (ROOT / "docs" / name).read_text()


def _header_is_complete(text, script):
    assert f"Written by `python tests/{script}" in text
    assert re.search(r"on \d+ cores of .+, Python 3\.\d+\.\d+, eps-cosim ", text)
    assert re.search(r"load average (\d+\.\d\d|n/a) at the start", text)


def _first(cells):
    return float(cells.split()[0].rstrip("x"))


# --- docs/speed.md --------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def speed(fmu_dir, tmp_path_factory):
    return _generate("speed_page.py", tmp_path_factory.mktemp("speed"))


def test_speed_page_measures_what_it_says(speed):
    _header_is_complete(speed, "speed_page.py")
    assert "[accuracy.md](accuracy.md)" in speed
    t = page_kit.tables(speed)
    loop = t["The stepping loop"][1:]
    assert [r[0] for r in loop] == [label for label, *_ in speed_page.LOOP_ROWS]
    for label, steps, kernel, python, floor, dostep, python_per_kernel, kernel_per_floor in loop:
        kernel_us, rtf = float(kernel.split()[0]), float(kernel.split()[1].strip("()"))
        python_us, floor_us, dostep_us = float(python), float(floor), float(dostep)
        assert 0 < floor_us and 0 < dostep_us < python_us, label
        assert rtf == pytest.approx(1e3 / kernel_us, rel=0.01, abs=1), label     # 1 ms over the loop's time
        # one bench call per row (--quick): the ratios are those of the columns, at the page's digits
        assert float(python_per_kernel) == pytest.approx(python_us / kernel_us, rel=0.05), label
        assert float(kernel_per_floor) == pytest.approx(kernel_us / floor_us, rel=0.05), label
        if "pythonfmu" not in label:
            assert kernel_us < python_us and floor_us < python_us, label   # the kernel: 10-45x here
    (_, loop_kind, per_tick, tick_us, single_us, ratio), = t["Multi-rate: the ECU at 2 ms"][1:]
    assert loop_kind == "kernel" and per_tick == "column 1, ecu 0.5, tire 1"
    assert float(ratio) == pytest.approx(float(tick_us) / float(single_us), rel=0.05)
    e2e = {r[0]: float(r[1]) for r in t["End to end"][1:]}
    assert list(e2e) == ["first run, empty design memo (with plots)", "later runs (with plots)",
                         "later runs, `--no-plots`"]
    assert 0 < e2e["later runs, `--no-plots`"] < e2e["later runs (with plots)"]   # matplotlib: about 1 s here
    (_, kernel, python, isolated, per_python, per_kernel, per_component), = t["Isolated components"][1:]
    assert float(kernel) < float(python) < float(isolated)     # each call a round trip to another process
    assert float(per_component) > 0
    assert "Not measured with --quick." in speed


def test_committed_speed_page_lists_the_rows_of_a_fresh_run(speed):
    committed, fresh = page_kit.tables(_committed("speed.md")), page_kit.tables(speed)
    assert "Written by `python tests/speed_page.py --out docs/speed.md`" in _committed("speed.md")
    assert set(committed) == set(fresh) | {"Sweeps: 2 workers against 1"}
    for heading, rows in fresh.items():
        assert [r[0] for r in committed[heading]] == [r[0] for r in rows], heading
    sweep = committed["Sweeps: 2 workers against 1"][1:]
    assert [r[0] for r in sweep] == ["1 worker", "2 workers", "speed-up of 2 workers over 1"]
    assert _first(sweep[2][1]) > 0


# --- docs/interop.md ------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def interop(fmu_dir, tmp_path_factory):
    for module in ("libcosimpy", "ecospy"):   # .ci/run installs both (the interop extra)
        try:
            __import__(module)
        except (ImportError, OSError) as e:
            pytest.skip(f"{module} unavailable ({e}): the interop page compares with it")
    return _generate("interop_page.py", tmp_path_factory.mktemp("interop"))


REFUSALS = {("libcosim", "column + ECU, `mode` state_feedback (fmi2: an Enumeration)"),
            ("Ecos", "column + ECU, `mode` state_feedback (fmi2: an Enumeration)"),
            ("libcosim", "closed_loop_lqr"), ("Ecos", "closed_loop_lqr")}


def test_interop_page_verdicts_follow_the_measured_deviations(interop):
    _header_is_complete(interop, "interop_page.py")
    t = page_kit.tables(interop)
    comparisons = [h for h in t if t[h][0] == ["tool", "version", "scenario", "worst column deviation", "verdict"]]
    assert len(comparisons) == 3
    refused = set()
    for heading in comparisons:
        for tool, version, scenario, dev, verdict in t[heading][1:]:
            assert version == page_kit.version(
                {"libcosim": "libcosimpy", "Ecos": "ecospy", "fmpy": "fmpy", "cosim": "eps-cosim"}[tool])
            if verdict.startswith("refuses: "):
                assert dev == "", (tool, scenario)
                refused.add((tool, scenario))
                continue
            tolerances = [float(x) for x in re.findall(r"tolerance (\d[\d.e+-]*)", verdict)]
            assert tolerances and "differs" not in verdict, (tool, scenario, verdict)
            assert float(dev) <= max(tolerances), (tool, scenario)
    assert refused == REFUSALS
    trip = t["The SSP round trip of every shipped co-simulation scenario"][1:]
    assert [r[2] for r in trip] == interop_tools.shipped_cs(SCENARIOS)
    enums = {r[0]: r for r in t["Enumerations for importers without them: the fmi2-integer build"][1:]}
    assert enums["EpsEcu.mode"][1] == "Integer" and "2 = state_feedback" in enums["EpsEcu.mode"][2]


def test_committed_interop_page_lists_the_rows_of_a_fresh_run(interop):
    committed, fresh = page_kit.tables(_committed("interop.md")), page_kit.tables(interop)
    assert set(committed) == set(fresh)
    for heading, rows in fresh.items():   # the tool and, where there is one, the scenario of each row
        key = (lambda r: (r[0], r[2])) if rows[0][:3] == ["tool", "version", "scenario"] else (lambda r: r[0])
        assert [key(r) for r in committed[heading]] == [key(r) for r in rows], heading
