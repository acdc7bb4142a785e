"""The accuracy-cost front: every accuracy option of the master at several steps or tolerances, its error
against a reference and its loop time against a baseline run, measured side by side in one run.

    python -m cosim bench --accuracy SPEC [--out FILE.md] [--repeat N]

The spec (YAML) names everything this module knows: ``title``, ``intro``, ``scenario`` (the baseline scenario,
relative to the spec), ``signal`` (the recorded variable whose error counts), ``reference`` {function
'module:callable', args, signal} (called once; returns a table with ``t`` and the signal, as the report's
references), ``baseline`` {label, set} (its loop time is cost 1), ``options`` [{label, scenario, set, steps
(each sets run.step, and run.output_interval to the larger of the step and the baseline's interval), vary
{key: [values]}, note}], and ``fmpy`` {scenario, label}: a scenario of one Model Exchange component, timed
against fmpy.simulate_fmu with the same FMU, tolerance, maximum step, inputs and output interval.

Errors are RMS errors relative to the reference's RMS at the run's recorded times that are reference times (no
interpolation). Cost is the median over `repeat` pairs of (option's loop time / baseline's loop time), each
pair run back to back, so that the load of a shared machine cancels. A row is on the front when no other row is
at least as accurate and at least as cheap (and better in one); every other row names the cheapest row that
beats it.
"""
import statistics
import time as clock
from pathlib import Path

import numpy as np
import yaml

from ..errors import ScenarioError
from .report import call

DIVERGED = float("inf")


def load_spec(path):
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(None, f"accuracy spec not found: {path}")
    try:
        spec = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ScenarioError(None, f"{path}: not valid YAML ({str(e).splitlines()[0]})") from None
    for key in ("scenario", "signal", "reference", "options"):
        if not isinstance(spec, dict) or key not in spec:
            raise ScenarioError(key, f"{path}: the accuracy spec needs '{key}'")
    for i, option in enumerate(spec["options"]):
        scenario = path.parent / option.get("scenario", spec["scenario"])
        if not scenario.is_file():
            raise ScenarioError(f"options[{i}].scenario", f"scenario file not found: {scenario}")
        if "label" not in option:
            raise ScenarioError(f"options[{i}].label", "every option needs a label")
    spec["_dir"] = path.parent
    return spec


def _settings(option, base_interval):
    """[(setting text, overrides)] of one option: its steps, or its varied values, or the option as it is."""
    fixed = dict(option.get("set") or {})
    out = []
    for h in option.get("steps") or []:
        over = dict(fixed, **{"run.step": h, "run.output_interval": max(h, base_interval)})
        out.append((f"{h * 1e3:g} ms", over))
    for key, values in (option.get("vary") or {}).items():
        name = key.rsplit(".", 1)[-1]
        out += [(f"{name} {v:g}", dict(fixed, **{key: v})) for v in values]
    return out or [("", fixed)]


def error(result, signal, reference, ref_signal):
    """RMS error / RMS of the reference at the recorded times that are reference times."""
    if result.status != "ok":
        return DIVERGED
    t = np.asarray(result.time)
    index = np.clip(np.searchsorted(t, reference.t), 0, len(t) - 1)
    common = np.abs(t[index] - reference.t) <= 1e-9 * np.maximum(1.0, np.abs(reference.t))
    got, want = result.values(signal)[index[common]], np.asarray(reference[ref_signal])[common]
    scale = float(np.sqrt(np.mean(want ** 2))) or 1.0
    return float(np.sqrt(np.mean((got - want) ** 2))) / scale


def measure(spec, repeat=3, say=print):
    """Every row of the table: {option, setting, loop, error, cost, us_per_step, note}; and the baseline's."""
    import cosim
    from .. import kernel
    folder = spec["_dir"]
    reference = call(spec["reference"]["function"], "reference.function", **(spec["reference"].get("args") or {}))
    ref_signal = spec["reference"]["signal"]
    base_path = folder / spec["scenario"]
    base_over = dict((spec.get("baseline") or {}).get("set") or {})
    base_plan = cosim.validate(cosim.load_scenario(base_path, base_over))
    base_interval = base_plan.step * base_plan.every
    base = cosim.run(base_path, overrides=base_over)
    rows = [{"option": (spec.get("baseline") or {}).get("label", "baseline"), "setting": "",
             "loop": kernel.path(base_plan)[0],
             "error": error(base, spec["signal"], reference, ref_signal), "cost": 1.0,
             "us_per_step": base.loop_time / max(base.steps, 1) * 1e6, "note": "", "baseline": True}]
    for option in spec["options"]:
        path = folder / option.get("scenario", spec["scenario"])
        for setting, over in _settings(option, base_interval):
            loop = kernel.path(cosim.validate(cosim.load_scenario(path, over)))[0]
            ratios, times, result = [], [], None
            for _ in range(repeat):
                b = cosim.run(base_path, overrides=base_over)
                result = cosim.run(path, overrides=over)
                ratios.append(result.loop_time / b.loop_time)
                times.append(result.loop_time / max(result.steps, 1) * 1e6)
            row = {"option": option["label"], "setting": setting, "loop": loop,
                   "error": error(result, spec["signal"], reference, ref_signal),
                   "cost": statistics.median(ratios), "us_per_step": statistics.median(times),
                   "note": option.get("note", ""), "baseline": False}
            rows.append(row)
            say(f"{row['option']:<45} {setting:<14} error {row['error']:.3g}  cost {row['cost']:.2f}  ({loop})")
    mark_front(rows)
    return rows


def mark_front(rows):
    """Set row['front'] (no other row at least as accurate and as cheap, and better in one) and, off the front,
    row['beaten_by'], the cheapest row that beats it."""
    def label(r):
        return f"{r['option']}, {r['setting']}" if r["setting"] else r["option"]
    for r in rows:
        better = [o for o in rows if o is not r and o["error"] <= r["error"] and o["cost"] <= r["cost"]
                  and (o["error"] < r["error"] or o["cost"] < r["cost"]) and o["error"] != DIVERGED]
        r["front"] = r["error"] != DIVERGED and not better
        r["beaten_by"] = label(min(better, key=lambda o: (o["cost"], o["error"]))) if better else None


def vs_fmpy(path, overrides=None, repeat=3, say=print):
    """A scenario of one Model Exchange component: microseconds per output step of `cosim run` and of
    fmpy.simulate_fmu (same FMU, rtol, maximum step, inputs sampled at every output point, recorded variables),
    each the difference of a full and a short run (so start-up cancels), median over `repeat` pairs, and the
    largest difference of their recorded values relative to each variable's largest magnitude."""
    import cosim
    from fmpy import simulate_fmu
    from .. import loaded
    overrides = dict(overrides or {})
    plan = cosim.validate(cosim.load_scenario(path, overrides))
    if len(plan.components) != 1 or not plan.me_order:
        raise ScenarioError("fmpy.scenario", "needs a scenario of one Model Exchange component")
    name = plan.me_order[0]
    comp = plan.components[name]
    settings = plan.model_exchange
    if settings["atol"] is not None:
        raise ScenarioError("fmpy.scenario", "solver.atol: fmpy sets rtol x nominal; leave atol out")
    md = comp.info.model_description
    unzip = loaded.extracted(comp.path)
    interval = plan.step * plan.every
    signals = [l for l in plan.links if l.signal is not None]
    if len(signals) != len(plan.links):
        raise ScenarioError("fmpy.scenario", "its inputs must all be signals")
    outputs = [v for _, c, v in plan.outputs]
    short_stop = plan.start + 100 * interval
    # a constant signal is a start value for fmpy; the others go in fmpy's input table, sampled at every output
    # point, with every other input at its start value (fmpy warns about a missing one)
    constants = {l.to[1]: float(l.signal(np.zeros(1))[0]) for l in signals if getattr(l.signal, "kind", "") == "constant"}
    driven = {l.to[1]: l.signal for l in signals if l.to[1] not in constants}
    inputs = [v.name for v in md.modelVariables if v.causality == "input" and v.name not in constants] if driven else []

    def fmpy_run(stop):
        t = plan.start + np.arange(int(round((stop - plan.start) / interval)) + 1) * interval
        table = np.zeros(len(t), dtype=[("time", float)] + [(v, float) for v in inputs])
        table["time"] = t
        for v in inputs:
            table[v] = driven[v](t) if v in driven else comp.start_value(v)
        begin = clock.perf_counter()
        out = simulate_fmu(unzip, model_description=md, fmi_type="ModelExchange", solver="CVode", validate=False,
                           relative_tolerance=settings["rtol"], output_interval=interval, start_time=plan.start,
                           stop_time=stop, input=table if inputs else None, output=outputs,
                           start_values=dict(comp.parameters, **constants))
        return clock.perf_counter() - begin, out

    def ours(stop):
        begin = clock.perf_counter()
        r = cosim.run(path, overrides=dict(overrides, **{"run.stop": stop}))
        return clock.perf_counter() - begin, r

    steps = plan.steps - 100
    pairs, mine, theirs = [], [], []
    for _ in range(repeat):
        a, result = ours(plan.stop)
        a -= ours(short_stop)[0]
        b, table = fmpy_run(plan.stop)
        b -= fmpy_run(short_stop)[0]
        mine.append(a / steps * 1e6)
        theirs.append(b / steps * 1e6)
        pairs.append(a / b)
    difference = 0.0
    for (_, c, v) in plan.outputs:
        got = result.values(f"{c}.{v}")
        want = np.interp(result.time, table["time"], table[v])
        difference = max(difference, float(np.max(np.abs(got - want)) / (np.max(np.abs(want)) or 1.0)))
    say(f"{name} alone (Model Exchange, CVode rtol {settings['rtol']:g}): cosim {statistics.median(mine):.2f} us, "
        f"fmpy.simulate_fmu {statistics.median(theirs):.2f} us per output step; ratio {statistics.median(pairs):.2f}")
    return {"label": "", "component": name, "rtol": settings["rtol"], "cosim_us": statistics.median(mine),
            "fmpy_us": statistics.median(theirs), "ratio": statistics.median(pairs), "pairs": pairs,
            "difference": difference, "steps": steps, "interval": interval}


def markdown(spec, rows, fmpy=None, repeat=3, command=""):
    """The docs page: the table with the front marked, and the fmpy comparison."""
    lines = [f"# {spec.get('title', 'Accuracy and cost')}", ""]
    if spec.get("intro"):
        lines += [spec["intro"].strip(), ""]
    if command:
        lines += [f"Written by `{command}` ({repeat} pairs per row).", ""]
    lines += ["| option | setting | loop | error | cost | us per macro step | front |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        err = "diverges" if r["error"] == DIVERGED else f"{r['error']:.3g}"
        front = "**front**" if r["front"] else f"beaten by {r['beaten_by']}" if r["beaten_by"] else "diverges"
        lines.append(f"| {r['option']} | {r['setting']} | {r['loop']} | {err} | {r['cost']:.2f} | "
                     f"{r['us_per_step']:.2f} | {front} |")
    notes = [(r["option"], r["note"]) for r in rows if r.get("note")]
    seen = set()
    for option, note in notes:
        if option not in seen:
            seen.add(option)
            lines += ["", f"- *{option}*: {note.strip()}"]
    if fmpy:
        lines += ["", "## One Model Exchange component: cosim against fmpy.simulate_fmu", "",
                  "The same FMU, tolerance (rtol, absolute tolerance rtol x nominal), largest solver step and output "
                  "interval; each figure is the difference of a full and a 100-step run (start-up cancels), the "
                  "ratio the median of pairs run back to back. fmpy reads its inputs from a table at every output "
                  "point, interpolated linearly; the master evaluates the signal at the solver's time.", "",
                  "| case | cosim run, us per output step | fmpy.simulate_fmu | ratio (pairs) | largest difference |",
                  "|---|---|---|---|---|"]
        for f in fmpy:
            lines.append(f"| `{f['component']}` {f['label']}, CVode rtol {f['rtol']:g}, {f['interval'] * 1e3:g} ms, "
                         f"{f['steps']} steps | {f['cosim_us']:.2f} | {f['fmpy_us']:.2f} | **{f['ratio']:.3f}** ("
                         + ", ".join(f"{q:.3f}" for q in f["pairs"]) + f") | {f['difference']:.2g} of the maximum |")
    return "\n".join(lines) + "\n"


def main(spec_path, out=None, repeat=3, command=""):
    spec = load_spec(spec_path)
    rows = measure(spec, repeat)
    fmpy = []
    for case in spec.get("fmpy") or []:
        fmpy.append(dict(vs_fmpy(spec["_dir"] / case["scenario"], case.get("set"), repeat), label=case.get("label", "")))
    text = markdown(spec, rows, fmpy, repeat, command)
    if out:
        Path(out).write_text(text)
        print(f"-> {out}")
    else:
        print(text, end="")
    return rows, fmpy
