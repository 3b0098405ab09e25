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
    r = subprocess.run([sys.executable, "-c", BLOCKS[k]], cwd=tmp_path, capture_output=True, text=True,
                       timeout=300, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin",
                                         "SDL_VIDEODRIVER": "dummy"})
    assert r.returncode == 0, r.stderr[-2000:]
    assert {p.name for p in tmp_path.iterdir()} <= {"runs"}  # nothing lands beside the user's files


def test_ci_runs_the_readmes_install_and_test_commands():
    """.ci/run installs as the README's test install line does and runs exactly its test command."""
    readme = (ROOT / "README.md").read_text()
    ci = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    (install,) = re.findall(r"```bash\npython3 -m venv \.venv && \. \.venv/bin/activate && "
                            r"(pip install torch==\S+ && pip install -e \"\.\[dev\]\") && python -m "
                            r"benchmarks\.run ",
                            readme)
    assert [c.replace("pip install -q ", "pip install ") for c in ci if c.startswith("pip install -q ")
            and "--upgrade pip" not in c] == install.split(" && ")
    assert "```bash\npython -m pytest -q\n```" in readme and ci[-1] == "python -m pytest -q"


def test_no_install_hint_names_the_unrelated_pypi_package():
    """'catmouse' on PyPI is another package: hints name catmouse-bench (or a clone's '.[extra]')."""
    files = [ROOT / "README.md", *(ROOT / "docs").glob("*.md"), *(ROOT / "catmouse").rglob("*.py"),
             *(ROOT / "agents").rglob("*.py"), *(ROOT / "benchmarks").rglob("*.py")]
    bad = [f"{p.relative_to(ROOT)}: {m}" for p in files
           for m in re.findall(r"pip install[^\n]*", p.read_text())
           if re.search(r"['\"\s]catmouse\[", m)]
    assert not bad
