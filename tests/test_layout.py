"""The master's layout, as docs/cosim.md describes it: small files, and one stepping loop."""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COSIM = ROOT / "cosim"
MOST_LINES = 500
# what only the one loop driver (cosim/execution.py) makes: the timed events it applies, the progress it reports,
# the Stopped it ends with
LOOP_PARTS = {"TimedEvents", "Progress", "Stopped"}


def sources():
    return sorted(p for suffix in ("*.py", "*.c", "*.h") for p in COSIM.rglob(suffix) if "build" not in p.parts)


def test_no_source_file_of_the_master_is_over_500_lines():
    long = {str(p.relative_to(ROOT)): n for p in sources() if (n := len(p.read_text().splitlines())) > MOST_LINES}
    assert not long, f"over {MOST_LINES} lines: {long}"
    assert len(sources()) > 40   # the glob found the package


def _called(call):
    """The name a call calls: f(...) and module.f(...) alike."""
    return call.func.id if isinstance(call.func, ast.Name) else getattr(call.func, "attr", None)


def test_only_the_execution_drives_the_ticks():
    """A second loop driver would make its own timed events, progress or Stopped: none outside execution.py (the
    applications in cosim/apps/ are not the core; the command line has a progress printer of its own)."""
    makers = {}
    for path in COSIM.rglob("*.py"):
        if "apps" in path.parts or path.name == "execution.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and _called(node) in LOOP_PARTS:
                makers.setdefault(_called(node), []).append(f"{path.relative_to(COSIM.parent)}:{node.lineno}")
    assert not makers, f"loop parts made outside cosim/execution.py: {makers}"
    execution = ast.parse((COSIM / "execution.py").read_text())
    made = {_called(n) for n in ast.walk(execution) if isinstance(n, ast.Call)}
    assert LOOP_PARTS <= made
