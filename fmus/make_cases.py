"""Write the contracts' reference cases (FMI Cross-Check layout) from ``models/``: run only on purpose.

    python -m fmus.make_cases [BLOCK ...]

For each case, fmus/contracts/cases/<Block>/ gets <case>_in.csv (inputs, linearly interpolated, in contract
units), <case>_ref.csv (expected outputs at every output interval) and <case>_ref.opt (StartTime, StopTime,
StepSize, OutputInterval, RelTol, AbsTol and any Parameter.<name>). The references follow the co-simulation
protocol the master uses: inputs sampled at t_n and held over [t_n, t_n + h]; outputs read after each step,
with the step's inputs still applied (at t_0: after initialization with the inputs at t_0).
"""
import math
import sys

import numpy as np

from fmus.contracts_io import CONTRACTS, load_contract
from models import control, ecu
from models.column import ColumnParams, ColumnStepper, state_space
from models.tire import TireModel, TireParams

INPUT_INTERVAL = 0.005   # s between rows of <case>_in.csv
OUTPUT_INTERVAL = 0.005  # s between rows of <case>_ref.csv
REL_TOL = 1e-6           # of each output's peak in the case (the vendor-swap criterion)
ABS_TOL = 1e-12
DIGITS = "%.10g"


def column_resonance_hz(p=ColumnParams()):
    """Frequency of the column's torsional mode (the complex eigenvalue pair of the paper's A)."""
    return max(abs(np.linalg.eigvals(state_space(p)[0]).imag)) / (2 * math.pi)


def _column_cases():
    f = column_resonance_hz()
    return {
        # driven at the torsional resonance for 0.6 s, then released: the column rings down
        "resonance": (1.0, lambda t: {"tau_driver": np.where(t < 0.6, 0.5 * np.sin(2 * math.pi * f * t), 0.0),
                                      "tau_load": 0 * t, "tau_motor": 0 * t}),
        # all three torques: a driver step, a load swing through the rack and an assist ripple
        "loaded": (1.0, lambda t: {"tau_driver": np.where(t >= 0.05, 1.0, 0.0),
                                   "tau_load": -20.0 * np.sin(2 * math.pi * 2.0 * t),
                                   "tau_motor": 0.05 * np.sin(2 * math.pi * 5.0 * t)}),
    }, {}


def _column_run(times, u, h, parameters):
    stepper = ColumnStepper(ColumnParams())
    s = np.zeros(4)
    rows = [stepper.outputs(s, u["tau_driver"][0])]
    for n in range(len(times) - 1):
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
    return {"standstill": (1.0, standstill), "speeds": (2.0, speeds)}, {}


def _tire_run(times, u, h, parameters):
    model = TireModel(TireParams())
    z = np.zeros(TireModel.N_STATES)
    rows = [model.outputs(z, u["delta"][0], u["delta_dot"][0], u["v"][0])]
    for n in range(len(times) - 1):
        args = (u["delta"][n], u["delta_dot"][n], u["v"][n])
        z = model.step(z, *args, h)
        rows.append(model.outputs(z, *args))
    return rows


def _ecu_cases():
    def sensors(t):  # sensor and known-torque trajectories of a steering manoeuvre's size
        return {"omega_s_meas": 2.0 * np.sin(2 * math.pi * 1.3 * t),
                "tau_torsion_meas": 1.5 * np.sin(2 * math.pi * 0.7 * t + 0.3),
                "omega_sw_meas": 2.1 * np.sin(2 * math.pi * 1.3 * t + 0.05),
                "torsion_meas": 0.015 * np.sin(2 * math.pi * 0.7 * t + 0.3),
                "tau_driver_known": 1.2 * np.sin(2 * math.pi * 0.5 * t),
                "tau_load_known": -3.0 * np.sin(2 * math.pi * 0.4 * t)}
    modes = ecu.MODE_NAMES
    return ({f"mode_{m}": (0.5, sensors) for m in modes}, {f"mode_{m}": {"mode": m} for m in modes})


def _ecu_run(times, u, h, parameters):
    mode = ecu.mode_by_name(parameters["mode"])
    p = ColumnParams()
    stepper = ecu.EcuStepper(p, control.design_ecu(p))

    def inputs(n):
        sensors = np.array([u["omega_s_meas"][n], u["tau_torsion_meas"][n]])
        measured = np.array([u["omega_sw_meas"][n], u["omega_s_meas"][n], u["torsion_meas"][n]])
        return sensors, measured, (u["tau_driver_known"][n], u["tau_load_known"][n])
    z = stepper.initial(mode, *inputs(0))
    rows = [stepper.outputs(mode, z, inputs(0)[2])]
    for n in range(len(times) - 1):
        sensors, measured, known = inputs(n)
        z = stepper.step(mode, z, sensors, measured, known, h)
        rows.append(stepper.outputs(mode, z, known))
    return rows


BLOCKS = {"SteeringColumn": (_column_cases, _column_run), "LuGreTire": (_tire_cases, _tire_run),
          "EpsEcu": (_ecu_cases, _ecu_run)}


def _csv(header, columns):
    lines = [",".join(header)]
    lines += [",".join(DIGITS % v for v in row) for row in zip(*columns)]
    return "\n".join(lines) + "\n"


def _as_written(values):
    """The values as a CSV written by _csv reads them back."""
    return np.array([float(DIGITS % v) for v in values])


def generate(block):
    """{file name: text} of every reference case of `block`."""
    contract = load_contract(block)
    h = float(contract["step"])
    cases, parameters = BLOCKS[block][0]()
    inputs = [p["name"] for p in contract["inputs"]]
    outputs = [p["name"] for p in contract["outputs"]]
    files = {}
    for case, (duration, trajectory) in cases.items():
        coarse = np.arange(round(duration / INPUT_INTERVAL) + 1) * INPUT_INTERVAL
        values = trajectory(coarse)
        columns = [np.broadcast_to(values[n], coarse.shape) for n in inputs]
        in_text = _csv(["time"] + inputs, [coarse] + columns)
        steps = round(duration / h)
        times = np.arange(steps + 1) * h
        # the reference sees exactly the values certify reads back
        u = {n: np.interp(times, _as_written(coarse), _as_written(c)) for n, c in zip(inputs, columns)}
        rows = BLOCKS[block][1](times, u, h, parameters.get(case, {}))
        every = round(OUTPUT_INTERVAL / h)
        kept = range(0, steps + 1, every)
        ref_text = _csv(["time"] + outputs, [times[list(kept)]] + [[float(rows[k][n]) for k in kept] for n in outputs])
        options = [("StartTime", 0.0), ("StopTime", duration), ("StepSize", h), ("OutputInterval", OUTPUT_INTERVAL),
                   ("RelTol", REL_TOL), ("AbsTol", ABS_TOL)]
        options += [(f"Parameter.{k}", v) for k, v in parameters.get(case, {}).items()]
        files[f"{case}_in.csv"] = in_text
        files[f"{case}_ref.csv"] = ref_text
        files[f"{case}_ref.opt"] = "".join(f"{k}, {v}\n" for k, v in options)
    return files


def cases_dir(block):
    return CONTRACTS / "cases" / block


def main(argv=None):
    blocks = (argv if argv is not None else sys.argv[1:]) or list(BLOCKS)
    for block in blocks:
        folder = cases_dir(block)
        folder.mkdir(parents=True, exist_ok=True)
        for old in folder.glob("*_*.*"):
            old.unlink()
        files = generate(block)
        for name, text in files.items():
            (folder / name).write_text(text)
        print(f"{block}: {len(files) // 3} cases, {sum(len(t) for t in files.values()) / 1024:.0f} KiB -> {folder}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
