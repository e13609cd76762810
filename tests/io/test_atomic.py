"""Atomic writes: the target holds the old file or the new one, never a mix, and no temporary
file is left behind."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from stages.io.atomic import atomic_path, write_bytes, write_text


class Boom(RuntimeError):
    pass


def _leftovers(folder: Path) -> list[str]:
    """Every file in ``folder`` that looks like one of atomic_path's temporaries."""
    return sorted(f.name for f in folder.iterdir() if f.name.endswith(".tmp"))


def test_bytes_round_trip_and_parents_are_made(tmp_path):
    data = bytes(range(256)) * 41  # every byte value, ~10 kB
    target = tmp_path / "a" / "b" / "blob.bin"
    assert write_bytes(target, data) == target
    assert target.read_bytes() == data
    assert os.listdir(target.parent) == ["blob.bin"]


def test_text_is_written_as_utf8(tmp_path):
    text = "grasp \u00b5m \u2014 \u6293\u53d6\n\tline 2\n"
    target = write_text(str(tmp_path / "note.txt"), text)
    assert isinstance(target, Path)
    assert target.read_bytes() == text.encode("utf-8")
    assert target.read_text(encoding="utf-8") == text


def test_a_write_replaces_the_whole_file(tmp_path):
    target = tmp_path / "results.csv"
    target.write_text("old content that is longer than the new one\n" * 100)
    write_text(target, "new\n")
    assert target.read_text() == "new\n"  # no tail of the old file
    assert _leftovers(tmp_path) == []


def test_the_temporary_is_a_hidden_sibling_and_readers_see_the_old_file_meanwhile(tmp_path):
    target = tmp_path / "model.pt"
    target.write_bytes(b"old")
    with atomic_path(target) as tmp:
        assert tmp.parent == target.parent  # same file system: the rename is atomic
        assert tmp.name.startswith(".model.pt.") and tmp.name.endswith(".tmp")
        assert tmp.exists() and tmp != target
        tmp.write_bytes(b"new, half written")
        assert target.read_bytes() == b"old"
    assert target.read_bytes() == b"new, half written"
    assert not tmp.exists()
    assert _leftovers(tmp_path) == []


def test_an_exception_keeps_the_old_file_and_removes_the_temporary(tmp_path):
    target = tmp_path / "grasps.h5"
    target.write_bytes(b"the previous, complete file")
    with pytest.raises(Boom), atomic_path(target) as tmp:
        tmp.write_bytes(b"a partial wr")
        raise Boom("interrupted mid-write")
    assert target.read_bytes() == b"the previous, complete file"
    assert not tmp.exists()
    assert sorted(os.listdir(tmp_path)) == ["grasps.h5"]


def test_an_exception_before_the_first_write_leaves_no_file(tmp_path):
    target = tmp_path / "new" / "metrics.json"
    with pytest.raises(KeyboardInterrupt), atomic_path(target):
        raise KeyboardInterrupt  # not an Exception: the temporary still goes
    assert not target.exists()
    assert os.listdir(target.parent) == []


def test_the_body_may_replace_the_temporary_itself(tmp_path):
    """Writers that create their file anew (h5py, savefig) remove and recreate the path."""
    target = tmp_path / "plot.png"
    with atomic_path(target) as tmp:
        tmp.unlink()
        tmp.write_bytes(b"png")
    assert target.read_bytes() == b"png"
    assert _leftovers(tmp_path) == []


def test_concurrent_writers_get_their_own_temporaries(tmp_path):
    target = tmp_path / "manifest.json"
    with atomic_path(target) as first, atomic_path(target) as second:
        assert first != second
        first.write_text("first")
        second.write_text("second")
    # the outer context finishes last: its file wins, whole
    assert target.read_text() == "first"
    assert _leftovers(tmp_path) == []


def test_the_file_gets_the_permissions_of_an_ordinary_write(tmp_path):
    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    atomic = write_text(tmp_path / "atomic.txt", "x")
    assert stat.S_IMODE(atomic.stat().st_mode) == stat.S_IMODE(plain.stat().st_mode)
