"""Atomic writes: whole files with ordinary permissions, and nothing left behind on a failure."""

import stat

import pytest

from catmouse.data import atomic
from catmouse.data.atomic import write_bytes_atomic


def test_write_replaces_the_file_whole_with_the_usual_mode(tmp_path):
    p = write_bytes_atomic(tmp_path / "sub" / "a.json", b"old")
    write_bytes_atomic(p, b"new")
    assert p.read_bytes() == b"new"
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~atomic._UMASK
    assert [q.name for q in p.parent.iterdir()] == ["a.json"]


def test_a_failed_write_keeps_the_old_file_and_no_temporary(tmp_path):
    p = write_bytes_atomic(tmp_path / "a.bin", b"old")
    with pytest.raises(TypeError):
        write_bytes_atomic(p, "not bytes")
    assert p.read_bytes() == b"old"
    assert [q.name for q in tmp_path.iterdir()] == ["a.bin"]

