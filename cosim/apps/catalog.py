"""The block catalog: every block of the block registry as Markdown, from its contract and its implementation.

For each block: its ports (direction, unit, required, direct feedthrough, description), its profiles and their
acceptance requirements, and, where the registry declares one for the block's implementation, the design hook's
arguments (from its signature and the `Args:` section of its docstring). `python -m cosim blocks --out FILE`
writes it.
"""
import importlib
import inspect
import re
import sys

from .. import registry as registries
from ..blocks import load_contracts, profiles


def _hook_arguments(function_name, python_path):
    """[(name, default, text)] of a design hook, from its signature and its docstring's Args: section."""
    module_name, _, name = function_name.partition(":")
    added = [str(p) for p in python_path if str(p) not in sys.path]
    sys.path[:0] = added
    try:
        function = getattr(importlib.import_module(module_name), name)
    finally:
        for p in added:
            sys.path.remove(p)
    texts, current = {}, None
    doc = inspect.getdoc(function) or ""
    section = doc.split("Args:", 1)[1] if "Args:" in doc else ""
    for line in section.splitlines():
        match = re.match(r"^    (\w+): (.*)$", line)
        if match:
            current = match.group(1)
            texts[current] = match.group(2)
        elif current and line.startswith("        "):
            texts[current] += " " + line.strip()
        elif line.strip():
            break
    out = []
    for parameter in inspect.signature(function).parameters.values():
        if parameter.kind is parameter.VAR_KEYWORD:
            default = "-"
        else:
            default = "" if parameter.default is parameter.empty else _plain(parameter.default)
        out.append((parameter.name, default, texts.get(parameter.name, "")))
    return out


def _plain(value):
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_plain(v) for v in value) + "]"
    return f"{value:g}" if isinstance(value, float) else str(value)


def _cell(text):
    return str(text).replace("|", "\\|")


def catalog():
    """The catalog as Markdown text."""
    project = registries.required("blocks")
    folders = ", ".join(f"`{_rel(p.contracts_dir)}`" for p in project.parts)
    lines = ["# Blocks", "",
             f"Written by `python -m cosim blocks --out docs/blocks.md` from the contracts in {folders} and",
             "the block registry's implementations; a test checks it is current. Units are the contract's: every",
             "scenario, signal, event and recorded column of a block's port uses them, whatever the FMU's.", ""]
    for block, spec in sorted(load_contracts().items()):
        lines += [f"## {block}", "", spec.get("description", ""), ""]
        lines += [f"Communication step the certification cases use: {spec.get('step', '-')} s.", "",
                  "| port | direction | unit | required | depends directly on | description |",
                  "|---|---|---|---|---|---|"]
        for port in spec.get("inputs", []):
            lines.append(f"| {port['name']} | input | {port.get('unit', '')} | "
                         f"{'yes' if port.get('required') else 'no'} | | {_cell(port.get('description', ''))} |")
        for port in spec.get("outputs", []):
            lines.append(f"| {port['name']} | output | {port.get('unit', '')} | | "
                         f"{', '.join(port.get('depends_on') or []) or 'none (state only)'} | "
                         f"{_cell(port.get('description', ''))} |")
        lines.append("")
        known = profiles(spec)
        if "profiles" in spec:
            lines += ["Profiles (the sets of ports an FMU of the block may implement):", ""]
            for name, profile in known.items():
                entry = spec["profiles"][name]
                parent = (f" Extends `{entry['extends']}` (its ports, and its requirements with those below)."
                          if entry.get("extends") else "")
                lines.append(f"- `{name}`: {profile.description}.{parent} Outputs: {', '.join(profile.outputs)}; "
                             f"inputs: {', '.join(profile.inputs)}.")
                for r in entry.get("requirements") or []:
                    bounds = " and ".join(b for b in (f">= {r['min']}" if "min" in r else "",
                                                     f"<= {r['max']}" if "max" in r else "") if b)
                    lines.append(f"  - case `{r['case']}`, `{r['metric']}` {bounds} {r.get('unit', '')}".rstrip()
                                 + f": {r.get('description', '')}")
            lines.append("")
        implementation = project.implementations.get(block)
        if implementation and implementation.design_hook:
            lines += [f"Design hook of this project's {block} FMUs: `{implementation.design_hook}` "
                      f"(`components.X.design: {{args: {{...}}}}`).", "",
                      "| argument | default | meaning |", "|---|---|---|"]
            for name, default, text in _hook_arguments(implementation.design_hook, project.python_path):
                shown = f"**{name}" if default == "-" else name
                lines.append(f"| {shown} | {_cell(default)} | {_cell(text)} |")
            lines.append("")
        if implementation and (implementation.design_selector or implementation.sampling_parameter):
            extra = []
            if implementation.design_selector:
                extra.append(f"`{implementation.design_selector}` selects the design an equivalence case checks")
            if implementation.sampling_parameter:
                extra.append(f"`{implementation.sampling_parameter}` is set by the master from how it exchanges "
                             f"the component")
            lines += [f"Parameters of this project's {block} FMUs that the tools use: " + "; ".join(extra) + ".", ""]
    return "\n".join(lines).rstrip("\n") + "\n"


def _rel(path):
    from pathlib import Path
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)
