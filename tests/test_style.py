"""No line of a tracked ``.py`` file is over 110 characters (issue 23, the house's line length), except
in the files of :data:`STILL_LONG`, which are wrapped once their current work lands. The set only
shrinks: a file in it with no long line left fails the test until it is removed from the set."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LIMIT = 110
"""The longest line allowed, in characters (``str`` length of the line without its newline)."""

STILL_LONG = frozenset({
    "catmouse/behaviours/population.py",  # markdown table rows in the module docstring
    "catmouse/tasks.py",  # markdown table rows in the module docstring
})
"""Files (paths relative to the repository root) still allowed lines over :data:`LIMIT`."""


def long_lines(path: Path, limit: int = LIMIT) -> list[int]:
    """The 1-based numbers of the lines of ``path`` (UTF-8) longer than ``limit`` characters."""
    with open(path, encoding="utf-8") as f:
        return [k for k, line in enumerate(f, 1) if len(line.rstrip("\r\n")) > limit]


def tracked_python_files() -> list[str]:
    """The ``.py`` files git tracks (paths relative to the root); outside a git checkout, every ``.py``
    file under the root but those of virtual environments and caches."""
    try:
        out = subprocess.run(["git", "ls-files", "*.py"], cwd=ROOT, capture_output=True, text=True,
                             check=True, timeout=60).stdout
    except (OSError, subprocess.CalledProcessError):
        skip = {".venv", "venv", ".git", "build", "dist", "__pycache__"}
        return sorted(p.relative_to(ROOT).as_posix() for p in ROOT.rglob("*.py")
                      if not skip & set(p.relative_to(ROOT).parts))
    return sorted(f for f in out.splitlines() if (ROOT / f).is_file())


def test_long_lines_counts_characters_not_bytes(tmp_path):
    p = tmp_path / "x.py"
    p.write_text("a" * 110 + "\n" + "é" * 110 + "\r\n" + "b" * 111 + "\n" + "# " + "–" * 109 + "\n",
                 encoding="utf-8")
    assert long_lines(p) == [3, 4]
    assert long_lines(p, limit=111) == []
    assert long_lines(p, limit=109) == [1, 2, 3, 4]


def test_the_listing_finds_this_file_and_the_package():
    files = tracked_python_files()
    assert "tests/test_golden.py" in files and "catmouse/env.py" in files
    assert not [f for f in files if not f.endswith(".py")]


def test_no_line_over_the_limit_outside_still_long():
    offenders = {f: lines for f in tracked_python_files() if f not in STILL_LONG
                 for lines in [long_lines(ROOT / f)] if lines}
    assert not offenders, (
        f"lines over {LIMIT} characters (file: line numbers): "
        + "; ".join(f"{f}: {', '.join(map(str, lines[:10]))}" for f, lines in sorted(offenders.items())))


@pytest.mark.parametrize("path", sorted(STILL_LONG))
def test_still_long_only_shrinks(path):
    assert (ROOT / path).is_file(), f"{path} is gone: remove it from STILL_LONG"
    assert long_lines(ROOT / path), (f"{path} has no line over {LIMIT} characters now: remove it from "
                                     "STILL_LONG")
