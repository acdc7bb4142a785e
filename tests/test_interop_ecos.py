"""Third-party import: the native column and ECU (mode state_feedback) run in Ecos (ecospy) and give the cosim
master's numbers. Ecos supports no FMI 2 Enumerations: the mode is set through the fmi2-integer build."""
import pytest

from interop_tools import ECU_LINKS, STATE_FEEDBACK, ecos_native
from test_interop_libcosim import assert_state_feedback_matches_the_cosim_master

ecospy = pytest.importorskip("ecospy")  # installed by .ci/run (the interop extra; it needs libtbb.so.12)


def test_ecu_in_state_feedback_in_ecos_matches_the_cosim_master(fmu_dir):
    theirs, integers = ecos_native(fmu_dir, "fmi2-integer", (("column", "SteeringColumn"), ("ecu", "EpsEcu")),
                                   ECU_LINKS, {"column.theta_sw_0": 0.5, "ecu.mode": STATE_FEEDBACK},
                                   ["column.omega_sw", "ecu.tau_motor"])
    assert integers == {"ecu.mode": STATE_FEEDBACK}
    assert_state_feedback_matches_the_cosim_master(theirs)
