"""Third-party import: the native FMUs run in libcosim (OSP) and give the cosim master's numbers."""
import numpy as np
import pytest

import cosim

pytest.importorskip("libcosimpy")  # installed by .ci/run; skipped where it is absent

H = 1e-3
N = 2000


def _libcosim_column_and_tire(fmu_dir):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_step_size(step_size=int(H * 1e9))
    idx = {name: ex.add_local_slave(local_slave=CosimLocalSlave(
        fmu_path=str(fmu_dir / "native" / "fmi2" / f"{block}.fmu"), instance_name=name))
        for name, block in (("column", "SteeringColumn"), ("tire", "LuGreTire"))}
    vr = {name: {v.name.decode(): v.reference for v in ex.slave_variables(slave_index=i)} for name, i in idx.items()}
    for src, dst in (("column.delta", "tire.delta"), ("column.delta_dot", "tire.delta_dot"),
                     ("tire.tau_load", "column.tau_load")):
        (a, x), (b, y) = src.split("."), dst.split(".")
        ex.connect_real_variables(idx[a], vr[a][x], idx[b], vr[b][y])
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
        "run": {"stop": N * H, "step": H, "algorithm": "jacobi", "outputs": ["column.omega_sw"]},
    }
    ours = cosim.run(scenario)
    assert ours.ok, ours.error
    theirs = _libcosim_column_and_tire(fmu_dir)
    # libcosim steps all slaves, then passes the values on: the coupling of our Jacobi
    np.testing.assert_allclose(theirs, ours.values("column.omega_sw")[1:], rtol=0,
                               atol=1e-9 * np.abs(theirs).max())
    assert np.abs(theirs).max() > 1.0, "the released wheel moves"
