"""The paper scenarios, run by the master, against their committed golden results."""
import pytest

from tests import golden


@pytest.mark.parametrize("backend", ["native", "python"])
@pytest.mark.parametrize("name", golden.NAMES)
def test_scenario_matches_golden(fmu_dir, name, backend):
    columns, rows = golden.run_decimated(name, backend=backend)
    dev = golden.deviation(name, columns, rows)
    bad = {c: d for c, d in dev.items() if d > 1}
    assert not bad, f"{name}: outside tolerance (x tolerance): {bad}; regenerate only on purpose " \
                    "with `python tests/golden.py --write`"
