"""The cases of a sweep: the command line's --grid and --samples parsed, checked and combined into case
values (cosim.apps.sweep runs them)."""
import itertools
import math
import re

import numpy as np

from ..errors import ScenarioError
from ..scenario import parse_yaml

MAX_CASES = 10_000        # cases of one sweep (--max-cases)
DIST = re.compile(r"^\s*(uniform|normal|tolerance)\s*\(([^()]*)\)\s*$")
ARITY = {"uniform": 2, "normal": 2, "tolerance": 1}


# --- parsing the command line ------------------------------------------------------------------------------

def split_values(text):
    """'1,2,[3,4]' -> ['1', '2', '[3,4]']: commas inside brackets belong to the value."""
    parts, depth, current = [], 0, ""
    for ch in text:
        if ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        if ch == "," and depth == 0:
            parts.append(current)
            current = ""
        else:
            current += ch
    parts.append(current)
    return [p.strip() for p in parts]


def parse_grid(items):
    """['KEY=V1,V2', ...] -> [(KEY, [values])] in the order given; a key given twice is refused."""
    grid = []
    for text in items or []:
        key, sep, values = text.partition("=")
        if not sep or not key.strip() or not values.strip():
            raise ScenarioError("--grid", f"expected KEY=V1,V2,..., got '{text}'")
        if key.strip() in [k for k, _ in grid]:
            raise ScenarioError(f"--grid {key.strip()}", "given twice; list all its values in one --grid")
        parsed = []
        for v in split_values(values):
            if not v:
                raise ScenarioError(f"--grid {key.strip()}", f"empty value in '{values}'")
            parsed.append(parse_yaml(v))
        grid.append((key.strip(), parsed))
    return grid


def parse_samples(items):
    """['N', 'KEY=DIST', ...] -> (N, [(KEY, kind, (numbers))])."""
    if not items:
        return 0, []
    try:
        count = int(items[0])
    except ValueError:
        raise ScenarioError("--samples", f"the first value must be the number of samples, got '{items[0]}'") from None
    if count < 1:
        raise ScenarioError("--samples", f"the number of samples must be >= 1, got {count}")
    if len(items) < 2:
        raise ScenarioError("--samples", "give at least one KEY=DIST after the number of samples")
    dists = []
    for text in items[1:]:
        key, sep, dist = text.partition("=")
        match = DIST.match(dist) if sep else None
        if not match:
            raise ScenarioError(f"--samples {key.strip() or text}", f"expected uniform(LO,HI), normal(MEAN,SD) or "
                                                                   f"tolerance(F), got '{dist or text}'")
        kind = match.group(1)
        try:
            numbers = tuple(float(x) for x in match.group(2).split(","))
        except ValueError:
            raise ScenarioError(f"--samples {key}", f"{kind}() takes numbers, got '{match.group(2)}'") from None
        if not all(math.isfinite(x) for x in numbers) or not math.isfinite(sum(abs(x) for x in numbers)):
            raise ScenarioError(f"--samples {key}", f"{kind}() takes finite numbers, got {match.group(2)}")
        if key.strip() in [k for k, _, _ in dists]:
            raise ScenarioError(f"--samples {key.strip()}", "given twice")
        if len(numbers) != ARITY[kind]:
            raise ScenarioError(f"--samples {key}", f"{kind}() takes {ARITY[kind]} number(s), got {len(numbers)}")
        if kind == "tolerance" and not 0.0 <= numbers[0] < 1.0:
            raise ScenarioError(f"--samples {key}", f"tolerance(F) needs 0 <= F < 1, got {numbers[0]}")
        if kind == "uniform" and not numbers[0] < numbers[1]:
            raise ScenarioError(f"--samples {key}", f"uniform(LO,HI) needs LO < HI, got {numbers}")
        if kind == "normal" and numbers[1] < 0.0:
            raise ScenarioError(f"--samples {key}", f"normal(MEAN,SD) needs SD >= 0, got {numbers[1]}")
        dists.append((key.strip(), kind, numbers))
    return count, dists


def _nominal(plan, key):
    """The value a 'components.C.parameters.V' / '.start.V' key has in the checked plan (else the FMU start)."""
    parts = key.split(".")
    if len(parts) < 4 or parts[0] != "components" or parts[2] not in ("parameters", "start"):
        raise ScenarioError(f"--samples {key}", "tolerance() applies to components.<name>.parameters.<var> or "
                                                ".start.<var> keys")
    name, section, var = parts[1], parts[2], ".".join(parts[3:])
    if name not in plan.components:
        raise ScenarioError(f"--samples {key}", f"unknown component '{name}'")
    comp = plan.components[name]
    var = comp.variable(var)
    if var not in comp.info.variables:
        raise ScenarioError(f"--samples {key}", f"no variable '{var}' in component '{name}'")
    value = getattr(comp, section).get(var, comp.info.variables[var].start)
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ScenarioError(f"--samples {key}", f"'{var}' has no numeric nominal value to scale") from None


def case_count(grid, count):
    """How many cases the grid and the samples give, without building them."""
    return math.prod(len(values) for _, values in grid) * max(count, 1)


def check_keys(grid, dists, overrides):
    """A key may be swept once, by --grid or --samples, and not also be set by --set."""
    grid_keys = {k for k, _ in grid}
    for key, _, _ in dists:
        if key in grid_keys:
            raise ScenarioError(f"--samples {key}", "is swept by --grid too")
    for key in overrides:
        if key in grid_keys or key in {k for k, _, _ in dists}:
            raise ScenarioError(f"--set {key}", "is swept too; leave it to --grid or --samples")


def check_count(grid, count, limit=MAX_CASES):
    n = case_count(grid, count)
    if n > limit:
        raise ScenarioError("--max-cases", f"the sweep has {n} cases, more than the limit {limit}; raise "
                                           f"--max-cases or sweep fewer values")
    return n


def check_seed(seed):
    if not 0 <= seed < 2 ** 63:
        raise ScenarioError("--seed", f"must be an integer from 0 to 2**63 - 1, got {seed}")


def make_cases(base_plan, grid, count, dists, seed=0):
    """[{key: value}] of every case: the grid product, each point with `count` draws (or none)."""
    check_seed(seed)
    rng = np.random.default_rng(seed)
    keys = [k for k, _ in grid]
    points = [dict(zip(keys, combo)) for combo in itertools.product(*[values for _, values in grid])] or [{}]
    nominal = {key: _nominal(base_plan, key) for key, kind, _ in dists if kind == "tolerance"}
    cases = []
    for point in points:
        for _ in range(count or 1):
            case = dict(point)
            for key, kind, numbers in (dists if count else []):
                if kind == "uniform":
                    case[key] = float(rng.uniform(*numbers))
                elif kind == "normal":
                    case[key] = float(rng.normal(*numbers))
                else:
                    case[key] = float(nominal[key] * rng.uniform(1.0 - numbers[0], 1.0 + numbers[0]))
            cases.append(case)
    return cases


