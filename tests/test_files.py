"""grip.files: file hashes against hashlib on the bytes, atomic writes that leave old or new, never half."""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest

from grip.files import (
    atomic_path,
    atomic_write_bytes,
    partial_path,
    portable_path,
    sha256_file,
    stale_partials,
    write_json,
    write_npz,
)


def test_sha256_file_is_hashlib_of_the_bytes(tmp_path: Path) -> None:
    data = os.urandom(3 << 20) + b"tail"  # over several read blocks
    path = tmp_path / "blob.bin"
    path.write_bytes(data)
    assert sha256_file(path) == hashlib.sha256(data).hexdigest()
    assert sha256_file(path, chars=16) == hashlib.sha256(data).hexdigest()[:16]


def test_atomic_path_keeps_the_old_file_on_failure(tmp_path: Path) -> None:
    path = tmp_path / "out" / "seq.h5"
    atomic_write_bytes(path, b"old")
    with pytest.raises(RuntimeError), atomic_path(path) as tmp:
        assert tmp.parent == path.parent and tmp.suffix == ".h5" and tmp.name.startswith(".")
        tmp.write_bytes(b"half")
        raise RuntimeError("killed")
    assert path.read_bytes() == b"old"
    assert sorted(p.name for p in path.parent.iterdir()) == ["seq.h5"]


def test_atomic_path_gives_the_usual_file_mode(tmp_path: Path) -> None:
    plain = tmp_path / "plain.bin"
    plain.write_bytes(b"x")
    with atomic_path(tmp_path / "atomic.bin") as tmp:
        tmp.write_bytes(b"x")
    assert (tmp_path / "atomic.bin").stat().st_mode == plain.stat().st_mode


@pytest.mark.parametrize("compressed", [True, False])
def test_write_npz_reads_back_with_numpy_and_carries_no_clock(tmp_path: Path, compressed: bool) -> None:
    arrays = {"a": np.arange(12.0).reshape(3, 4), "b": np.array("text"), "c": np.zeros((0, 2), np.int8)}
    path = write_npz(tmp_path / "x.npz", arrays, compressed=compressed)
    with np.load(path, allow_pickle=False) as back:
        assert list(back.files) == ["a", "b", "c"]
        for key, value in arrays.items():
            assert back[key].dtype == value.dtype and np.array_equal(back[key], value)
    with zipfile.ZipFile(path) as archive:
        assert {info.date_time for info in archive.infolist()} == {(1980, 1, 1, 0, 0, 0)}
        want = zipfile.ZIP_DEFLATED if compressed else zipfile.ZIP_STORED
        assert {info.compress_type for info in archive.infolist()} == {want}
    os.utime(path, (0, 0))  # another time of writing, another folder: the same bytes
    assert write_npz(tmp_path / "other" / "x.npz", arrays, compressed=compressed).read_bytes() == path.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other", "x.npz"]


def test_write_npz_refuses_object_arrays_unless_asked(tmp_path: Path) -> None:
    holder = np.empty((), dtype=object)
    holder[()] = {"k": 1}
    with pytest.raises(ValueError):
        write_npz(tmp_path / "x.npz", {"a": holder})
    assert list(tmp_path.iterdir()) == []
    write_npz(tmp_path / "x.npz", {"a": holder}, allow_pickle=True)
    with np.load(tmp_path / "x.npz", allow_pickle=True) as back:
        assert back["a"][()] == {"k": 1}


def test_write_json_and_portable_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = write_json(tmp_path / "a" / "s.json", {"x": [1, 2]})
    assert json.loads(path.read_text()) == {"x": [1, 2]} and path.read_text().endswith("\n")
    monkeypatch.chdir(tmp_path)
    assert portable_path(tmp_path / "a" / "s.json") == "a/s.json"
    assert portable_path("a/../a/s.json") == "a/s.json"
    assert portable_path(tmp_path.parent / "elsewhere") == (tmp_path.parent / "elsewhere").as_posix()
    assert (
        portable_path(tmp_path.parent / "x" / "m.ply", tmp_path / "a") == (tmp_path.parent / "x" / "m.ply").as_posix()
    )
    assert portable_path(tmp_path / "a" / "m.ply", tmp_path / "b") == "../a/m.ply"  # both inside
    outside = tmp_path.parent
    assert portable_path(outside / "p" / "m.ply", outside / "q") == "../p/m.ply"  # both outside: fixed relation


def test_stale_partials_are_this_files_own_whatever_the_process(tmp_path: Path) -> None:
    """A killed writer's partial of ``a.mp4`` is found (any pid), never another file's (``a.b.mp4``, ``a.json``)."""
    target = tmp_path / "a.mp4"
    mine = partial_path(target)
    assert mine.parent == tmp_path and mine.name.startswith(".a.") and mine.suffix == ".mp4"
    other_pid = tmp_path / ".a.99999-0123abcd.tmp.mp4"
    others = [partial_path(tmp_path / "a.b.mp4"), partial_path(tmp_path / "a.json"), tmp_path / ".a.mp4.keep"]
    for path in (mine, other_pid, *others):
        path.write_bytes(b"partial")
    assert stale_partials(target) == sorted([mine, other_pid])
    assert stale_partials(tmp_path / "missing" / "a.mp4") == []
