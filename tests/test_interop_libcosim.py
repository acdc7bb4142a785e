"""Third-party import: the native FMUs run in libcosim (OSP) and give the cosim master's numbers.

libcosim supports no FMI 2 Enumerations: the ECU's mode is set through the fmi2-integer build (Enumerations
declared as Integers, same binary)."""
import numpy as np
import pytest

import cosim

pytest.importorskip("libcosimpy")  # installed by .ci/run; skipped where it is absent

H = 1e-3
N = 2000


def _libcosim_execution(fmu_dir, build, blocks, links):
    """A libcosim execution at step H of the FMUs build/fmus/native/<build>/<block>.fmu, blocks ((instance,
    block), ...), with links ((source, destination), ...) as instance.variable; (execution, slave indices,
    {instance: {variable: value reference}})."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimSlave import CosimLocalSlave
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_step_size(step_size=int(H * 1e9))
    idx = {name: ex.add_local_slave(local_slave=CosimLocalSlave(
        fmu_path=str(fmu_dir / "native" / build / f"{block}.fmu"), instance_name=name))
        for name, block in blocks}
    vr = {name: {v.name.decode(): v.reference for v in ex.slave_variables(slave_index=i)} for name, i in idx.items()}
    for src, dst in links:
        (a, x), (b, y) = src.split("."), dst.split(".")
        ex.connect_real_variables(idx[a], vr[a][x], idx[b], vr[b][y])
    return ex, idx, vr


def _libcosim_column_and_tire(fmu_dir):
    from libcosimpy.CosimObserver import CosimObserver
    ex, idx, vr = _libcosim_execution(fmu_dir, "fmi2", (("column", "SteeringColumn"), ("tire", "LuGreTire")),
                                      (("column.delta", "tire.delta"), ("column.delta_dot", "tire.delta_dot"),
                                       ("tire.tau_load", "column.tau_load")))
    ex.real_initial_value(idx["column"], vr["column"]["theta_sw_0"], 0.5)
    ex.real_initial_value(idx["tire"], vr["tire"]["v"], 2.0)
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    omega = []
    for _ in range(N):
        ex.step()
        omega.append(obs.last_real_values(idx["column"], [vr["column"]["omega_sw"]])[0])
    return np.array(omega)


def test_native_column_and_tire_in_libcosim_match_the_cosim_master(fmu_dir):
    """Wheel released at 0.5 rad against the tire at 2 m/s, 2 s at 1 ms, in both masters."""
    scenario = {
        "components": {"column": {"block": "SteeringColumn", "parameters": {"theta_sw_0": 0.5}},
                       "tire": {"block": "LuGreTire"}},
        "connections": [{"from": "column.delta", "to": "tire.delta"},
                        {"from": "column.delta_dot", "to": "tire.delta_dot"},
                        {"from": "tire.tau_load", "to": "column.tau_load"}],
        "inputs": [{"to": "column.tau_driver", "type": "constant", "value": 0.0},
                   {"to": "tire.v", "type": "constant", "value": 2.0}],
        "run": {"stop": N * H, "step": H, "algorithm": "jacobi", "outputs": ["column.omega_sw"],
                "input_derivatives": 0},  # libcosim holds the inputs
    }
    ours = cosim.run(scenario)
    assert ours.ok, ours.error
    theirs = _libcosim_column_and_tire(fmu_dir)
    # libcosim steps all slaves, then passes the values on: the coupling of our Jacobi
    np.testing.assert_allclose(theirs, ours.values("column.omega_sw")[1:], rtol=0,
                               atol=1e-9 * np.abs(theirs).max())
    assert np.abs(theirs).max() > 1.0, "the released wheel moves"


ECU_LINKS = (("column.omega_s", "ecu.omega_s_meas"), ("column.tau_torsion", "ecu.tau_torsion_meas"),
             ("column.omega_sw", "ecu.omega_sw_meas"), ("column.torsion", "ecu.torsion_meas"),
             ("ecu.tau_motor", "column.tau_motor"))
STATE_FEEDBACK = 2   # the item value of `state_feedback` in the ECU's mode enumeration


def column_and_ecu_scenario():
    """The wheel released at 0.5 rad with the ECU in state_feedback, 2 s at 1 ms, Jacobi (as libcosim and Ecos)."""
    return {
        "components": {"column": {"block": "SteeringColumn", "parameters": {"theta_sw_0": 0.5}},
                       "ecu": {"block": "EpsEcu", "parameters": {"mode": "state_feedback"}}},
        "connections": [{"from": a, "to": b} for a, b in ECU_LINKS],
        "inputs": [{"to": "column.tau_driver", "type": "constant", "value": 0.0}],
        "run": {"stop": N * H, "step": H, "algorithm": "jacobi", "outputs": ["column.omega_sw", "ecu.tau_motor"],
                "input_derivatives": 0},  # libcosim holds the inputs
    }


def test_ecu_in_state_feedback_in_libcosim_matches_the_cosim_master(fmu_dir):
    from libcosimpy.CosimObserver import CosimObserver
    ex, idx, vr = _libcosim_execution(fmu_dir, "fmi2-integer", (("column", "SteeringColumn"), ("ecu", "EpsEcu")),
                                      ECU_LINKS)
    assert "mode" in vr["ecu"], "the integer build shows the mode to libcosim"
    ex.real_initial_value(idx["column"], vr["column"]["theta_sw_0"], 0.5)
    assert ex.integer_initial_value(idx["ecu"], vr["ecu"]["mode"], STATE_FEEDBACK)
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    theirs = []
    for _ in range(N):
        ex.step()
        theirs.append([obs.last_real_values(idx["column"], [vr["column"]["omega_sw"]])[0],
                       obs.last_real_values(idx["ecu"], [vr["ecu"]["tau_motor"]])[0]])
    assert obs.last_integer_values(idx["ecu"], [vr["ecu"]["mode"]])[0] == STATE_FEEDBACK
    assert_state_feedback_matches_the_cosim_master(np.array(theirs))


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
