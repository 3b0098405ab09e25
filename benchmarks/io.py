"""Atomic file writes for results: a crash never leaves half a file.

Every writer goes through :func:`catmouse.data.atomic.write_bytes_atomic`: a temporary file in the
target's folder, flushed, fsynced and renamed over the target, so a reader sees the old file or
the new one, never a mix. The text, JSON and npz writers are catmouse's; figures are written here.
"""

from __future__ import annotations

import io
from pathlib import Path

from catmouse.data.atomic import write_bytes_atomic, write_json_atomic, write_npz_atomic, write_text_atomic

__all__ = ["write_bytes_atomic", "write_text_atomic", "write_json_atomic", "write_npz_atomic",
           "write_figure_atomic", "REFERENCE", "SCRATCH", "check_output"]

REFERENCE = Path(__file__).resolve().parents[1] / "results"
"""The committed reference results. Only a command given ``--reference`` writes here."""
SCRATCH = Path("runs")
"""Where the benchmark commands write by default (ignored by git)."""


def check_output(path, reference: bool, option: str = "--out", folder: bool = True) -> Path:
    """`path` as an output of a benchmark command, checked: inside ``results/`` only with
    `reference` (``--reference``), and a folder (or a file, with ``folder=False``) where it
    exists, under a folder. Raises ``ValueError`` naming the option and the path."""
    path = Path(path)
    full = path.resolve()
    inside = full == REFERENCE or REFERENCE in full.parents
    if inside and not reference:
        raise ValueError(f"{option} {path}: that is inside results/, the committed reference results; "
                         "pass --reference to rewrite them, or write elsewhere (the default is runs/)")
    if folder and full.exists() and not full.is_dir():
        raise ValueError(f"{option} {path}: is a file, not a folder")
    if not folder and full.is_dir():
        raise ValueError(f"{option} {path}: is a folder, not a file")
    for parent in (full if folder else full.parent, *full.parents):
        if parent.exists():
            if not parent.is_dir():
                raise ValueError(f"{option} {path}: {parent} is a file, not a folder")
            break
    return path


def add_json_output(ap, reference_json) -> None:
    """A benchmark's ``--json`` (where to write its figures) and ``--reference`` options;
    `reference_json` is the committed file, inside ``results/``."""
    path = Path(reference_json)
    if path.is_absolute() and REFERENCE in path.parents:
        reference_json = path.relative_to(REFERENCE.parent)
    ap.add_argument("--json", help="also write the figures to this JSON file")
    ap.add_argument("--reference", action="store_true",
                    help=f"allow --json inside results/ (the committed figures: --json {reference_json})")


def checked_json_output(ap, args):
    """``args.json`` checked by :func:`check_output` (``ap.error`` names what is wrong)."""
    if args.json:
        try:
            check_output(args.json, args.reference, "--json", folder=False)
        except ValueError as e:
            ap.error(str(e))
    return args.json


def write_figure_atomic(path, fig, **savefig_kw) -> Path:
    """A matplotlib figure saved (format from the suffix) to `path`, atomically."""
    path = Path(path)
    buf = io.BytesIO()
    fig.savefig(buf, format=path.suffix.lstrip(".") or "png", **savefig_kw)
    return write_bytes_atomic(path, buf.getvalue())
