"""grip.files: file hashes against hashlib on the bytes, atomic writes that leave old or new, never half."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import pytest

from grip.files import atomic_path, atomic_write_bytes, sha256_file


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
