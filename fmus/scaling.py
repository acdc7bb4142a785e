"""The master's scaling table: 1, 3, 10 and 30 native column and tire FMUs, chained and in parallel.

    python -m fmus.scaling [--sizes 1,3,10,30] [--steps 5000] [--fmi-version 2] [--output-interval S] [--repeat R]
                           [--input-derivatives 0|1]

Chained: component k drives component k + 1 (a column's road-wheel angle and speed drive a tire, a tire's load
torque drives the next column's driver torque); the first column gets the driver profile. Parallel: the same
components without connections, each driven by its own signals. Every output and driven input is recorded, every
step unless --output-interval says otherwise. Every row is the best of R cosim.bench calls (each times the
kernel, the Python loop and the C floor of the same FMI calls in one run), per figure.
"""
import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def scenario(count, chained, fmi_version=2, stop=20.0, step=0.001, output_interval=None, input_derivatives=0):
    """A scenario dict of `count` components alternating SteeringColumn and LuGreTire."""
    components, connections, inputs = {}, [], []
    for k in range(count):
        name = f"c{k}" if k % 2 == 0 else f"t{k}"
        block = "SteeringColumn" if k % 2 == 0 else "LuGreTire"
        components[name] = {"block": block, "fmi_version": fmi_version}
        previous = f"c{k - 1}" if (k - 1) % 2 == 0 else f"t{k - 1}"
        if block == "SteeringColumn":
            if chained and k > 0:
                connections.append({"from": f"{previous}.tau_load", "to": f"{name}.tau_driver"})
            else:
                inputs.append({"to": f"{name}.tau_driver", "type": "driver_profile", "amplitude": 1.0})
        else:
            if chained:
                connections += [{"from": f"{previous}.delta", "to": f"{name}.delta"},
                                {"from": f"{previous}.delta_dot", "to": f"{name}.delta_dot"}]
            else:
                inputs += [{"to": f"{name}.delta", "type": "sine", "amplitude": 0.05, "freq": 0.5},
                           {"to": f"{name}.delta_dot", "type": "sine", "amplitude": 0.157, "freq": 0.5,
                            "phase": 1.5707963267948966}]
            inputs.append({"to": f"{name}.v", "type": "constant", "value": 10.0, "unit": "km/h"})
    return {"name": f"{'chained' if chained else 'parallel'}_{count}", "components": components,
            "connections": connections, "inputs": inputs,
            "run": {"stop": stop, "step": step, "output_interval": output_interval or step,
                    "input_derivatives": input_derivatives}}


def table(sizes=(1, 3, 10, 30), steps=5000, fmi_version=2, output_interval=None, repeat=1, input_derivatives=0):
    """[(layout, count, bench dict with the best of `repeat` runs per figure)] for every size, chained and
    parallel."""
    sys.path.insert(0, str(ROOT))
    import cosim
    rows = []
    for chained in (True, False):
        for count in sizes:
            data = scenario(count, chained, fmi_version, output_interval=output_interval,
                            input_derivatives=input_derivatives)
            runs = [cosim.bench(cosim.from_dict(data, base_dir=ROOT), steps) for _ in range(repeat)]
            best = {key: min(b[key] for b in runs) for key in ("kernel_us", "python_us", "floor_us")}
            rows.append(("chained" if chained else "parallel", count, best))
    return rows


def format_table(rows):
    lines = ["| layout | FMUs | kernel us/step | python us/step | C floor us/step | kernel / floor | python / floor |",
             "|---|---|---|---|---|---|---|"]
    for layout, count, b in rows:
        lines.append(f"| {layout} | {count} | {b['kernel_us']:.2f} | {b['python_us']:.2f} | {b['floor_us']:.2f} | "
                     f"{b['kernel_us'] / b['floor_us']:.2f} | {b['python_us'] / b['floor_us']:.1f} |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="1,3,10,30", help="component counts (default 1,3,10,30)")
    ap.add_argument("--steps", type=int, default=5000, help="macro steps per timing (default 5000)")
    ap.add_argument("--fmi-version", type=int, choices=(2, 3), default=2)
    ap.add_argument("--output-interval", type=float, help="record every S seconds (default: every step)")
    ap.add_argument("--repeat", type=int, default=1, help="best of R runs per figure (default 1)")
    ap.add_argument("--input-derivatives", type=int, choices=(0, 1), default=0,
                    help="run.input_derivatives of every run (default 0: held inputs)")
    args = ap.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]
    print(format_table(table(sizes, args.steps, args.fmi_version, args.output_interval, args.repeat,
                             args.input_derivatives)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
