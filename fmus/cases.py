"""The contracts' certification cases, computed from ``models/`` (``python -m fmus.make_cases`` writes them).

Each block's descriptor (fmus.blocks) names its generator here: column_cases, tire_cases, ecu_cases.
Every case is fmus/contracts/cases/<Block>/<case>.yaml: a scenario whose component `dut` is the FMU under
test (``cosim certify`` fills it in), with what kind of case it is (cosim/apps/certify.py reads the format):

- equivalence: does the FMU implement this block (for EpsEcu: one of the paper's designs, named by `design`)?
  <case>_ref.csv holds the outputs models/ computes, following the co-simulation protocol the master uses:
  inputs sampled at t_n and held over [t_n, t_n + h]; outputs read after each step with the step's inputs still
  applied; Gauss-Seidel in the order the master takes (column, ECU, tire). The column and the tire run alone on
  inputs from <case>_in.csv (both stable: the replay stays bounded); the ECU runs in closed loop with the
  reference column (and tire where the design uses the load torque), so its inputs are what a plant feeds it
  and its observers stay bounded. Numbers are written exactly (shortest repr that reads back bit for bit).
- acceptance (EpsEcu): the closed loop with the reference plant and the metrics that the contract's profile
  requirements bound; no reference file.
"""
import math

import numpy as np
import yaml

from fmus.contracts_io import load_contract
from models import control, ecu, profiles
from models.column import ColumnParams, ColumnStepper, state_space
from models.tire import TireModel, TireParams

STEP = 0.001             # s, every case's communication step (the contracts' `step`)
INPUT_INTERVAL = 0.005   # s between rows of <case>_in.csv (linearly interpolated)
OUTPUT_INTERVAL = 0.005  # s between rows of <case>_ref.csv
TOLERANCE = {"relative": 1e-6, "absolute": 1e-9, "window": 0.05}   # per sample; see cosim/apps/certify.py
PHYSICAL_BOUND = 1e3     # no reference value may exceed this (SI): a case that runs away is a broken case
SPEED = 10.0 / 3.6       # m/s, the vehicle speed of the cases with a tire (torque_estimation's 10 km/h)
# what each ECU design's equivalence case compares, and whether its loop closes through the tire
ECU_PROFILE = {"state_feedback": "assist_controller"}      # the others: torque_observer
ECU_WITHOUT_TIRE = {"state_feedback"}                       # the load torque plays no part in its law
ECU_DRIVER = {"type": "driver_profile", "amplitude": 1.0, "t_release": 1.0}
ECU_STOP = 1.5


def exact(v):
    """A float as the shortest text that reads back to the same double."""
    return repr(float(v))


def _csv(header, columns):
    lines = [",".join(header)]
    lines += [",".join(exact(v) for v in row) for row in zip(*columns)]
    return "\n".join(lines) + "\n"


def _yaml(case):
    return "# Written by `python -m fmus.make_cases` from models/: regenerate, do not edit.\n" + yaml.safe_dump(
        case, sort_keys=False, default_flow_style=None, width=110)


def column_resonance_hz(p=ColumnParams()):
    """Frequency of the column's torsional mode (the complex eigenvalue pair of the paper's A)."""
    return max(abs(np.linalg.eigvals(state_space(p)[0]).imag)) / (2 * math.pi)


# --- open-loop cases: the column and the tire on tabulated inputs ---------------------------------------------

def _column_cases():
    f = column_resonance_hz()
    return {
        "resonance": ("driven at the torsional resonance for 0.6 s, then released: the column rings down", 1.0,
                      lambda t: {"tau_driver": np.where(t < 0.6, 0.5 * np.sin(2 * math.pi * f * t), 0.0),
                                 "tau_load": 0 * t, "tau_motor": 0 * t}),
        "loaded": ("all three torques: a driver step, a load swing through the rack and an assist ripple", 1.0,
                   lambda t: {"tau_driver": np.where(t >= 0.05, 1.0, 0.0),
                              "tau_load": -20.0 * np.sin(2 * math.pi * 2.0 * t),
                              "tau_motor": 0.05 * np.sin(2 * math.pi * 5.0 * t)}),
    }


def _column_run(u, h):
    stepper = ColumnStepper(ColumnParams())
    s = np.zeros(4)
    rows = [stepper.outputs(s, u["tau_driver"][0])]
    for n in range(len(u["tau_driver"]) - 1):
        s = stepper.step(s, u["tau_driver"][n], u["tau_load"][n], u["tau_motor"][n], h)
        rows.append(stepper.outputs(s, u["tau_driver"][n]))
    return rows


def _tire_cases():
    def standstill(t):  # sticking: v = 0, the wheel steered back and forth
        return {"delta": 0.02 * np.sin(2 * math.pi * t), "delta_dot": 0.04 * math.pi * np.cos(2 * math.pi * t),
                "v": 0 * t}

    def speeds(t):  # aligning torque at 2, 5, 10 and 20 m/s, 0.5 s each
        return {"delta": 0.03 * np.sin(2 * math.pi * 1.5 * t),
                "delta_dot": 0.09 * math.pi * np.cos(2 * math.pi * 1.5 * t),
                "v": np.select([t < 0.5, t < 1.0, t < 1.5], [2.0, 5.0, 10.0], 20.0)}
    return {"standstill": ("sticking at standstill, the wheel steered back and forth", 1.0, standstill),
            "speeds": ("aligning torque at 2, 5, 10 and 20 m/s, 0.5 s each", 2.0, speeds)}


def _tire_run(u, h):
    model = TireModel(TireParams())
    z = np.zeros(TireModel.N_STATES)
    rows = [model.outputs(z, u["delta"][0], u["delta_dot"][0], u["v"][0])]
    for n in range(len(u["delta"]) - 1):
        args = (u["delta"][n], u["delta_dot"][n], u["v"][n])
        z = model.step(z, *args, h)
        rows.append(model.outputs(z, *args))
    return rows


def _open_loop(block, cases, run):
    """{file name: text} of one block's cases on tabulated inputs."""
    contract = load_contract(block)
    inputs = [p["name"] for p in contract["inputs"]]
    outputs = [p["name"] for p in contract["outputs"]]
    files = {}
    for name, (description, duration, trajectory) in cases.items():
        coarse = np.arange(round(duration / INPUT_INTERVAL) + 1) * INPUT_INTERVAL
        values = trajectory(coarse)
        columns = [np.broadcast_to(values[n], coarse.shape).astype(float) for n in inputs]
        files[f"{name}_in.csv"] = _csv(["time"] + inputs, [coarse] + columns)
        steps = round(duration / STEP)
        times = np.arange(steps + 1) * STEP
        u = {n: np.interp(times, coarse, c) for n, c in zip(inputs, columns)}   # what the master feeds
        rows = run(u, STEP)
        files[f"{name}_ref.csv"] = _reference(outputs, times, rows)
        files[f"{name}.yaml"] = _yaml({
            "kind": "equivalence", "description": description, "reference": f"{name}_ref.csv",
            "tolerance": TOLERANCE,
            "scenario": {
                "components": {"dut": {}},
                "inputs": [{"to": f"dut.{n}", "type": "table", "file": f"{name}_in.csv", "column": n,
                            "interpolation": "linear"} for n in inputs],
                "run": _run(duration, outputs)}})
    return files


def _run(duration, outputs):
    return {"start": 0.0, "stop": duration, "step": STEP, "output_interval": OUTPUT_INTERVAL,
            "algorithm": "gauss_seidel", "input_derivatives": 0, "abort_above": PHYSICAL_BOUND,
            "outputs": [f"dut.{y}" for y in outputs]}


def _reference(outputs, times, rows):
    every = round(OUTPUT_INTERVAL / STEP)
    kept = list(range(0, len(times), every))
    columns = [np.array([float(rows[k][y]) for k in kept]) for y in outputs]
    worst = max(float(np.max(np.abs(c))) for c in columns)
    if not worst <= PHYSICAL_BOUND:
        raise RuntimeError(f"a reference reaches {worst:.3g}, beyond the physical bound {PHYSICAL_BOUND:g}")
    return _csv(["time"] + [f"dut.{y}" for y in outputs], [times[kept]] + columns)


# --- the ECU: closed loop with the reference column (and tire) ------------------------------------------------

SENSORS = {"omega_s_meas": "omega_s", "tau_torsion_meas": "tau_torsion", "omega_sw_meas": "omega_sw",
           "torsion_meas": "torsion"}


def ecu_loop(with_tire, driver, stop, outputs, metrics=()):
    """The closed-loop scenario of an ECU case: the ECU under test (`dut`) on the reference column, with the
    tire at SPEED when with_tire; every ECU input the contract names is driven (certify leaves out those an
    FMU does not have)."""
    components = {"column": {"block": "SteeringColumn"}}   # listed first: the master steps it first (ORDER)
    connections = [{"from": f"column.{y}", "to": f"dut.{u}"} for u, y in SENSORS.items()]
    connections.append({"from": "dut.tau_motor", "to": "column.tau_motor"})
    inputs = [dict(driver, to="column.tau_driver"), dict(driver, to="dut.tau_driver_known")]
    if with_tire:
        components["tire"] = {"block": "LuGreTire"}
        connections += [{"from": "column.delta", "to": "tire.delta"},
                        {"from": "column.delta_dot", "to": "tire.delta_dot"},
                        {"from": "tire.tau_load", "to": "column.tau_load"},
                        {"from": "tire.tau_load", "to": "dut.tau_load_known"}]
        inputs.append({"to": "tire.v", "type": "constant", "value": SPEED})
    components["dut"] = {}
    run = dict(_run(stop, []), outputs=list(outputs))
    scenario = {"components": components, "connections": connections, "inputs": inputs, "run": run}
    if metrics:
        scenario["metrics"] = list(metrics)
    return scenario


ORDER = ("column", "dut", "tire")   # the master's Gauss-Seidel order for ecu_loop (tests check the plan's)


def _ecu_run(design, with_tire, times, h, driver):
    """Rows of the ECU's outputs in the closed loop of ecu_loop, the steppers of models/ in ORDER."""
    p = ColumnParams()
    mode = ecu.mode_by_name(design)
    stepper = ecu.EcuStepper(p, control.design_ecu(p))
    column = ColumnStepper(p)
    tire = TireModel(TireParams()) if with_tire else None

    def read(s, tau_v):
        y = column.outputs(s, tau_v)
        return np.array([y["omega_s"], y["tau_torsion"]]), np.array([y["omega_sw"], y["omega_s"], y["torsion"]]), y
    s, zt = np.zeros(4), np.zeros(TireModel.N_STATES)
    sensors, measured, y = read(s, driver[0])
    tau_load = tire.outputs(zt, y["delta"], y["delta_dot"], SPEED)["tau_load"] if tire else 0.0
    known = (driver[0], tau_load)
    z = stepper.initial(mode, sensors, measured, known)
    rows = [stepper.outputs(mode, z, known)]
    for n in range(len(times) - 1):
        s = column.step(s, driver[n], tau_load, rows[-1]["tau_motor"], h)
        sensors, measured, y = read(s, driver[n])
        known = (driver[n], tau_load)        # the tire steps after the ECU: its output of t_n
        z = stepper.step(mode, z, sensors, measured, known, h)
        rows.append(stepper.outputs(mode, z, known))
        if tire:
            zt = tire.step(zt, y["delta"], y["delta_dot"], SPEED, h)
            tau_load = tire.outputs(zt, y["delta"], y["delta_dot"], SPEED)["tau_load"]
    return rows


def _ecu_equivalence():
    contract = load_contract("EpsEcu")
    files = {}
    steps = round(ECU_STOP / STEP)
    times = np.arange(steps + 1) * STEP
    driver = profiles.driver_torque(times, ECU_DRIVER["amplitude"], ECU_DRIVER["t_release"])
    for design in ecu.MODE_NAMES:
        profile = ECU_PROFILE.get(design, "torque_observer")
        outputs = _profile_outputs(contract, profile)
        with_tire = design not in ECU_WITHOUT_TIRE
        rows = _ecu_run(design, with_tire, times, STEP, driver)
        files[f"{design}_ref.csv"] = _reference(outputs, times, rows)
        files[f"{design}.yaml"] = _yaml({
            "kind": "equivalence", "design": design, "profile": profile,
            "description": f"the paper's column{' and tire at 10 km/h' if with_tire else ''} in closed loop with "
                           f"the ECU design {design} ({ecu.MODE_DESCRIPTIONS[design]}); the driver steers and lets "
                           f"go at {ECU_DRIVER['t_release']:g} s",
            "reference": f"{design}_ref.csv", "tolerance": TOLERANCE,
            "scenario": ecu_loop(with_tire, ECU_DRIVER, ECU_STOP, [f"dut.{y}" for y in outputs])})
    return files


def _profile_outputs(contract, profile):
    """The outputs of a profile, its parents' first."""
    entry = contract["profiles"][profile]
    parent = _profile_outputs(contract, entry["extends"]) if entry.get("extends") else []
    return parent + list(entry.get("outputs", []))


def _ecu_acceptance():
    """The closed loops the contract's requirements are measured on (metric names as the requirements')."""
    steer = {"type": "driver_profile", "amplitude": 1.0, "t_release": 2.0}
    chirp = {"type": "chirp", "amplitude": 0.1, "f0": 1.0, "f1": 40.0, "duration": 4.0}
    step = {"type": "step", "height": 0.1}
    estimate = {"type": "driver_profile", "amplitude": 1.0, "t_release": 4.0}
    cases = {
        "frequency_response": (
            "a 4 s chirp of driver torque from 1 to 40 Hz; |alpha_sw / tau_driver| from the records' spectra",
            "assist_controller", ecu_loop(False, chirp, 4.0, ["column.tau_driver", "column.alpha_sw", "dut.tau_motor"], [
                {"name": "resonance_peak_db", "type": "transfer_peak_db", "of": "column.alpha_sw",
                 "ref": "column.tau_driver", "band": [2.0, 25.0], "at": 25.0}])),
        "release": (
            "the paper's driver profile, let go at 2 s: how omega_sw comes to rest",
            "assist_controller", ecu_loop(False, steer, 4.0, ["column.tau_driver", "column.omega_sw", "dut.tau_motor"], [
                {"name": "omega_sw_sign_changes", "type": "sign_changes", "of": "column.omega_sw", "window": [2.0, 4.0]},
                {"name": "omega_sw_settle_time", "type": "settle_time", "of": "column.omega_sw", "window": [2.0, 4.0],
                 "fraction": 0.01}])),
        "dc_gain": (
            "a 0.1 N.m step of driver torque: the steady wheel speed per driver torque over the last 0.5 s of 4 s",
            "assist_controller", ecu_loop(False, step, 4.0, ["column.tau_driver", "column.omega_sw", "dut.tau_motor"], [
                {"name": "assist_gain", "type": "ratio", "of": "column.omega_sw", "ref": "column.tau_driver",
                 "window": [3.5, 4.0]}])),
        "torque_estimation": (
            "the paper's driver profile with the tire at 10 km/h: the estimates against the true torques and speed "
            "while steering (0.5-3.9 s)",
            "torque_observer", ecu_loop(True, estimate, 5.0, [
                "column.tau_driver", "column.omega_sw", "tire.tau_load", "dut.tau_motor", "dut.tau_driver_hat",
                "dut.tau_load_hat", "dut.omega_sw_hat"], [
                {"name": f"{y}_hat_error", "type": "relative_rms_error", "of": f"dut.{y}_hat", "ref": ref,
                 "window": [0.5, 3.9]}
                for y, ref in (("tau_driver", "column.tau_driver"), ("tau_load", "tire.tau_load"),
                               ("omega_sw", "column.omega_sw"))])),
    }
    return {f"{name}.yaml": _yaml({"kind": "acceptance", "profile": profile, "description": description,
                                   "scenario": scenario})
            for name, (description, profile, scenario) in cases.items()}


def column_cases():
    """{file name: text} of the SteeringColumn's cases."""
    return _open_loop("SteeringColumn", _column_cases(), _column_run)


def tire_cases():
    """{file name: text} of the LuGreTire's cases."""
    return _open_loop("LuGreTire", _tire_cases(), _tire_run)


def ecu_cases():
    """{file name: text} of the EpsEcu's cases: one equivalence case per design, the acceptance cases."""
    return {**_ecu_equivalence(), **_ecu_acceptance()}
