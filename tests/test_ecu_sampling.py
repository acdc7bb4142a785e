"""The ECU's start-of-step form (sampling = start_of_step, models/ecu.py step_sampled): the form any master that
reads a co-simulation step the FMI way gets by default. Its FMUs (native FMI 2 and 3, pythonfmu) against
models/ in a Jacobi loop with the column, every mode; the FMUs' default; the master's choice of the form."""
import numpy as np
import pytest
from fmpy import read_model_description

import cosim
from models import control, ecu, profiles
from models.column import ColumnParams, ColumnStepper

H = 1e-3
MODES = ecu.MODE_NAMES
# the decoupled observer's gains reach 5.8e6: its matrix exponentials in C and scipy differ by more round-off
# (as in tests/test_native_agreement.py); measured 5e-7 of tau_load_hat's peak here
RTOL = {"decoupled_observer": 1e-6}


def jacobi_loop_from_models(mode, steps, release=0.6):
    """Column + ECU under Jacobi from models/: both read the other's outputs at t_n; tau_motor per sample."""
    p = ColumnParams()
    stepper = ecu.EcuStepper(p, control.design_ecu(p), sampling="start_of_step")
    m = ecu.mode_by_name(mode)
    column = ColumnStepper(p)
    t = np.arange(steps + 1) * H
    driver = profiles.driver_torque(t, 1.0, release)

    def read(s):
        y = column.outputs(s, 0.0)
        return np.array([y["omega_s"], y["tau_torsion"]]), np.array([y["omega_sw"], y["omega_s"], y["torsion"]])
    s = np.zeros(4)
    z = stepper.initial(m, *read(s), (driver[0], 0.0))
    rows = [stepper.outputs(m, z, (driver[0], 0.0))]
    for n in range(steps):
        u = rows[-1]["tau_motor"]
        sensors, measured = read(s)               # the ECU's inputs: the column's outputs at t_n
        z = stepper.step(m, z, sensors, measured, (driver[n], 0.0), H)
        s = column.step(s, driver[n], 0.0, u, H)
        rows.append(stepper.outputs(m, z, (driver[n], 0.0)))
    return {k: np.array([r[k] for r in rows]) for k in rows[0]}


def jacobi_loop_in_master(mode, steps, backend, fmi_version=2, release=0.6):
    components = {"column": {"block": "SteeringColumn"},
                  "ecu": {"block": "EpsEcu", "backend": backend, "parameters": {"mode": mode}}}
    if backend == "native":
        components["ecu"]["fmi_version"] = fmi_version
    data = {"components": components,
            "connections": [{"from": f"column.{y}", "to": f"ecu.{u}"} for u, y in (
                ("omega_s_meas", "omega_s"), ("tau_torsion_meas", "tau_torsion"), ("omega_sw_meas", "omega_sw"),
                ("torsion_meas", "torsion"))] + [{"from": "ecu.tau_motor", "to": "column.tau_motor"}],
            "inputs": [{"to": "column.tau_driver", "type": "driver_profile", "amplitude": 1.0, "t_release": release},
                       {"to": "ecu.tau_driver_known", "type": "driver_profile", "amplitude": 1.0,
                        "t_release": release}],
            "run": {"stop": steps * H, "step": H, "algorithm": "jacobi",
                    "outputs": [f"ecu.{y}" for y in ("tau_motor", "omega_sw_hat", "omega_s_hat", "torsion_hat",
                                                     "tau_driver_hat", "tau_load_hat")]}}
    plan = cosim.validate(cosim.from_dict(data))
    assert plan.components["ecu"].parameters["sampling"] == 1   # the master chose start_of_step under Jacobi
    result = cosim.run(cosim.from_dict(data))
    assert result.ok, result.error
    return result


@pytest.mark.parametrize("build", [("native", 2), ("native", 3), ("python", 2)], ids=["fmi2", "fmi3", "python"])
@pytest.mark.parametrize("mode", MODES)
def test_the_start_of_step_form_agrees_with_models_under_jacobi(fmu_dir, mode, build):
    """Every output, every sample of 1 s with the release at 0.6 s: within 1e-9 of its peak plus 1e-11 (native:
    the C twin of models/ecu.py; pythonfmu: models/ itself), 1e-6 for the decoupled observer."""
    steps = 1000
    ref = jacobi_loop_from_models(mode, steps)
    result = jacobi_loop_in_master(mode, steps, *build)
    rtol = RTOL.get(mode, 1e-9)
    for name, values in ref.items():
        got = result.values(f"ecu.{name}")
        scale = max(np.max(np.abs(values)), 1e-12)
        assert np.max(np.abs(got - values)) <= rtol * scale + 1e-11, (name, np.max(np.abs(got - values)), scale)
    if mode != "off":
        assert np.max(np.abs(ref["tau_motor"])) > 0.01   # N.m: the loop is exercised


def test_third_party_tools_get_the_start_of_step_form(fmu_dir):
    for path in (fmu_dir / "native" / "fmi2" / "EpsEcu.fmu", fmu_dir / "native" / "fmi3" / "EpsEcu.fmu",
                 fmu_dir / "python" / "EpsEcu.fmu"):
        md = read_model_description(str(path))
        var = next(v for v in md.modelVariables if v.name == "sampling")
        items = [item.name for item in var.declaredType.items]
        assert items == list(ecu.SAMPLING) and int(var.start) == 1, (path, items, var.start)


def test_the_master_picks_the_form_from_the_exchange(fmu_dir):
    """Gauss-Seidel with the column first: end_of_step (the shipped results stay as they were); Jacobi:
    start_of_step; a value the scenario gives wins."""
    base = cosim.load_scenario(cosim_scenario("closed_loop_observer"))
    assert cosim.validate(base).components["ecu"].parameters["sampling"] == 2
    jacobi = cosim.load_scenario(cosim_scenario("closed_loop_observer"), ["run.algorithm=jacobi"])
    assert cosim.validate(jacobi).components["ecu"].parameters["sampling"] == 1
    given = cosim.load_scenario(cosim_scenario("closed_loop_observer"),
                                ["components.ecu.parameters.sampling=start_of_step"])
    assert cosim.validate(given).components["ecu"].parameters["sampling"] == 1


def cosim_scenario(name):
    from pathlib import Path
    return Path(__file__).resolve().parents[1] / "cosim" / "scenarios" / f"{name}.yaml"
