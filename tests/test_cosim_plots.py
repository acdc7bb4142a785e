"""Run plots take their axis units from the model descriptions; one PNG per component (or per 8 panels);
results.csv reads back bit for bit."""
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim.results import CSV_CHUNK, Result, axis_label, write_csv

ROOT = Path(__file__).resolve().parents[1]


def test_recorded_units_come_from_the_model_description(tmp_path):
    r = cosim.run("cosim/scenarios/open_loop_release.yaml", overrides={"run.stop": 0.1})
    assert r.ok, r.error
    assert r.units["column.omega_sw"] == "rad/s"
    assert r.units["column.tau_driver"] == "N.m"     # a recorded input: the input's unit
    assert r.units["column.alpha_sw"] == "rad/s2"
    cosim.write_results(r, tmp_path)
    assert (tmp_path / "column.png").is_file()


def test_axis_label():
    assert axis_label("omega_sw", "rad/s") == "omega_sw [rad/s]"
    assert axis_label("mode", "1") == "mode [-]"
    assert axis_label("y", None) == "y [unit not declared]"


def test_plot_files_and_sizes_without_pyplot(tmp_path):
    # run in a fresh interpreter: pyplot (global figure state) must not be imported by the plots
    code = textwrap.dedent(f"""
        import sys
        import numpy as np
        from PIL import Image
        from cosim.results import MAX_PANELS, Result, plot
        t = np.linspace(0.0, 1.0, 9001)
        columns = [f"a.v{{i}}" for i in range(MAX_PANELS + 1)] + ["b.w"]
        result = Result(columns, t, np.column_stack([np.sin(t * k) for k in range(len(columns))]))
        paths = plot(result, {str(tmp_path)!r}, units={{"b.w": "rad/s"}})
        print([p.name for p in paths], [Image.open(p).size for p in paths], "matplotlib.pyplot" in sys.modules)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True).stdout
    # 90 dpi, 8 in wide, 1.6 in per panel + 0.8 in: 8 panels, then 1, then 1
    assert out.strip() == "['a.png', 'a_2.png', 'b.png'] [(720, 1224), (720, 216), (720, 216)] False"


@pytest.mark.parametrize("rows, cols", [(0, 3), (1, 1), (CSV_CHUNK + 1, 2), (2 * CSV_CHUNK + 5, 4)])
def test_results_csv_reads_back_bit_for_bit(tmp_path, rows, cols):
    rng = np.random.default_rng(rows)
    data = rng.normal(size=(rows, cols)) * 10.0 ** rng.integers(-300, 300, size=(rows, cols))
    if rows > 3:
        data[1:4, 0] = [np.nan, -np.inf, -0.0]
        data[0, -1] = 5e-324   # the smallest subnormal
    t = np.arange(rows) * 1e-3
    columns = [f"c.v{i}" for i in range(cols - 1)] + ["c.\u03b8_sw"]   # FMU variable names may be any Unicode
    write_csv(Result(columns, t, data), tmp_path / "r.csv")
    lines = (tmp_path / "r.csv").read_text(encoding="utf-8").splitlines()
    assert lines[0] == ",".join(["time"] + columns)
    back = np.array([[float(x) for x in line.split(",")] for line in lines[1:]]).reshape(rows, cols + 1)
    table = np.column_stack([t, data])
    assert np.array_equal(back.view(np.uint64), table.view(np.uint64))   # the same bits, nan and -0.0 included
