"""Mutation tests: every deliberately wrong FMU of every block fails `certify` (tests/mutation.py builds them),
and docs/mutation.md is the kill table of exactly these mutants."""
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
import mutation  # noqa: E402


@pytest.fixture(scope="module")
def table(fmu_dir):
    return mutation.kill_table(fmu_dir)


def test_every_mutant_fails_certify(table):
    assert len(table) == sum(len(m) for m in mutation.MUTANTS.values()) == 18
    survivors = [(block, name) for block, name, _, killed, _ in table if not killed]
    assert not survivors, survivors


def test_each_fault_is_caught_where_it_shows(table):
    how = {(block, name): text for block, name, _, _, text in table}
    for block in mutation.MUTANTS:   # a forbidden feedthrough never reaches a run
        assert how[(block, "forbidden_feedthrough")].startswith("refused before any case runs")
    # a 5 % gain on the LQR still damps: only the equivalence cases see it, not the acceptance requirements
    assert how[("EpsEcu", "gain_5pct")].startswith("5 of 10 cases fail (equivalence):")
    # the torsion gain's sign flipped turns the assist around: the requirements see it too
    assert "(acceptance, equivalence)" in how[("EpsEcu", "sign_flipped")] and "dc_gain" in how[("EpsEcu", "sign_flipped")]


def test_the_kill_table_in_docs_is_current(table):
    def cells(text):   # the counts and names, not the prose around them
        return [re.sub(r"\s+", " ", line) for line in text.splitlines() if line.startswith("|")]
    assert cells(mutation.format_table(table)) == cells((ROOT / "docs" / "mutation.md").read_text())
