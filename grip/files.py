"""Files: content hashes, atomic writes and reproducible bytes (the ground layer; standard library, numpy, h5py).

Every stage writes its outputs through ``atomic_path`` so that a killed job leaves either the old
file or the new one, never half of one, and every file hash in grip is ``sha256_file``. Result files
hold no wall-clock values and no checkout folder: ``write_json`` and ``write_npz`` give the same bytes
for the same content, and ``portable_path`` records a path relative to the working folder.
"""

from __future__ import annotations

import contextlib
import glob
import hashlib
import io
import json
import os
import re
import secrets
import zipfile
from collections.abc import Iterator, Mapping
from pathlib import Path

import h5py
import numpy as np

BLOCK = 1 << 20  # bytes read per update while hashing
ZIP_DATE = (1980, 1, 1, 0, 0, 0)  # the earliest date a zip entry can hold: npz bytes carry no clock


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


def partial_path(path: str | Path) -> Path:
    """Where ``path`` is written before it is renamed into place: next to it, hidden, unique to this process
    and call, with the same suffix (``.<stem>.<pid>-<8 hex>.tmp<suffix>``)."""
    path = Path(path)
    return path.with_name(f".{path.stem}.{os.getpid()}-{secrets.token_hex(4)}.tmp{path.suffix}")


def stale_partials(path: str | Path) -> list[Path]:
    """The partial files of ``path`` (``partial_path``'s names, any process) in its folder: what a process
    killed before it could rename or remove them left. Another file's partials never match (``a`` and ``a.b``)."""
    path = Path(path)
    pattern = re.compile(rf"\.{re.escape(path.stem)}\.\d+-[0-9a-f]{{8}}\.tmp{re.escape(path.suffix)}")
    if not path.parent.is_dir():
        return []
    return sorted(p for p in path.parent.glob(f".{glob.escape(path.stem)}.*.tmp*") if pattern.fullmatch(p.name))


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path next to ``path`` to write to; renamed over ``path`` when the block succeeds.

    On an exception the temporary file is removed and ``path`` is left as it was; an ``OSError`` that names
    no file (``ENOSPC`` from a write) or the temporary one (a read-only folder) is raised again naming
    ``path``. The temporary name starts with a dot, is unique to this process and call, and keeps the
    suffix (h5py, numpy and video writers look at it). Nothing is created in advance, so the writer's file
    gets the usual mode (umask).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = partial_path(path)
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as exc:
        if exc.filename is None or str(exc.filename) == str(tmp):  # name the target, not its temporary name
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc
        raise
    finally:
        if os.path.lexists(tmp):  # on a read-only folder unlink fails even for a missing file (EROFS)
            tmp.unlink(missing_ok=True)


def atomic_write_bytes(path: str | Path, data: bytes | memoryview) -> Path:
    """Write ``data`` to ``path`` atomically (flushed to disk before the rename)."""
    with atomic_path(path) as tmp, open(tmp, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())
    return Path(path)


@contextlib.contextmanager
def atomic_hdf5(path: str | Path) -> Iterator[h5py.File]:
    """An HDF5 file built in memory, written to ``path`` atomically when the block succeeds.

    The HDF5 library never writes to the disk itself: a full disk or a read-only folder is then one
    ``OSError`` from the final write (and no temporary file is left), where a failing write inside
    libhdf5 leaves handles it cannot release (h5py then crashes the process at exit). For files that
    fit in memory (sequences, stage outputs); the shard writer streams its large files itself.
    """
    buffer = io.BytesIO()
    with h5py.File(buffer, "w") as f:
        yield f
    atomic_write_bytes(path, buffer.getbuffer())


class DroppingAfterError(io.RawIOBase):
    """A file on disk for h5py's file-object driver that keeps libhdf5 out of failing writes.

    The first write that fails (a full disk, an I/O error) is kept in ``error``; every later write is
    dropped (reads of dropped bytes give zeros), so libhdf5 closes the file cleanly instead of leaving
    handles it cannot release (h5py then crashes the process at exit). The caller closes the HDF5 file,
    raises ``error`` and removes the file. For large files written in place (shards).
    """

    def __init__(self, path: str | Path) -> None:
        super().__init__()
        self.path = Path(path)
        self.error: OSError | None = None
        self._file = open(self.path, "w+b")  # noqa: SIM115 (closed by close())
        self._pos = 0
        self._size = 0

    def readable(self) -> bool:
        return True

    def writable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def seek(self, offset: int, whence: int = os.SEEK_SET) -> int:
        base = {os.SEEK_SET: 0, os.SEEK_CUR: self._pos, os.SEEK_END: self._size}[whence]
        self._pos = base + offset
        return self._pos

    def tell(self) -> int:
        return self._pos

    def readinto(self, buffer) -> int:
        view = memoryview(buffer).cast("B")
        wanted = max(0, min(len(view), self._size - self._pos))
        self._file.seek(self._pos)
        got = self._file.readinto(view[:wanted]) or 0
        view[got:wanted] = bytes(wanted - got)  # bytes whose write was dropped
        self._pos += wanted
        return wanted

    def write(self, data) -> int:
        n = len(memoryview(data).cast("B"))
        if self.error is None:
            try:
                self._file.seek(self._pos)
                self._file.write(data)
            except OSError as exc:
                self.error = exc
        self._pos += n
        self._size = max(self._size, self._pos)
        return n

    def truncate(self, size: int | None = None) -> int:
        size = self._pos if size is None else size
        if self.error is None:
            try:
                self._file.truncate(size)
            except OSError as exc:
                self.error = exc
        self._size = size
        return size

    def flush(self) -> None:
        if self.error is None and not self._file.closed:
            try:
                self._file.flush()
            except OSError as exc:
                self.error = exc

    def close(self) -> None:
        if not self._file.closed:
            self.flush()
            try:
                os.fsync(self._file.fileno())
            except OSError as exc:
                self.error = self.error or exc
            self._file.close()
        super().close()

    def raise_error(self) -> None:
        """Raise the kept error as an ``OSError`` naming the file; nothing when every write succeeded."""
        if self.error is not None:
            raise OSError(self.error.errno, self.error.strerror or str(self.error), str(self.path)) from self.error


def write_json(path: str | Path, data: object) -> Path:
    """``data`` as indented JSON with a final newline, atomically (the folder made if needed)."""
    return atomic_write_bytes(path, (json.dumps(data, indent=1) + "\n").encode())


def write_npz(
    path: str | Path, arrays: Mapping[str, object], compressed: bool = True, allow_pickle: bool = False
) -> Path:
    """An ``.npz`` whose bytes depend only on ``arrays`` and their order (fixed zip dates and system), atomically.

    ``np.savez`` stamps every member with the time of writing; this writes the zip itself. ``compressed``:
    deflated members (``np.savez_compressed``) or stored ones (``np.savez``). ``allow_pickle`` only for
    formats that hold object arrays (GRAB's): the file is ours, its readers must still refuse pickles.
    """
    compression = zipfile.ZIP_DEFLATED if compressed else zipfile.ZIP_STORED
    with atomic_path(path) as tmp, zipfile.ZipFile(tmp, "w", compression=compression) as archive:
        for name, value in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=ZIP_DATE)
            info.compress_type, info.create_system, info.external_attr = compression, 3, 0o644 << 16
            with archive.open(info, "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=allow_pickle)
    return Path(path)


def portable_path(path: str | Path, start: str | Path | None = None) -> str:
    """``path`` as result files record it, the same in any checkout: relative to ``start`` (a folder; default the
    working folder) when both lie inside the working folder or both outside it, else absolute (a relative path
    from the checkout to a folder outside it would change with the checkout's place).
    """
    here = Path.cwd()
    absolute, base = Path(os.path.abspath(path)), Path(os.path.abspath(start if start is not None else here))
    if absolute.is_relative_to(here) != base.is_relative_to(here):
        return absolute.as_posix()
    return Path(os.path.relpath(absolute, base)).as_posix()


def is_failure_marker(path: str | Path) -> bool:
    """True for the output of a stage that failed for this sequence: an empty file, or an empty folder (the
    workflow's chunk jobs leave these, ``grip.workflow.batch``; no result is ever empty)."""
    path = Path(path)
    if path.is_dir():
        return not any(path.iterdir())
    return path.is_file() and path.stat().st_size == 0
