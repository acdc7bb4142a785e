"""Third-party import: the native FMUs run in libcosim (OSP) and give the cosim master's numbers.

libcosim supports no FMI 2 Enumerations: the ECU's mode is set through the fmi2-integer build (Enumerations
declared as Integers, same binary)."""
import numpy as np
import pytest

import cosim

pytest.importorskip("libcosimpy")  # installed by .ci/run; skipped where it is absent

from interop_tools import (ECU_LINKS, H, N, STATE_FEEDBACK, column_and_ecu_scenario,  # noqa: E402,F401
                           column_and_tire_scenario, libcosim_column_and_ecu, libcosim_column_and_tire)


def test_native_column_and_tire_in_libcosim_match_the_cosim_master(fmu_dir):
    """Wheel released at 0.5 rad against the tire at 2 m/s, 2 s at 1 ms, in both masters."""
    scenario = column_and_tire_scenario()
    ours = cosim.run(scenario)
    assert ours.ok, ours.error
    theirs = libcosim_column_and_tire(fmu_dir)
    # libcosim steps all slaves, then passes the values on: the coupling of our Jacobi
    np.testing.assert_allclose(theirs, ours.values("column.omega_sw")[1:], rtol=0,
                               atol=1e-9 * np.abs(theirs).max())
    assert np.abs(theirs).max() > 1.0, "the released wheel moves"


def test_ecu_in_state_feedback_in_libcosim_matches_the_cosim_master(fmu_dir):
    theirs, mode = libcosim_column_and_ecu(fmu_dir)   # the integer build shows the mode to libcosim
    assert mode == STATE_FEEDBACK
    assert_state_feedback_matches_the_cosim_master(theirs)


def assert_state_feedback_matches_the_cosim_master(theirs):
    """theirs: [omega_sw, tau_motor] after each of N steps in another master, mode state_feedback."""
    ours = cosim.run(column_and_ecu_scenario())
    assert ours.ok, ours.error
    for j, name in enumerate(("column.omega_sw", "ecu.tau_motor")):
        np.testing.assert_allclose(theirs[:, j], ours.values(name)[1:], rtol=0, atol=1e-9 * np.abs(theirs[:, j]).max())
    assert np.abs(theirs[:, 1]).max() > 0.1, "the state feedback acts"
    default = column_and_ecu_scenario()
    del default["components"]["ecu"]["parameters"]
    other = cosim.run(default).values("ecu.tau_motor")[1:]   # the default mode (it diverges here)
    n = min(len(other), N)
    assert np.abs(other[:n] - theirs[:n, 1]).max() > 1e-3 * np.abs(theirs[:, 1]).max(), "the mode was set"
