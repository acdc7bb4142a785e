"""docs/report/report.md, the page the README links for the paper's claims, is what `cosim report` writes today:
a quick report (runs, claims, figures) gives every claim of the committed page the same verdict (claims the
quick report skips, the reference comparisons, excepted). Numbers are not compared: they carry platform digits."""
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "report" / "report.md"


def claim_verdicts(path):
    """{claim: verdict} of a report's claims table."""
    table = Path(path).read_text().split("## Claims", 1)[1].split("\n## ", 1)[0]
    rows = [line.strip().strip("|").split("|") for line in table.splitlines() if line.startswith("| ")]
    return {cells[0].strip(): cells[2].strip() for cells in rows[1:]}   # rows[0] is the header


def test_the_committed_report_has_todays_verdicts(tmp_path):
    done = subprocess.run([sys.executable, "-m", "cosim", "report", "--quick", "--out", str(tmp_path)], cwd=ROOT,
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    committed, today = claim_verdicts(PAGE), claim_verdicts(tmp_path / "report.md")
    assert len(committed) >= 30 and set(committed) == set(today)
    changed = {claim: (committed[claim], today[claim]) for claim in committed
               if today[claim] != "skipped" and today[claim] != committed[claim]}
    assert not changed, f"regenerate with `cosim report --out docs/report`: {changed}"
    assert "skipped" not in committed.values()     # the committed page is a full report
    for figure in ("fig3_frequency_response.png", "fig4_release.png", "fig6_tire_speed.png",
                   "fig7_torque_estimation.png"):
        assert (PAGE.parent / figure).stat().st_size > 10_000, figure
