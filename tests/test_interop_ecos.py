"""Third-party import: the native column and ECU (mode state_feedback) run in Ecos (ecospy) and give the cosim
master's numbers. Ecos supports no FMI 2 Enumerations: the mode is set through the fmi2-integer build."""
import numpy as np
import pytest

from test_interop_libcosim import ECU_LINKS, H, N, STATE_FEEDBACK, assert_state_feedback_matches_the_cosim_master

ecospy = pytest.importorskip("ecospy")  # installed by .ci/run (the interop extra; it needs libtbb.so.12)


def test_ecu_in_state_feedback_in_ecos_matches_the_cosim_master(fmu_dir):
    from ecospy import EcosSimulation, EcosSimulationStructure
    structure = EcosSimulationStructure()
    for name, block in (("column", "SteeringColumn"), ("ecu", "EpsEcu")):
        structure.add_model(name, fmu_dir / "native" / "fmi2-integer" / f"{block}.fmu")
    for src, dst in ECU_LINKS:
        structure.make_real_connection(src.replace(".", "::"), dst.replace(".", "::"))
    structure.add_parameter_set("initial", {"column::theta_sw_0": 0.5, "ecu::mode": STATE_FEEDBACK})
    sim = EcosSimulation(structure=structure, step_size=H)
    sim.init(parameter_set="initial")
    assert sim.get_integer("ecu::mode") == STATE_FEEDBACK
    theirs = []
    for _ in range(N):
        sim.step()
        theirs.append([sim.get_real("column::omega_sw"), sim.get_real("ecu::tau_motor")])
    sim.terminate()
    assert_state_feedback_matches_the_cosim_master(np.array(theirs))
