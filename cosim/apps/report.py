"""A reproduction report driven by a YAML spec: runs, reference comparisons, figures, claims.

    python -m cosim report [--spec FILE] [--out DIR] [--quick]

The spec (default ``cosim/scenarios/report.yaml``) names everything the report knows; this module
only runs scenarios, calls the reference callables the spec names and measures recorded signals.
Spec keys: ``title``, ``intro``, ``runs`` {name: {scenario, set}}, ``references`` [{run, function,
args, compare {recorded: reference signal}, convergence {signal, steps, algorithms, input_derivatives (orders,
default [0, 1]; 3 with gauss_seidel only), steps_by_order {order: steps}, set}}], ``figures``,
``claims`` [{paper, measure, expect, format, note}].
"""
import importlib
import json
import math
import time
from pathlib import Path

import numpy as np
import yaml

from .. import analysis
from ..algorithms import ALGORITHMS
from ..errors import ScenarioError

DEFAULT_SPEC = Path(__file__).resolve().parents[1] / "scenarios" / "report.yaml"
LINE_STYLES = ("-", "--", ":", "-.")  # panels with ``overlay: true``: curves that may coincide stay apart


def load_spec(path):
    """The report spec at path, checked: every run a scenario file, every reference, figure panel and
    claim naming a declared run. Raises ScenarioError naming the key."""
    if not path.is_file():
        raise ScenarioError(None, f"report spec not found: {path}")
    try:
        with open(path) as f:
            spec = yaml.safe_load(f)
    except yaml.YAMLError as e:
        raise ScenarioError(None, f"{path}: not valid YAML ({str(e).splitlines()[0]})") from None
    if not isinstance(spec, dict) or not isinstance(spec.get("runs"), dict) or not spec["runs"]:
        raise ScenarioError("runs", f"{path}: needs a 'runs' mapping of name: {{scenario: FILE}}")
    for name, entry in spec["runs"].items():
        if not isinstance(entry, dict) or not (path.parent / str(entry.get("scenario", ""))).is_file():
            raise ScenarioError(f"runs.{name}.scenario", f"scenario file not found: {entry}")
    runs = set(spec["runs"])
    named = [(f"references[{i}].run", r.get("run")) for i, r in enumerate(spec.get("references", []))]
    named += [(f"claims[{i}].measure.run", c.get("measure", {}).get("run")) for i, c in enumerate(spec.get("claims", []))
              if c.get("measure", {}).get("kind") != "accuracy"]
    named += [(f"claims[{i}].measure.run2", c["measure"]["run2"]) for i, c in enumerate(spec.get("claims", []))
              if "run2" in c.get("measure", {})]
    for i, fig in enumerate(spec.get("figures", [])):
        for j, p in enumerate(fig.get("panels") or [fig]):
            named.append((f"figures[{i}].panels[{j}].run", p.get("run")))
            named += [(f"figures[{i}].panels[{j}].{part}[{k}].run", c["run"])
                      for part in ("y", "curves") for k, c in enumerate(p.get(part) or [])
                      if isinstance(c, dict) and "run" in c]
    for key, run in named:
        if run not in runs:
            raise ScenarioError(key, f"unknown run {run!r}: declared runs are {', '.join(sorted(runs))}")
    for i, r in enumerate(spec.get("references", [])):
        conv = r.get("convergence") or {}
        orders = conv.get("input_derivatives", [0, 1])
        for order in conv.get("steps_by_order", {}):
            if order not in orders:
                raise ScenarioError(f"references[{i}].convergence.steps_by_order.{order}",
                                    f"not one of the study's input_derivatives orders {orders}")
    return spec


def call(dotted, key="function", **kwargs):
    """Call the function 'module:name' with kwargs; a bad name is a ScenarioError naming `key`."""
    module, _, name = dotted.partition(":")
    try:
        function = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError, ValueError) as e:
        raise ScenarioError(key, f"cannot load '{dotted}' (expected module:function): {e}") from None
    return function(**kwargs)


def _substitute(values, step):
    return {k: (step if v == "$step" else v) for k, v in (values or {}).items()}


class Report:
    """Runs and measurements of one report spec."""

    def __init__(self, spec_path=DEFAULT_SPEC, quick=False, log=print):
        self.path = Path(spec_path)
        self.spec = load_spec(self.path)
        self.quick = quick
        self.log = log
        self.results = {}
        self.references = {}
        self.accuracy = []
        self.convergence = []
        self.claims = []
        self.wall = {}

    def scenario_path(self, name):
        return self.path.parent / self.spec["runs"][name]["scenario"]

    def run_all(self):
        import cosim
        for name, entry in self.spec["runs"].items():
            t0 = time.perf_counter()
            r = cosim.run(self.scenario_path(name), overrides=entry.get("set"))
            if not r.ok:
                raise ScenarioError(f"runs.{name}", f"run failed: {r.error}")
            self.results[name] = r
            self.wall[name] = time.perf_counter() - t0
            self.log(f"  {name:<16} {r.steps} steps in {self.wall[name]:5.1f} s with checks and metrics "
                     f"(stepping loop {r.loop_time:.2f} s)")

    # --- reference comparisons ------------------------------------------------------------------------
    def compare_references(self):
        """Each reference against its run, and the convergence studies (--quick: none of it)."""
        import cosim
        if self.quick:
            self.log("  skipped (--quick)")
            return
        for ref_spec in self.spec.get("references", []):
            name = ref_spec["run"]
            ref = call(ref_spec["function"], **ref_spec.get("args", {}))
            self.references[name] = ref
            r = self.results[name]
            for recorded, signal in ref_spec["compare"].items():
                self.accuracy.append((name, recorded, r.step, *self.errors(r, recorded, ref, signal)))
            conv = ref_spec.get("convergence")
            if not conv:
                continue
            steps = conv["steps"]
            for algorithm in conv.get("algorithms", ["gauss_seidel"]):
                for order in conv.get("input_derivatives", [0, 1]):
                    if order == 3 and not getattr(ALGORITHMS.get(algorithm), "iterable", False):
                        continue   # order 3 iterates Gauss-Seidel steps only
                    for h in conv.get("steps_by_order", {}).get(order, steps):
                        over = {"run.step": h, "run.output_interval": h, "run.algorithm": algorithm,
                                "run.input_derivatives": order}
                        over.update(_substitute(conv.get("set"), h))
                        rr = cosim.run(self.scenario_path(name), overrides=over)
                        if rr.ok:
                            rel, mx = self.errors(rr, conv["signal"], ref, ref_spec["compare"][conv["signal"]],
                                                  on_grid=True)
                        else:
                            rel = mx = math.nan
                        self.convergence.append((name, conv["signal"], algorithm, order, h, rel, mx,
                                                 "" if rr.ok else rr.error.split(";")[0]))
                        self.log(f"  convergence {name} {algorithm} order {order} h={h:g}: "
                                 + (f"{100 * rel:.4f} %" if rr.ok else "failed"))

    @staticmethod
    def errors(result, recorded, ref, signal, on_grid=False):
        """(RMS error / RMS of the reference, max error / max of the reference) on the reference grid.

        on_grid: only at the reference times that are communication points of the run (no interpolation
        error, which is second order in a step longer than the reference's output interval)."""
        got = np.interp(ref.t, result.time, result.values(recorded))
        want = ref[signal]
        if on_grid:
            ticks = ref.t / result.step
            on = np.abs(ticks - np.round(ticks)) < 1e-6
            got, want = got[on], want[on]
        scale_rms = float(np.sqrt(np.mean(want ** 2))) or 1.0
        scale_max = float(np.max(np.abs(want))) or 1.0
        err = got - want
        return float(np.sqrt(np.mean(err ** 2))) / scale_rms, float(np.max(np.abs(err))) / scale_max

    # --- measurements ---------------------------------------------------------------------------------
    def signal(self, run, name, window=None):
        r = self.results[run]
        t, x = r.time, r.values(name)
        if window:
            keep = (t >= window[0] - 1e-9) & (t <= window[1] + 1e-9)
            t, x = t[keep], x[keep]
        return t, x

    def transfer(self, m):
        """(f, H) of output/input; ``minus`` subtracts a constant direct term from H."""
        t, u = self.signal(m["run"], m["input"])
        _, y = self.signal(m["run"], m["output"])
        f, H = analysis.transfer_function(u, y, float(t[1] - t[0]))
        return f, H - m.get("minus", 0.0)

    def measure(self, m):
        kind = m["kind"]
        if kind == "transfer_peak":
            f, H = analysis.band(*self.transfer(m), *m["band"])
            i = int(np.argmax(np.abs(H)))
            return {"frequency": float(f[i]), "db": float(analysis.db(H[i])),
                    "prominence_db": float(analysis.db(H[i]) - analysis.db(np.abs(H[-1])))}[m["value"]]
        if kind == "transfer_ratio_db":
            f1, H1 = self.transfer(m)
            f2, H2 = self.transfer({"run": m.get("run2", m["run"]), "input": m["input2"], "output": m["output2"],
                                    "minus": m.get("minus", 0.0)})
            return float(analysis.db(analysis.value_at(f2, H2, m["frequency"]) / analysis.value_at(f1, H1, m["frequency"])))
        if kind == "oscillation_frequency":
            return analysis.zero_crossing_frequency(*self.signal(m["run"], m["of"], m.get("window")))
        if kind == "decay_time_constant":
            return analysis.decay_time_constant(*self.signal(m["run"], m["of"], m.get("window")))
        if kind == "settle_time":
            return analysis.settle_time(*self.signal(m["run"], m["of"], m.get("window")), m.get("fraction", 0.05))
        if kind == "sign_changes":
            return analysis.sign_changes(self.signal(m["run"], m["of"], m.get("window"))[1], m.get("deadband", 0.01))
        if kind == "relative_rms_error":
            _, x = self.signal(m["run"], m["of"], m.get("window"))
            _, ref = self.signal(m["run"], m["ref"], m.get("window"))
            return float(np.sqrt(np.mean((x - ref) ** 2)) / np.sqrt(np.mean(ref ** 2)))
        if kind == "rms_difference":  # RMS of a signal's difference between two runs, over `per` (e.g. a noise level)
            _, x = self.signal(m["run"], m["of"], m.get("window"))
            _, y = self.signal(m["run2"], m["of"], m.get("window"))
            return float(np.sqrt(np.mean((x - y) ** 2)) / m.get("per", 1.0))
        if kind == "metric":
            return float(self.results[m["run"]].metrics[m["name"]])
        if kind == "finals":
            finals = [abs(float(self.signal(m["run"], v)[1][-1])) for v in m["of"]]
            if m["value"] == "list":
                return finals
            if m["value"] == "exponential_r2":
                return analysis.exponential_fit(m["x"], finals)[1]
            if m["value"] == "argmax_x":
                return float(m["x"][int(np.argmax(finals))])
            if m["value"] == "ratio_db":  # second over first
                return float(20.0 * np.log10(finals[1] / finals[0]))
            if m["value"] == "smallest_rise":  # > 0: rises monotonically in the order given
                return float(np.min(np.diff(finals)))
        if kind == "error_regression":
            # least-squares coefficient c of (of - ref) ~ c d(against)/dt, and the share of the error it explains
            t, x = self.signal(m["run"], m["of"], m.get("window"))
            _, ref = self.signal(m["run"], m["ref"], m.get("window"))
            _, w = self.signal(m["run"], m["against"], m.get("window"))
            rate = np.gradient(w, t)
            err = x - ref
            c = float(rate @ err / (rate @ rate))
            explained = 1.0 - float(np.sum((err - c * rate) ** 2) / np.sum(err ** 2))
            return {"coefficient": c, "explained": explained}[m["value"]]
        if kind == "accuracy":
            for run, rec, h, rel, mx in self.accuracy:
                if run == m["run"] and rec == m["signal"]:
                    return rel
            if self.quick:
                return None
        raise ScenarioError("claims", f"unknown measure {m}")

    def judge(self):
        for c in self.spec.get("claims", []):
            value = self.measure(c["measure"])
            exp = c["expect"]
            if value is None:
                self.claims.append({"paper": c["paper"], "measured": "not measured (--quick)", "verdict": "skipped",
                                    "note": c.get("note", ""), "value": None})
                continue
            if isinstance(value, list):
                ok = None
            elif "between" in exp:
                ok = exp["between"][0] <= value <= exp["between"][1]
            elif "below" in exp:
                ok = value < exp["below"]
            elif "above" in exp:
                ok = value > exp["above"]
            else:
                ok = None
            fmt = c.get("format", "{:.4g}")
            text = ", ".join(fmt.format(v) for v in value) if isinstance(value, list) else fmt.format(value)
            verdict = {True: "reproduced", False: "not reproduced", None: "shown"}[ok]
            self.claims.append({"paper": c["paper"], "measured": text, "verdict": verdict,
                                "note": c.get("note", ""), "value": value})

    # --- output ---------------------------------------------------------------------------------------
    def figures(self, out):
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        made = []
        for fig_spec in self.spec.get("figures", []):
            panels = fig_spec.get("panels") or [fig_spec]
            fig, axes = plt.subplots(len(panels), 1, figsize=(8, 2.4 * len(panels) + 0.6), squeeze=False)
            for ax, p in zip(axes[:, 0], panels):
                if p.get("kind") == "transfer":
                    # analytic curves first, wide and pale, so the co-simulated ones stay visible on top
                    for i, a in enumerate(p.get("analytic", [])):
                        f = np.logspace(np.log10(p["band"][0]), np.log10(p["band"][1]), 400)
                        ax.semilogx(f, analysis.db(call(a["function"], freqs_hz=f, **a.get("args", {}))),
                                    color=f"C{i}", lw=5, alpha=0.3, label=a["label"])
                    for i, c in enumerate(p["curves"]):
                        f, H = analysis.band(*self.transfer({"run": c.get("run", p["run"]), **c}), *p["band"])
                        ax.semilogx(f, analysis.db(H), color=f"C{i}", label=c["label"], lw=1.0)
                    ax.set_xlabel("frequency [Hz]")
                else:
                    for i, v in enumerate(p["y"]):
                        run, name = (v.get("run", p["run"]), v["of"]) if isinstance(v, dict) else (p["run"], v)
                        label = v.get("label", name) if isinstance(v, dict) else p.get("labels", {}).get(v, v)
                        t, x = self.signal(run, name, p.get("window"))
                        style = LINE_STYLES[i % len(LINE_STYLES)] if p.get("overlay") else "-"
                        ax.plot(t, x, style, lw=1.6 if i == 0 and p.get("overlay") else 0.9, label=label)
                    ax.set_xlabel("time [s]")
                ax.set_title(p.get("title", ""), fontsize=9)
                ax.set_ylabel(p.get("ylabel", ""))
                ax.grid(True, alpha=0.3)
                if p.get("legend") == "outside":  # right of the axes: covers no curve
                    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
                else:
                    ax.legend(fontsize=7, loc=p.get("legend", "best"))
            fig.tight_layout()
            path = out / fig_spec["file"]
            fig.savefig(path, dpi=110)
            plt.close(fig)
            made.append((fig_spec.get("caption", fig_spec["file"]), fig_spec["file"]))
        return made

    def orders(self):
        """Measured order of each convergence row against the previous row of its study (None for the first)."""
        out, previous = [], None
        for run, sig, alg, order, h, rel, *_ in self.convergence:
            key = (run, sig, alg, order)
            if previous and previous[0] == key:
                out.append(math.log(previous[2] / rel) / math.log(previous[1] / h) if rel > 0 else math.nan)
            else:
                out.append(None)
            previous = (key, h, rel)
        return out

    def markdown(self, figures):
        s = self.spec
        lines = [f"# {s['title']}", "", s.get("intro", "").strip(), "", "## Claims", "",
                 "| paper | measured through the co-simulation | verdict | note |", "|---|---|---|---|"]
        for c in self.claims:
            lines.append(f"| {c['paper']} | {c['measured']} | {c['verdict']} | {c['note']} |")
        functions = sorted({r["function"].partition(":")[0] for r in self.spec.get("references", [])})
        lines += ["", "## Accuracy against the reference" + (f" (`{'`, `'.join(functions)}`)" if functions else ""), "",
                  "Errors are relative: RMS error / RMS of the reference, max error / max of the reference.", "",
                  "| run | signal | step [ms] | RMS error | max error |", "|---|---|---|---|---|"]
        for run, rec, h, rel, mx in self.accuracy:
            lines.append(f"| {run} | {rec} | {1000 * h:g} | {_percent(rel)} | {_percent(mx)} |")
        if self.convergence:
            lines += ["", "## Convergence as the step halves", "",
                      "Input derivatives 0: inputs held over each step; 1: order-1 input derivatives; "
                      "3: each input the cubic through its source's values and derivatives at both ends of "
                      "the step, the loops iterated (docs/cosim.md). Errors on the run's communication "
                      "points; measured order: "
                      "log(e(previous step) / e(step)) / log(previous step / step).", "",
                      "| run | signal | algorithm | input derivatives | step [ms] | RMS error | max error | "
                      "measured order | note |", "|---|---|---|---|---|---|---|---|---|"]
            for (run, sig, alg, order, h, rel, mx, note), slope in zip(self.convergence, self.orders()):
                cell = "failed" if math.isnan(rel) else f"{100 * rel:.5f} %"
                cellm = "" if math.isnan(mx) else f"{100 * mx:.5f} %"
                cells = "" if slope is None or math.isnan(slope) else f"{slope:.2f}"
                lines.append(f"| {run} | {sig} | {alg} | {order} | {1000 * h:g} | {cell} | {cellm} | {cells} | "
                             f"{note} |")
        if s.get("accuracy_notes"):
            lines += ["", s["accuracy_notes"].strip()]
        lines += ["", "## Figures", ""]
        for caption, file in figures:
            lines += [f"![{caption}]({file})", "", f"*{caption}*", ""]
        lines += ["## Runs", "", "Wall time: checks, FMU loading, the run and its metrics; the stepping loop alone "
                  "in the next column.", "",
                  "| run | scenario | steps | wall time [s] | stepping loop [s] |", "|---|---|---|---|---|"]
        for name, r in self.results.items():
            lines.append(f"| {name} | {self.spec['runs'][name]['scenario']} | {r.steps} | {self.wall[name]:.2f} | "
                         f"{r.loop_time:.2f} |")
        return "\n".join(lines) + "\n"

    def write(self, out):
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        figures = self.figures(out)
        (out / "report.md").write_text(self.markdown(figures))
        data = {"claims": [{k: v for k, v in c.items()} for c in self.claims],
                "accuracy": [dict(zip(("run", "signal", "step", "rms_rel", "max_rel"), a)) for a in self.accuracy],
                "convergence": [dict(zip(("run", "signal", "algorithm", "input_derivatives", "step", "rms_rel",
                                          "max_rel", "note", "order"), (*c, o)))
                                for c, o in zip(self.convergence, self.orders())]}
        (out / "report.json").write_text(json.dumps(data, indent=2, default=float))
        return out / "report.md"


def _percent(fraction):
    """'0.185 %', or two significant digits below 0.001 % ('5.8e-06 %')."""
    return f"{100 * fraction:.3f} %" if abs(fraction) >= 1e-5 else f"{100 * fraction:.2g} %"


def make_report(spec=DEFAULT_SPEC, out="report", quick=False, log=print):
    """Run everything the spec names and write report.md, report.json and the figures into ``out``."""
    t0 = time.perf_counter()
    rep = Report(spec, quick, log)
    log("running scenarios")
    rep.run_all()
    log("comparing with the monolithic reference")
    rep.compare_references()
    rep.judge()
    path = rep.write(out)
    log(f"report: {path} ({time.perf_counter() - t0:.1f} s in total)")
    return rep
