"""Atomic file writes for results: a crash never leaves half a file.

Every writer goes through :func:`catmouse.data.atomic.write_bytes_atomic`: a temporary file in the
target's folder, flushed, fsynced and renamed over the target, so a reader sees the old file or
the new one, never a mix.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from catmouse.data.atomic import write_bytes_atomic

__all__ = ["write_bytes_atomic", "write_text_atomic", "write_json_atomic", "write_npz_atomic", "write_figure_atomic"]


def write_text_atomic(path, text: str) -> Path:
    return write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path, obj) -> Path:
    return write_text_atomic(path, json.dumps(obj, indent=2, sort_keys=True, default=str) + "\n")


def write_npz_atomic(path, **arrays) -> Path:
    """``np.savez_compressed`` to `path`, atomically."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return write_bytes_atomic(path, buf.getvalue())


def write_figure_atomic(path, fig, **savefig_kw) -> Path:
    """A matplotlib figure saved (format from the suffix) to `path`, atomically."""
    path = Path(path)
    buf = io.BytesIO()
    fig.savefig(buf, format=path.suffix.lstrip(".") or "png", **savefig_kw)
    return write_bytes_atomic(path, buf.getvalue())
