"""Every shipped scenario, run by the master on both stepping loops, against its committed golden results."""
import pytest

from tests import golden

# run.kernel as shipped (true: the compiled kernel wherever it takes the plan; today step control and iterated
# loops step in Python either way), and the Python loop forced
LOOPS = {"kernel": None, "python_loop": {"run.kernel": False}}
# The pythonfmu FMUs, a second implementation of the blocks, 10 to 50 times slower than the native ones: run
# in the kernel on the scenarios that together take every block and ECU mode (column alone; state_feedback,
# also under the 60 s chirp; observer_known_inputs; assist_preserving; extended_observer with the tire; the tire
# at seven speeds). Left out as redundant: the Python loop (the loop axis is the native runs'), tire_speed (one
# of tire_speed_sweep's tires), torque_estimation_ecu_2ms (torque_estimation's blocks, multi-rate stepping),
# closed_loop_lqr_step_control (30-40 s) and driver_arm_loop (20 s), master features the native runs cover.
# They have no Model Exchange interface (column_me, torque_estimation_me).
PYTHON_BACKEND = ("open_loop_release", "closed_loop_lqr", "frequency_response", "closed_loop_observer", "dc_gain",
                  "torque_estimation", "tire_speed_sweep")
CASES = [(name, loop, "native") for name in golden.NAMES for loop in LOOPS] + \
        [(name, "kernel", "python") for name in PYTHON_BACKEND]


@pytest.mark.parametrize("name,loop,backend", CASES)
def test_scenario_matches_golden(fmu_dir, name, loop, backend):
    assert golden.path(name).exists(), f"shipped scenario {name} has no golden file {golden.path(name).name}: " \
                                       f"write it with `python tests/golden.py --write {name}`"
    columns, rows = golden.run_decimated(name, overrides=LOOPS[loop], backend=backend)
    dev = golden.deviation(name, columns, rows)
    bad = {c: d for c, d in dev.items() if d > 1}
    assert not bad, f"{name}: outside tolerance (x tolerance): {bad}; regenerate only on purpose " \
                    f"with `python tests/golden.py --write {name}`"


def test_every_golden_file_is_a_shipped_scenario():
    stale = sorted(p.name for p in golden.GOLDEN.glob("*.csv") if p.stem not in golden.NAMES)
    assert not stale, f"golden files without a shipped scenario (delete them): {stale}"


def test_python_backend_scenarios_are_shipped():
    assert set(PYTHON_BACKEND) <= set(golden.NAMES), set(PYTHON_BACKEND) - set(golden.NAMES)
