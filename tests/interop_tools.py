"""Running our FMUs and exported SSP archives in libcosim (libcosimpy), Ecos (ecospy) and fmpy.ssp, shared by the
interop tests and tests/interop_page.py. Each function imports its tool when called, so this module imports
without them; `deviation` is the measure every comparison uses."""
import zipfile
from pathlib import Path

import numpy as np

import cosim

H = 1e-3          # the native-FMU comparisons: 2 s at 1 ms
N = 2000

ECU_LINKS = (("column.omega_s", "ecu.omega_s_meas"), ("column.tau_torsion", "ecu.tau_torsion_meas"),
             ("column.omega_sw", "ecu.omega_sw_meas"), ("column.torsion", "ecu.torsion_meas"),
             ("ecu.tau_motor", "column.tau_motor"))
TIRE_LINKS = (("column.delta", "tire.delta"), ("column.delta_dot", "tire.delta_dot"),
              ("tire.tau_load", "column.tau_load"))
STATE_FEEDBACK = 2   # the item value of `state_feedback` in the ECU's mode enumeration

SSP_STEP = {"torque_estimation": 0.0005, "closed_loop_lqr": 0.001}   # Jacobi at 1 ms diverges in the first
SSP_STOP = 4.0


def deviation(ours, theirs):
    """Largest |theirs - ours| as a fraction of the largest |ours| (of one column)."""
    ours, theirs = np.asarray(ours, dtype=float), np.asarray(theirs, dtype=float)
    scale = np.abs(ours).max()
    return float(np.abs(theirs - ours).max() / scale) if scale > 0 else float(np.abs(theirs - ours).max())


def shipped_cs(folder):
    """Names of the shipped co-simulation scenarios in `folder` (not a report or accuracy spec, no Model Exchange
    component), sorted."""
    import yaml

    def cs(path):
        data = yaml.safe_load(path.read_text())
        return "components" in data and not any(c.get("interface") == "model_exchange"
                                                for c in data["components"].values())
    return sorted(p.stem for p in Path(folder).glob("*.yaml") if cs(p))


def ssp_overrides(name):
    """The overrides of the SSP comparisons: Jacobi, the step of SSP_STEP, 4 s with the release at 2 s, held inputs
    (the other masters hold them)."""
    h = SSP_STEP[name]
    return {"run.algorithm": "jacobi", "run.stop": SSP_STOP, "run.step": h, "run.output_interval": h,
            "inputs[0].t_release": SSP_STOP / 2, "run.input_derivatives": 0}


# --- the native FMUs, assembled in each tool ------------------------------------------------------------------

def column_and_tire_scenario():
    """The wheel released at 0.5 rad against the tire at 2 m/s, 2 s at 1 ms, Jacobi (as libcosim and Ecos)."""
    return {
        "components": {"column": {"block": "SteeringColumn", "parameters": {"theta_sw_0": 0.5}},
                       "tire": {"block": "LuGreTire"}},
        "connections": [{"from": a, "to": b} for a, b in TIRE_LINKS],
        "inputs": [{"to": "column.tau_driver", "type": "constant", "value": 0.0},
                   {"to": "tire.v", "type": "constant", "value": 2.0}],
        "run": {"stop": N * H, "step": H, "algorithm": "jacobi", "outputs": ["column.omega_sw"],
                "input_derivatives": 0},  # libcosim holds the inputs
    }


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


def libcosim_execution(fmu_dir, build, blocks, links):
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


def _libcosim_steps(ex, idx, vr, columns):
    from libcosimpy.CosimObserver import CosimObserver
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    where = [(idx[c.split(".")[0]], vr[c.split(".")[0]][c.split(".")[1]]) for c in columns]
    rows = []
    for _ in range(N):
        ex.step()
        rows.append([obs.last_real_values(i, [r])[0] for i, r in where])
    return np.array(rows), obs


def libcosim_column_and_tire(fmu_dir):
    """column.omega_sw after each of N steps of column_and_tire_scenario in libcosim."""
    ex, idx, vr = libcosim_execution(fmu_dir, "fmi2", (("column", "SteeringColumn"), ("tire", "LuGreTire")),
                                     TIRE_LINKS)
    ex.real_initial_value(idx["column"], vr["column"]["theta_sw_0"], 0.5)
    ex.real_initial_value(idx["tire"], vr["tire"]["v"], 2.0)
    return _libcosim_steps(ex, idx, vr, ["column.omega_sw"])[0][:, 0]


def libcosim_column_and_ecu(fmu_dir, build="fmi2-integer"):
    """[omega_sw, tau_motor] after each of N steps of column_and_ecu_scenario in libcosim, and the ECU's mode
    read back. The mode is set as an Integer: with the fmi2 build libcosim lists no `mode` (KeyError)."""
    ex, idx, vr = libcosim_execution(fmu_dir, build, (("column", "SteeringColumn"), ("ecu", "EpsEcu")), ECU_LINKS)
    if "mode" not in vr["ecu"]:
        raise KeyError(f"libcosim lists no variable 'mode' of the {build} EpsEcu.fmu (its variables: "
                       f"{len(vr['ecu'])}, no Enumeration among them)")
    ex.real_initial_value(idx["column"], vr["column"]["theta_sw_0"], 0.5)
    if not ex.integer_initial_value(idx["ecu"], vr["ecu"]["mode"], STATE_FEEDBACK):
        raise RuntimeError("libcosim refused ecu.mode = 2")
    rows, obs = _libcosim_steps(ex, idx, vr, ["column.omega_sw", "ecu.tau_motor"])
    return rows, obs.last_integer_values(idx["ecu"], [vr["ecu"]["mode"]])[0]


def libcosim_ssp(path, step, steps, columns):
    """The values of `columns` (component.variable) after each of `steps` steps of the SSP archive in libcosim."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(ssp_path=str(path), step_size=int(round(step * 1e9)))
    index = {s.name.decode(): s.index for s in ex.slave_infos()}
    refs = {n: {v.name.decode(): v.reference for v in ex.slave_variables(slave_index=i)} for n, i in index.items()}
    observer = CosimObserver.create_last_value()
    ex.add_observer(observer=observer)
    where = [(index[c.split(".")[0]], refs[c.split(".")[0]][c.split(".")[1]]) for c in columns]
    rows = []
    for _ in range(steps):
        ex.step()
        rows.append([observer.last_real_values(i, [r])[0] for i, r in where])
    return np.array(rows)


def libcosim_ssp_load_code(path):
    """Python code that loads the archive in libcosim and prints 'loaded': run it in a child process, since
    libcosim's SSP parser aborts the process on what it cannot read."""
    return ("from libcosimpy.CosimExecution import CosimExecution\n"
            f"CosimExecution.from_ssp_file(ssp_path={str(path)!r}, step_size=1000000)\nprint('loaded')\n")


def ecos_simulation():
    """ecospy's EcosSimulation; ImportError (or OSError: libtbb missing) when Ecos is not installed."""
    from ecospy import EcosSimulation
    return EcosSimulation


def ecos_native(fmu_dir, build, blocks, links, parameters, columns):
    """The values of `columns` after each of N steps at H in Ecos of the native FMUs of `build`, blocks ((instance,
    block), ...), links, and the initial `parameters` {instance.variable: value} (an int is set as an Integer)."""
    from ecospy import EcosSimulation, EcosSimulationStructure
    structure = EcosSimulationStructure()
    for name, block in blocks:
        structure.add_model(name, fmu_dir / "native" / build / f"{block}.fmu")
    for src, dst in links:
        structure.make_real_connection(src.replace(".", "::"), dst.replace(".", "::"))
    structure.add_parameter_set("initial", {k.replace(".", "::"): v for k, v in parameters.items()})
    sim = EcosSimulation(structure=structure, step_size=H)
    sim.init(parameter_set="initial")
    integers = {k: sim.get_integer(k.replace(".", "::")) for k, v in parameters.items() if isinstance(v, int)}
    rows = []
    for _ in range(N):
        sim.step()
        rows.append([sim.get_real(c.replace(".", "::")) for c in columns])
    sim.terminate()
    return np.array(rows), integers


def ecos_ssp(path, step, steps, columns, parameter_set):
    """The values of `columns` after each of `steps` steps of the SSP archive in Ecos, with the named parameter
    set (Ecos applies one only when init() names it)."""
    EcosSimulation = ecos_simulation()
    sim = EcosSimulation(ssp_path=str(path), step_size=step)
    sim.init(parameter_set=parameter_set)
    rows = []
    for _ in range(steps):
        sim.step(1)
        rows.append([sim.get_real(c.replace(".", "::", 1)) for c in columns])
    return np.array(rows)


def fmpy_parameter_set(path):
    """fmpy.ssp applies no ParameterBindings and sets Enumerations with int(value): gather the .ssv files into
    one set with 'component.' names and item names replaced by their values."""
    from fmpy.ssp.ssd import ParameterSet, read_ssv
    from cosim.apps.ssp_import import load_ssp
    merged = ParameterSet(name="all")
    components = load_ssp(path).data["components"]
    for arcname in zipfile.ZipFile(path).namelist():
        if arcname.endswith(".ssv"):
            component = Path(arcname).stem
            fmu = cosim.fmu.read_fmu(components[component]["fmu"])
            for p in read_ssv(str(path), arcname).parameters:
                if p.type == "Enumeration":
                    p.value = str(fmu.enumeration_items(p.name)[p.value])
                p.name = f"{component}.{p.name}"
                merged.parameters.append(p)
    return merged


def fmpy_ssp(path, step, columns):
    """The values of `columns` after each step of the SSP archive in fmpy.ssp, up to SSP_STOP."""
    from fmpy.ssp.simulation import simulate_ssp
    res = simulate_ssp(str(path), stop_time=SSP_STOP - step / 2, step_size=step, parameter_set=fmpy_parameter_set(path))
    return np.column_stack([res[c] for c in columns])
