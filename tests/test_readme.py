"""The README's Python snippets each run on their own, in a fresh folder, and write only under runs/."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BLOCKS = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)


def test_the_readme_has_its_snippets():
    assert len(BLOCKS) >= 4


@pytest.mark.parametrize("k", range(len(BLOCKS)))
def test_a_readme_snippet_runs_on_its_own(tmp_path, k):
    r = subprocess.run([sys.executable, "-c", BLOCKS[k]], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                       env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "SDL_VIDEODRIVER": "dummy"})
    assert r.returncode == 0, r.stderr[-2000:]
    assert {p.name for p in tmp_path.iterdir()} <= {"runs"}  # nothing lands beside the user's files
