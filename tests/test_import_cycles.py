"""No import cycles among the modules of cosim/ and fmus/, counting the imports inside functions too.

A deferred import (inside a function) hides a cycle from Python at import time but not from the reader: the two
modules still need each other. The graph here has an edge A -> B for every `import` / `from ... import` anywhere
in A's source (relative imports resolved, `from pkg import mod` pointing at the module) that names a module of
these packages; a package's __init__ counts as a module of its own (importing cosim.x runs cosim/__init__ first,
but that is the package's doing, not an edge of x's).
"""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("cosim", "fmus")


def modules():
    """{dotted module name: source path} of every module of PACKAGES."""
    found = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path
    return found


def imports(name, path, known):
    """The modules of `known` that the module `name` (at `path`) imports anywhere in its source."""
    is_package = path.name == "__init__.py"
    package = name if is_package else name.rpartition(".")[0]
    targets = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                targets.add(alias.name)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module
            for alias in node.names:
                submodule = f"{stem}.{alias.name}"
                targets.add(submodule if submodule in known else stem)
    # `import a.b.c` names a.b.c; keep the deepest known module of each target
    resolved = set()
    for target in targets:
        while target and target not in known:
            target = target.rpartition(".")[0]
        if target and target != name:
            resolved.add(target)
    return resolved


def graph():
    known = modules()
    return {name: imports(name, path, known) for name, path in known.items()}


def cycles(edges):
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


def test_the_graph_sees_imports_inside_functions_and_relative_ones():
    edges = graph()
    assert len(edges) > 50                          # every module of both packages
    assert "cosim.errors" in edges["cosim.plan"]     # from .errors import ..., at the top
    assert "cosim.iteration" in edges["cosim.plan"]  # from . import iteration, inside build_plan
    assert "cosim.kernel" in edges["cosim.apps.cli"]  # from ..kernel import path, inside a function


def test_cycles_finds_a_cycle_through_a_deferred_import():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles_in_cosim_and_fmus():
    edges = graph()
    found = cycles(edges)
    shown = ["; ".join(f"{m} -> {', '.join(sorted(edges[m] & set(c)))}" for m in c) for c in found]
    assert not found, "import cycles:\n" + "\n".join(shown)


def test_the_core_never_imports_the_applications():
    """cosim/apps (command line, report, sweep, SSP, bench, certify) is built on the core, never the reverse; the
    package's __init__ is the public API and may offer an application's function; __main__ is the command line."""
    edges = graph()
    core = [name for name in edges if name.startswith("cosim.") and not name.startswith("cosim.apps")
            and name != "cosim.__main__"]
    assert len(core) > 30
    leaks = {name: sorted(t for t in edges[name] if t.startswith("cosim.apps")) for name in core}
    assert not {name: targets for name, targets in leaks.items() if targets}
