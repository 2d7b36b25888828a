"""Files: content hashes and atomic writes (the ground layer; standard library only).

Every stage writes its outputs through ``atomic_path`` so that a killed job leaves either the old
file or the new one, never half of one, and every file hash in grip is ``sha256_file``.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import secrets
from collections.abc import Iterator
from pathlib import Path

BLOCK = 1 << 20  # bytes read per update while hashing


def sha256_file(path: str | Path, chars: int | None = None) -> str:
    """sha256 of a file's bytes, hex; the first ``chars`` characters when given.

    ``chars=16`` is what the sequence format's ``*_sha256`` fields and the caches' keys hold (format v1:
    changing it would change every written file's bytes).
    """
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(BLOCK), b""):
            digest.update(block)
    return digest.hexdigest()[:chars] if chars else digest.hexdigest()


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path next to ``path`` to write to; renamed over ``path`` when the block succeeds.

    On an exception the temporary file is removed and ``path`` is left as it was. The temporary name
    starts with a dot, is unique to this process and call, and keeps the suffix (h5py, numpy and video
    writers look at it). Nothing is created in advance, so the writer's file gets the usual mode (umask).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}-{secrets.token_hex(4)}.tmp{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (flushed to disk before the rename)."""
    with atomic_path(path) as tmp, open(tmp, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())
    return Path(path)
