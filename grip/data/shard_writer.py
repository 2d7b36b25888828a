"""Feature shards, writing: ``ShardWriter`` validates each sequence's features and writes them atomically.

Each shard is written under a temporary name (``.shard-00000.h5.tmp-<pid>``), all shards are renamed to
their final names only when the writer closes, and ``index.json`` is written last (temporary name, then
rename). An exception inside ``with ShardWriter(...)`` removes everything the writer wrote; a killed
writer leaves only hidden temporary files. The format: ``grip.data.shards``.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path
from typing import Any

import h5py
import numpy as np

import grip
from grip.data.shard_format import (
    GROUP_RESERVED,
    HALF_TOLERANCE,
    INDEX_NAME,
    INDEX_SCHEMA,
    SHARD_SCHEMA,
    SHARD_SCHEMA_VERSION,
    ShardConfig,
    ShardFormatError,
    group_name,
)
from grip.files import DroppingAfterError, write_json

log = logging.getLogger(__name__)


# ---------------------------------------------------------------------------------------------
# validation of what is written
# ---------------------------------------------------------------------------------------------


def _check_name(path: Path, what: str, name: object) -> None:
    """Feature, attribute and provenance names: non-empty str, no '/', not '.', no NUL."""
    if not isinstance(name, str) or not name or "/" in name or "\x00" in name or name in (".", ".."):
        raise ShardFormatError(path, what, f"{name!r} is not a valid name (a non-empty string without '/')")


def _check_sequence_id(path: Path, sequence_id: object) -> None:
    """Sequence ids: non-empty str without NUL, no empty, '.' or '..' part ('/' nests, as in GRAB's ids)."""
    parts = sequence_id.split("/") if isinstance(sequence_id, str) else [""]
    if "\x00" in str(sequence_id) or any(part in ("", ".", "..") for part in parts):
        raise ShardFormatError(
            path, "sequence id", f"{sequence_id!r} is not a valid id (non-empty '/'-separated parts, no '.' or '..')"
        )


def _stored_array(path: Path, where: str, value: object, half: bool) -> np.ndarray:
    """Validate one feature (T, ...) and cast it to its stored dtype (float32, float16 or as given)."""
    arr = np.asarray(value)
    if arr.dtype.kind not in "biuf":
        raise ShardFormatError(path, where, f"has dtype {arr.dtype}, expected real numbers or bool")
    if arr.ndim == 0:
        raise ShardFormatError(path, where, "is a scalar, expected a per-frame array (T, ...)")
    if arr.shape[0] == 0:
        raise ShardFormatError(path, where, "has T = 0 frames, expected T >= 1")
    if 0 in arr.shape[1:]:
        raise ShardFormatError(path, where, f"has shape {arr.shape} with an empty trailing dimension")
    if half and arr.dtype.kind != "f":
        raise ShardFormatError(path, where, f"is listed in half_precision but has dtype {arr.dtype}")
    if arr.dtype.kind != "f":
        return arr
    finite = np.isfinite(arr)
    if not finite.all():
        frame = int(np.argwhere(~finite)[0][0])
        raise ShardFormatError(path, where, f"has non-finite values (NaN or inf; first at frame {frame})")
    if not half:
        return arr.astype(np.float32, copy=False)
    with np.errstate(over="ignore"):
        stored = arr.astype(np.float16)
    error = float(np.max(np.abs(stored.astype(arr.dtype) - arr)))
    if not error <= HALF_TOLERANCE:
        raise ShardFormatError(
            path,
            where,
            f"cannot be stored as float16: rounding error {error:.3g} > {HALF_TOLERANCE} (values too large)",
        )
    return stored


def _prepare_features(path: Path, sequence_id: str, features: dict[str, np.ndarray], config: ShardConfig):
    """Validate a sequence's features (all (T, ...) with one T >= 1) and cast them to stored dtypes."""
    if not isinstance(features, dict) or not features:
        raise ShardFormatError(path, f"sequence {sequence_id!r}", "has no features (expected a non-empty dict)")
    arrays: dict[str, np.ndarray] = {}
    for name, value in features.items():
        _check_name(path, f"sequence {sequence_id!r}: feature name", name)
        where = f"sequence {sequence_id!r}, feature {name!r}"
        arrays[name] = arr = _stored_array(path, where, value, name in config.half_precision)
        first = next(iter(arrays))
        if arr.shape[0] != arrays[first].shape[0]:
            raise ShardFormatError(
                path, where, f"has T = {arr.shape[0]} frames but feature {first!r} has T = {arrays[first].shape[0]}"
            )
    return arrays


def _feature_spec(arr: np.ndarray) -> dict[str, Any]:
    """{"shape": trailing shape (list), "dtype": stored dtype name} of a stored (T, ...) array."""
    return {"shape": list(arr.shape[1:]), "dtype": arr.dtype.name}


def _fsync(path: Path) -> None:
    """Flush a closed file's data (or a folder's entries) to disk, so a rename after (of) it is durable."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


# ---------------------------------------------------------------------------------------------
# writer
# ---------------------------------------------------------------------------------------------


class ShardWriter:
    """Write sequences' features into ``folder/shard-NNNNN.h5`` and ``folder/index.json``.

    Use as a context manager: a clean exit calls ``close()`` (renames the shards, writes the
    index); an exception calls ``abort()`` (removes every file the writer made).
    """

    def __init__(
        self, folder: str | Path, config: ShardConfig | None = None, provenance: dict[str, str] | None = None
    ) -> None:
        self.folder = Path(folder)
        self.config = config if config is not None else ShardConfig()
        self.provenance = {"grip_version": grip.__version__}
        for key, value in (provenance or {}).items():
            _check_name(self.folder, "provenance key", key)
            self.provenance[key] = str(value)
        self.folder.mkdir(parents=True, exist_ok=True)
        existing = [p.name for p in self.folder.iterdir() if p.name == INDEX_NAME or p.name.startswith("shard-")]
        if existing:
            raise FileExistsError(f"{self.folder}: already holds shards ({sorted(existing)[:3]}); use a new folder")
        self._file: h5py.File | None = None
        self._sink: DroppingAfterError | None = None  # the open shard's file on disk
        self._tmp: Path | None = None
        self._shard_bytes = 0
        self._shard_sequences: list[str] = []
        self._pending: list[tuple[Path, Path, dict[str, Any]]] = []  # (tmp, final, index entry)
        self._published: list[Path] = []
        self._sequences: dict[str, dict[str, Any]] = {}
        self._features: dict[str, dict[str, Any]] = {}
        self._paths: list[Path] | None = None
        self._aborted = False

    def __enter__(self) -> ShardWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def add(self, sequence_id: str, features: dict[str, np.ndarray], attrs: dict[str, str] | None = None) -> None:
        """Validate and write one sequence: ``features`` maps names to (T, ...) arrays, one T >= 1."""
        if self._paths is not None or self._aborted:
            raise RuntimeError(f"{self.folder}: ShardWriter is already closed")
        _check_sequence_id(self.folder, sequence_id)
        if sequence_id in self._sequences:
            raise ShardFormatError(self.folder, f"sequence {sequence_id!r}", "was already added (duplicate id)")
        attrs = self._checked_attrs(sequence_id, attrs)
        arrays = _prepare_features(self.folder, sequence_id, features, self.config)
        self._check_consistent(sequence_id, arrays)
        nbytes = sum(arr.nbytes for arr in arrays.values())
        if self._file is not None and self._shard_bytes + nbytes > self.config.max_bytes:
            self._finish_shard()
        if nbytes > self.config.max_bytes:
            log.warning("sequence %r (%d bytes) exceeds max_bytes; it gets a shard of its own", sequence_id, nbytes)
        if self._file is None:
            self._start_shard()
        self._write_group(sequence_id, arrays, attrs)
        self._sink.raise_error()  # a full disk: the caller's abort() closes and removes the shard
        self._record(sequence_id, arrays, attrs, nbytes)

    def close(self) -> list[Path]:
        """Finish the last shard, rename all shards to their final names, write ``index.json``; the shard paths."""
        if self._paths is not None:
            return list(self._paths)
        if self._aborted:
            raise RuntimeError(f"{self.folder}: ShardWriter was aborted")
        try:
            if self._file is not None:
                self._finish_shard()
            self._paths = self._publish()
        except BaseException:
            self.abort()
            raise
        return list(self._paths)

    def abort(self) -> None:
        """Remove every file this writer made (temporary and renamed shards); no index is written."""
        self._aborted = True
        if self._file is not None:
            try:
                self._file.close()
            except Exception:  # the file may be broken; it is removed below anyway
                log.debug("closing an aborted shard failed", exc_info=True)
            self._file = None
        if self._sink is not None:
            self._sink.close()
            self._sink = None
        for path in [*(tmp for tmp, _, _ in self._pending), self._tmp, *self._published]:
            if path is not None and path.exists():
                path.unlink()
        self._pending, self._published, self._tmp = [], [], None

    # -- internals --------------------------------------------------------------------------

    def _checked_attrs(self, sequence_id: str, attrs: dict[str, str] | None) -> dict[str, str]:
        """Per-sequence str attributes; names must not clash with the reserved group attributes."""
        out = {}
        for key, value in (attrs or {}).items():
            _check_name(self.folder, f"sequence {sequence_id!r}: attribute name", key)
            if key in GROUP_RESERVED or key.startswith("provenance_"):
                raise ShardFormatError(self.folder, f"sequence {sequence_id!r}, attribute {key!r}", "is reserved")
            out[key] = str(value)
        return out

    def _record(self, sequence_id: str, arrays: dict[str, np.ndarray], attrs: dict[str, str], nbytes: int) -> None:
        """Book a written sequence for the open shard and the index."""
        self._shard_bytes += nbytes
        self._shard_sequences.append(sequence_id)
        self._sequences[sequence_id] = {
            "shard": self._shard_name(len(self._pending)),
            "n_frames": next(iter(arrays.values())).shape[0],
            "features": list(arrays),
            "attrs": attrs,
        }
        for name, arr in arrays.items():
            self._features.setdefault(name, _feature_spec(arr))

    def _check_consistent(self, sequence_id: str, arrays: dict[str, np.ndarray]) -> None:
        """A feature keeps its trailing shape and stored dtype across all sequences of the folder."""
        for name, arr in arrays.items():
            spec, known = _feature_spec(arr), self._features.get(name)
            if known is not None and spec != known:
                raise ShardFormatError(
                    self.folder,
                    f"sequence {sequence_id!r}, feature {name!r}",
                    f"has trailing shape {tuple(spec['shape'])} and dtype {spec['dtype']}, but earlier sequences "
                    f"have {tuple(known['shape'])} and {known['dtype']}",
                )

    @staticmethod
    def _shard_name(number: int) -> str:
        return f"shard-{number:05d}.h5"

    def _start_shard(self) -> None:
        """Open the next shard under its temporary name, with its header and provenance attributes."""
        name = self._shard_name(len(self._pending))
        self._tmp = self.folder / f".{name}.tmp-{os.getpid()}"
        self._sink = DroppingAfterError(self._tmp)
        self._file = h5py.File(self._sink, "w")
        self._file.attrs.update(
            {
                "schema": SHARD_SCHEMA,
                "schema_version": SHARD_SCHEMA_VERSION,
                "shard": name,
                "complete": False,
                "config": json.dumps(self.config.to_json()),
            }
        )
        self._file.attrs.update(_provenance_attrs(self.provenance))
        self._file.create_group("sequences")

    def _write_group(self, sequence_id: str, arrays: dict[str, np.ndarray], attrs: dict[str, str]) -> None:
        """One group /sequences/<group_name(id)>: a chunked dataset per feature, provenance and attrs."""
        sequences, n_frames = self._file["sequences"], next(iter(arrays.values())).shape[0]
        name = group_name(sequence_id)
        group = sequences.create_group(name)
        try:
            for name, arr in arrays.items():
                chunks = (min(self.config.chunk_frames, n_frames), *arr.shape[1:])
                group.create_dataset(name, data=arr, chunks=chunks, **self.config.filters())
            group.attrs.update(_provenance_attrs(self.provenance))
            group.attrs.update({"n_frames": n_frames, "features": json.dumps(list(arrays)), **attrs})
        except BaseException:
            del sequences[name]
            raise

    def _finish_shard(self) -> None:
        """Mark the open shard complete and close it; it keeps its temporary name until ``close()``."""
        f, name = self._file, self._shard_name(len(self._pending))
        entries = [self._sequences[s] for s in self._shard_sequences]
        features = {n: self._features[n] for entry in entries for n in entry["features"]}
        n_frames = sum(entry["n_frames"] for entry in entries)
        f.attrs.update({"complete": True, "n_sequences": len(entries), "n_frames": n_frames})
        f.attrs["features"] = json.dumps(features)
        f.close()
        self._sink.close()  # flushed and fsynced
        self._sink.raise_error()
        entry = {"file": name, "sequences": list(self._shard_sequences), "n_frames": n_frames}
        entry["uncompressed_bytes"] = self._shard_bytes
        self._pending.append((self._tmp, self.folder / name, entry))
        log.info(
            "shard %s: %d sequences, %d frames, %d bytes", name, len(self._shard_sequences), n_frames, self._shard_bytes
        )
        self._file, self._sink, self._tmp, self._shard_bytes, self._shard_sequences = None, None, None, 0, []

    def _publish(self) -> list[Path]:
        """Rename the finished shards to their final names, then write ``index.json`` atomically."""
        shards = []
        for tmp, final, entry in self._pending:
            os.replace(tmp, final)
            self._published.append(final)
            shards.append({**entry, "file_bytes": final.stat().st_size})
        index = {
            "schema": INDEX_SCHEMA,
            "schema_version": SHARD_SCHEMA_VERSION,
            "config": self.config.to_json(),
            "provenance": self.provenance,
            "n_sequences": len(self._sequences),
            "n_frames": sum(s["n_frames"] for s in self._sequences.values()),
            "features": self._features,
            "shards": shards,
            "sequences": self._sequences,
        }
        write_json(self.folder / INDEX_NAME, index)
        _fsync(self.folder)  # the renames themselves
        self._pending = []
        return list(self._published)


def _provenance_attrs(provenance: dict[str, str]) -> dict[str, str]:
    """HDF5 attributes of a provenance dict: ``grip_version`` and ``provenance_<key>``."""
    return {key if key == "grip_version" else f"provenance_{key}": value for key, value in provenance.items()}
