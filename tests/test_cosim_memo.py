"""The design-hook memo: hit, miss, invalidation on a source change, corrupt entries, validation, turned off;
a shipped scenario gives the same results from the memo without importing the hook's package."""
import importlib
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
from cosim_testkit import fixture_fmus  # noqa: E402

import cosim  # noqa: E402
from cosim.memo import DesignMemo, cache_dir  # noqa: E402

PACKAGE = "memo_hooks_a15"   # a package of the test's own, so that its import can be watched


@pytest.fixture
def hooks(tmp_path, monkeypatch):
    """A hook package in tmp_path whose hook counts its calls in calls.txt; the memo in tmp_path/cache."""
    monkeypatch.setenv("COSIM_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("COSIM_NO_CACHE", raising=False)
    package = tmp_path / PACKAGE
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "helpers.py").write_text("OFFSET = 0.25\n")
    (package / "design.py").write_text(textwrap.dedent(f"""
        from pathlib import Path
        from .helpers import OFFSET

        def gains(target, scale=1.0):
            calls = Path({str(tmp_path / "calls.txt")!r})
            calls.write_text(calls.read_text() + "x" if calls.exists() else "x")
            return {{"k": target * scale, "offset": OFFSET}}
    """))
    yield package
    for name in [m for m in sys.modules if m == PACKAGE or m.startswith(PACKAGE + ".")]:
        del sys.modules[name]


def _scenario(base_dir, **args):
    data = {"components": {"g": {"fmu": str(fixture_fmus()["gain"])}},
            "inputs": [{"to": "g.u", "type": "constant", "value": 2.0}],
            "design": {"function": f"{PACKAGE}.design:gains", "args": args or {"target": 1.5, "scale": 2.0},
                       "apply_to": "g"},
            "run": {"stop": 0.1, "step": 0.1}}
    return cosim.from_dict(data, base_dir=base_dir)


def _parameters(package, **args):
    """The hook's parameters in a fresh plan, with the package forgotten first (as in a new process)."""
    for name in [m for m in sys.modules if m == PACKAGE or m.startswith(PACKAGE + ".")]:
        del sys.modules[name]
    importlib.invalidate_caches()
    return cosim.validate(_scenario(package.parent, **args)).components["g"].parameters


def _calls(package):
    calls = package.parent / "calls.txt"
    return len(calls.read_text()) if calls.exists() else 0


def _entries(package):
    return sorted((package.parent / "cache" / "design").glob("*.json"))


def test_hit_imports_nothing_of_the_hook_package(hooks):
    assert _parameters(hooks) == {"k": 3.0, "offset": 0.25}
    assert _calls(hooks) == 1 and len(_entries(hooks)) == 1
    assert PACKAGE in sys.modules
    assert _parameters(hooks) == {"k": 3.0, "offset": 0.25}
    assert _calls(hooks) == 1                                   # from the memo
    assert not [m for m in sys.modules if m.startswith(PACKAGE)]  # and without importing the package
    entry = json.loads(_entries(hooks)[0].read_text())
    assert entry["values"] == {"k": 3.0, "offset": 0.25}
    assert entry["key"]["function"] == f"{PACKAGE}.design:gains"
    assert entry["key"]["args"] == '{"scale":2.0,"target":1.5}'


def test_other_arguments_miss(hooks):
    _parameters(hooks, target=1.5, scale=2.0)
    assert _parameters(hooks, scale=2.0, target=1.5) == {"k": 3.0, "offset": 0.25}   # canonical: key order
    assert _calls(hooks) == 1
    assert _parameters(hooks, target=1.5, scale=3.0) == {"k": 4.5, "offset": 0.25}
    assert _calls(hooks) == 2 and len(_entries(hooks)) == 2


def test_a_source_change_anywhere_in_the_package_misses(hooks):
    _parameters(hooks)
    (hooks / "helpers.py").write_text("OFFSET = 0.5  # changed\n")   # not the hook's own module
    assert _parameters(hooks) == {"k": 3.0, "offset": 0.5}
    assert _calls(hooks) == 2
    (hooks / "sub").mkdir()
    (hooks / "sub" / "more.py").write_text("X = 1\n")              # a new file in a subpackage
    _parameters(hooks)
    assert _calls(hooks) == 3
    _parameters(hooks)
    assert _calls(hooks) == 3


@pytest.mark.parametrize("content", ["", "{not json", '{"key": 1, "values": {}}', "[1, 2]", "\xff\xfe"])
def test_a_corrupt_entry_is_recomputed_and_replaced(hooks, content):
    _parameters(hooks)
    entry = _entries(hooks)[0]
    entry.write_bytes(content.encode("latin-1"))
    assert _parameters(hooks) == {"k": 3.0, "offset": 0.25}
    assert _calls(hooks) == 2
    assert json.loads(entry.read_text())["values"] == {"k": 3.0, "offset": 0.25}
    assert _parameters(hooks) == {"k": 3.0, "offset": 0.25} and _calls(hooks) == 2


def test_an_unreadable_entry_is_recomputed(hooks):
    _parameters(hooks)
    entry = _entries(hooks)[0]
    entry.unlink()
    entry.mkdir()   # unreadable even for root: open() fails (IsADirectoryError), and so does the rename
    assert _parameters(hooks) == {"k": 3.0, "offset": 0.25}
    assert _calls(hooks) == 2
    assert not list(entry.parent.glob(".tmp-*"))   # the failed write leaves no temporary file


def test_results_from_the_memo_are_checked_too(hooks):
    _parameters(hooks)
    entry = _entries(hooks)[0]
    stored = json.loads(entry.read_text())
    for values, message in [({"k": [1.0, 2.0]}, "design.function (returned 'k'): expected a number, string or "
                                                "boolean, got list"),
                            ({"k": 1e400}, "design.function (returned 'k'): inf is not a finite number"),
                            ({"no_such": 1.0}, "design.function (returned 'no_such'): ")]:
        stored["values"] = values
        entry.write_text(json.dumps(stored))
        with pytest.raises(cosim.ScenarioError) as e:
            _parameters(hooks)
        assert str(e.value).startswith(message), str(e.value)
    assert _calls(hooks) == 1


def test_turned_off(hooks, monkeypatch):
    monkeypatch.setenv("COSIM_NO_CACHE", "1")
    _parameters(hooks)
    _parameters(hooks)
    assert _calls(hooks) == 2 and not (hooks.parent / "cache").exists()
    monkeypatch.setenv("COSIM_NO_CACHE", "0")
    _parameters(hooks)
    _parameters(hooks)
    assert _calls(hooks) == 3


def test_an_unwritable_cache_folder_only_costs_the_memo(hooks, monkeypatch):
    blocker = hooks.parent / "file"
    blocker.write_text("")
    monkeypatch.setenv("COSIM_CACHE_DIR", str(blocker / "cache"))   # below a file: mkdir fails
    assert _parameters(hooks) == {"k": 3.0, "offset": 0.25}
    assert _parameters(hooks) == {"k": 3.0, "offset": 0.25}
    assert _calls(hooks) == 2


def test_what_is_not_memoized(tmp_path, monkeypatch):
    monkeypatch.setenv("COSIM_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("COSIM_NO_CACHE", raising=False)
    assert DesignMemo("no_such_package_a15.x:f", {}).key is None      # no source to hash
    assert DesignMemo("math:sqrt", {}).key is None                     # a built-in module has no .py file
    assert DesignMemo("json:dumps", {"x": {1, 2}}).key is None         # arguments that are not JSON
    assert DesignMemo("json:dumps", {"x": [1, 2]}).key is not None


def test_cache_folder(monkeypatch, tmp_path):
    monkeypatch.setenv("COSIM_CACHE_DIR", str(tmp_path / "c"))
    assert cache_dir() == tmp_path / "c"
    monkeypatch.delenv("COSIM_CACHE_DIR")
    if sys.platform.startswith("linux"):
        monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
        assert cache_dir() == tmp_path / "xdg" / "cosim"
        monkeypatch.delenv("XDG_CACHE_HOME")
        assert cache_dir() == Path.home() / ".cache" / "cosim"


def test_the_suite_never_uses_the_user_cache():
    assert Path(os.environ["COSIM_CACHE_DIR"]).name.startswith("cosim-test-cache-")


def test_a_shipped_scenario_from_the_memo_gives_the_same_results_without_scipy(tmp_path):
    # two fresh processes on one cache folder: the first designs the ECU (scipy), the second reads the memo
    code = textwrap.dedent("""
        import sys
        import cosim
        result = cosim.run("cosim/scenarios/torque_estimation.yaml", overrides={"run.stop": 0.5})
        cosim.write_results(result, sys.argv[1], plots=False)
        print(sorted({m.split(".")[0] for m in sys.modules} & {"scipy", "models"}))
    """)
    env = dict(os.environ, COSIM_CACHE_DIR=str(tmp_path / "cache"))
    env.pop("COSIM_NO_CACHE", None)
    root = Path(__file__).resolve().parents[1]
    seen = [subprocess.run([sys.executable, "-c", code, str(tmp_path / out)], cwd=root, env=env, check=True,
                           capture_output=True, text=True).stdout.strip() for out in ("miss", "hit")]
    assert seen == ["['models', 'scipy']", "[]"]
    assert (tmp_path / "hit" / "results.csv").read_bytes() == (tmp_path / "miss" / "results.csv").read_bytes()


def test_a_plain_module_hook_misses_when_a_sibling_changes(tmp_path, monkeypatch):
    """A hook that is a module beside its helpers (no package): every .py file of that folder is in the key."""
    from cosim.memo import source_hash
    folder = tmp_path / "plain"
    folder.mkdir()
    (folder / "plain_hook_a15.py").write_text("from plain_helper_a15 import OFFSET\n")
    (folder / "plain_helper_a15.py").write_text("OFFSET = 1.0\n")
    monkeypatch.syspath_prepend(str(folder))
    importlib.invalidate_caches()
    before = source_hash("plain_hook_a15")
    assert before is not None
    (folder / "plain_helper_a15.py").write_text("OFFSET = 2.0\n")
    assert source_hash("plain_hook_a15") != before
