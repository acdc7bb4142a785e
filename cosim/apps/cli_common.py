"""What the command line's commands share: the progress bar, the scenario argument (a file, a shipped
scenario's name, or an SSP archive), the --timeout and --isolate options, cleaning up an SSP import."""
import argparse
import re
import sys
import time as clock
from pathlib import Path

from ..errors import ScenarioError


class Progress:
    """A throttled one-line progress bar on stderr; silent when disabled or stderr is not a terminal."""

    def __init__(self, enabled=True, width=30, interval=0.1):
        self.enabled = enabled and sys.stderr.isatty()
        self.width = width
        self.interval = interval
        self.last = 0.0
        self.start = clock.perf_counter()

    def __call__(self, fraction, t):
        if not self.enabled:
            return
        now = clock.perf_counter()
        if now - self.last < self.interval and fraction < 1.0:
            return
        self.last = now
        filled = int(self.width * fraction)
        bar = "#" * filled + "." * (self.width - filled)
        sys.stderr.write(f"\r[{bar}] {fraction * 100:5.1f}%  t = {t:.3f} s  {now - self.start:.1f} s wall")
        if fraction >= 1.0:
            sys.stderr.write("\n")
        sys.stderr.flush()


def load_scenario_arg(args, more=()):
    """The scenario file (YAML or .ssp) of args with its --set overrides and then `more`; --timeout and --isolate
    (where the command has them) set run.timeout and every component's isolate."""
    from ..scenario import load_scenario, validate_data
    overrides = (getattr(args, "set", None) or []) + list(more)
    if getattr(args, "timeout", None) is not None:
        overrides.append(f"run.timeout={args.timeout!r}")
    args.scenario = scenario_file(args.scenario)
    if str(args.scenario).endswith(".ssp"):
        from .ssp_import import load_ssp
        scenario = load_ssp(args.scenario, overrides or None)
        for w in scenario.ssp_warnings:
            print(f"warning: {w}", file=sys.stderr)
        if not getattr(args, "quiet", False):
            for note in scenario.ssp_notes:
                print(f"note: {note}")
    else:
        scenario = load_scenario(args.scenario, overrides or None)
    if getattr(args, "isolate", False):
        for spec in scenario.data["components"].values():
            spec["isolate"] = True
        validate_data(scenario.data)
    return scenario


def scenario_file(text):
    """A scenario argument: a file, else the name of a shipped scenario (a registry's `scenarios` folder:
    `cosim run closed_loop_lqr` from any folder)."""
    path = Path(text)
    if path.exists() or path.suffix or len(path.parts) > 1:
        return text
    from .. import registry as registries
    found = registries.registry()
    folders = [p.scenarios_dir for p in (found.parts if found else []) if p.scenarios_dir]
    for folder in folders:
        if (Path(folder) / f"{text}.yaml").is_file():
            return str(Path(folder) / f"{text}.yaml")
    names = sorted(f.stem for folder in folders for f in Path(folder).glob("*.yaml")
                   if re.search(r"^components:", f.read_text(errors="replace"), re.M))   # not the report specs
    from ..errors import close_names
    raise ScenarioError("scenario", f"no file '{text}', and no shipped scenario of that name"
                        + (close_names(text, names) or f" (shipped: {', '.join(names)})" if names else ""))


def seconds(text):
    """--timeout: a number of seconds > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got '{text}'") from None
    from ..stopping import MAX_TIMEOUT
    if not 0 < value <= MAX_TIMEOUT:
        raise argparse.ArgumentTypeError(f"must be > 0 and <= {MAX_TIMEOUT:g} seconds, got {text}")
    return value


def add_reliability_options(p, what="the run"):
    p.add_argument("--timeout", type=seconds, metavar="SECONDS",
                   help=f"stop {what} after this many seconds of wall time (sets run.timeout)")
    p.add_argument("--isolate", action="store_true",
                   help="run every FMU in a worker process of its own: a crash is reported by name, a hang is "
                        "killed at the timeout, the rows so far are kept")


# run -------------------------------------------------------------------------------------------------------------


def remove_unpacked():
    """Remove what this process unpacked (SSP imports); python -m cosim also removes the extracted FMUs."""
    if "cosim.apps.ssp_import" in sys.modules:
        sys.modules["cosim.apps.ssp_import"].remove_unpacked()
