"""The old module paths (one table, catmouse/_moved.py) import, warn once, and are the new module
itself; nothing in the repo still uses one."""

import importlib
import re
import sys
import warnings
from pathlib import Path

import pytest

import catmouse
from catmouse._moved import MOVED

ROOT = Path(__file__).resolve().parents[1]


def _forget(monkeypatch, old):
    """Make `old` unimported again (restored after the test): drop it from sys.modules and from its
    parent package."""
    parent_name, _, child = old.rpartition(".")
    monkeypatch.delitem(sys.modules, old, raising=False)
    parent = importlib.import_module(parent_name)
    if child in vars(parent):
        monkeypatch.delattr(parent, child)


@pytest.mark.parametrize("old", sorted(MOVED))
def test_an_old_path_imports_warns_once_and_is_the_new_module(old, monkeypatch):
    new = importlib.import_module(MOVED[old])
    _forget(monkeypatch, old)
    with pytest.warns(DeprecationWarning) as caught:
        module = importlib.import_module(old)
    assert [str(w.message) for w in caught] == [
        f"{old} moved to {MOVED[old]}; import it from there (the old path goes in the next release)"]
    assert module is new and sys.modules[old] is new
    assert module.__name__ == MOVED[old] and module.__spec__.name == MOVED[old]  # its own spec is kept
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert importlib.import_module(old) is new  # once: the second import does not warn


def test_the_from_form_and_its_classes_are_the_same(monkeypatch):
    from catmouse.core.config import EnvConfig
    _forget(monkeypatch, "catmouse.config")
    with pytest.warns(DeprecationWarning, match="catmouse.config moved to catmouse.core.config"):
        from catmouse import config
    assert config.EnvConfig is EnvConfig and isinstance(config.EnvConfig(), EnvConfig)
    import pickle
    assert pickle.loads(pickle.dumps(config.EnvConfig(max_cycles=7))) == EnvConfig(max_cycles=7)


def test_every_old_path_has_its_new_module_and_no_file():
    for old, new in MOVED.items():
        assert importlib.util.find_spec(new).origin.startswith(str(ROOT / "catmouse"))
        assert not ROOT.joinpath(*old.split(".")).with_suffix(".py").exists(), old


OLD = re.compile(r"\bcatmouse\.(" + "|".join(re.escape(o.split(".", 1)[1]) for o in MOVED) + r")\b(?!\.py)")


@pytest.mark.parametrize("pkg", ["catmouse", "agents", "benchmarks", "tests", "docs"])
def test_nothing_in_the_repo_names_an_old_path(pkg):
    """Imports, docstrings, strings and docs use the new paths (README too). The exceptions: the
    table itself, the Q-table file format's name ("catmouse.qtable"), and this test."""
    files = sorted((ROOT / pkg).rglob("*.py")) + sorted((ROOT / pkg).rglob("*.md"))
    if pkg == "docs":
        files.append(ROOT / "README.md")
    skip = {ROOT / "catmouse" / "_moved.py", Path(__file__).resolve()}
    hits = []
    for path in files:
        if path in skip:
            continue
        for n, line in enumerate(path.read_text().splitlines(), 1):
            for m in OLD.finditer(line.replace('"catmouse.qtable"', "")):
                hits.append(f"{path.relative_to(ROOT)}:{n}: {m.group(0)}")
    assert hits == []
