"""The design hook: the function a component entry (or the block registry) names, called with its args, and
its values applied as the components' parameters; results memoised on disk (cosim.memo)."""
import importlib
import math
import sys
from collections.abc import Mapping

from . import registry as registries
from .errors import ScenarioError, close_names
from .components import fmu_variable
from .memo import DesignMemo


def design_entries(data, components, base_dir):
    """[(key, component name, function, args)] of every design hook: the top-level `design:` entries (with
    apply_to), then each component's own `design:`, whose function defaults to the one the block registry
    declares for the component's block."""
    spec = data.get("design")
    specs = [] if not spec else spec if isinstance(spec, list) else [spec]
    entries = []
    for i, d in enumerate(specs):
        key = f"design[{i}]" if isinstance(spec, list) else "design"
        if d["apply_to"] not in components:
            raise ScenarioError(f"{key}.apply_to", f"unknown component '{d['apply_to']}'"
                                + close_names(d["apply_to"], components))
        entries.append((key, d["apply_to"], d["function"], d.get("args", {})))
    for name, comp_spec in data["components"].items():
        if "design" not in comp_spec:
            continue
        d, key, block = comp_spec["design"], f"components.{name}.design", components[name].block
        function = d.get("function")
        if function is None:
            project = registries.registry(base_dir) if block else None
            implementation = project.implementations.get(block) if project else None
            function = implementation.design_hook if implementation else None
            if function is None:
                whose = f"for block {block} " if block else ""
                raise ScenarioError(f"{key}.function", f"required: the block registry declares no design hook "
                                                       f"{whose}(implementations.<block>.design_hook)")
        entries.append((key, name, function, d.get("args", {})))
    return entries


def apply_design(entries, components, base_dir, notes):
    """Call the design hooks; returns {(component, FMU variable): (key, value)}. On a block component, a hook
    none of whose parameters the FMU has designs another implementation of the block (the one a swapped-out
    entry named): not applied, with a note. Elsewhere every returned name must be a parameter."""
    result = {}
    for key, name, function, args in entries:
        comp = components[name]
        values, memo = _hook_values(function, args, key, base_dir)
        if not isinstance(values, Mapping):
            raise ScenarioError(f"{key}.function", f"{function} returned {type(values).__name__}, "
                                                   f"expected a dict {{parameter: value}}")
        if comp.block and values and not any(comp.variable(n) in comp.info.variables
                                             for n in values if isinstance(n, str)):
            shown = ", ".join(list(values)[:3]) + (", ..." if len(values) > 3 else "")
            notes.append(f"{key}: {function} sets {len(values)} parameters ({shown}), none of which "
                         f"{comp.path.name} has: the design is for another implementation; not applied")
            continue
        checked = {}
        for name_, value in values.items():   # the same checks for a result from the memo
            where = f"{key}.function (returned '{name_}')"
            if not isinstance(name_, str):
                raise ScenarioError(where, f"parameter names must be strings, got {type(name_).__name__}")
            if hasattr(value, "item") and getattr(value, "size", 1) == 1:  # a numpy scalar or 1-element array
                value = value.item()
            if not isinstance(value, (bool, int, float, str)):
                raise ScenarioError(where, f"expected a number, string or boolean, got {type(value).__name__}"
                                           + (f" of shape {value.shape}" if hasattr(value, "shape") else ""))
            if isinstance(value, float) and not math.isfinite(value):
                raise ScenarioError(where, f"{value} is not a finite number")
            var = fmu_variable(comp, name_, where)
            result[(comp.name, var)] = (where, value)
            checked[name_] = value
        if memo is not None:
            memo.store(checked)
    return result


def _hook_values(function_name, args, key, base_dir):
    """(the hook's result, the DesignMemo to store it in, or None when it came from the memo)."""
    module_name, func_name = function_name.split(":")
    project = registries.registry(base_dir)
    paths = [str(p) for p in (project.python_path if project else [])] + [str(base_dir)]
    added = [p for p in dict.fromkeys(paths) if p not in sys.path]
    sys.path[:0] = added
    try:
        memo = DesignMemo(function_name, args)   # the source is found where the import would look
        values = memo.load()
        if values is not None:
            return values, None
        try:
            module = importlib.import_module(module_name)
        except Exception as e:
            raise ScenarioError(f"{key}.function", f"cannot import '{module_name}': {e}") from None
        function = getattr(module, func_name, None)
        if not callable(function):
            raise ScenarioError(f"{key}.function", f"'{module_name}' has no callable '{func_name}'")
        try:
            return function(**args), memo
        except ScenarioError:
            raise
        except (Exception, SystemExit) as e:  # a hook calling sys.exit() must not end the run silently
            raise ScenarioError(f"{key}.function", f"{function_name} raised {type(e).__name__}: {e}") from None
    finally:
        for p in added:
            sys.path.remove(p)


# --- connections, signals, events -----------------------------------------------------------------------------
