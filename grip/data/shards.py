"""Feature shards: precomputed per-frame features of many sequences in HDF5 (schema ``grip.shard`` v1).

A shard folder holds ``shard-00000.h5``, ``shard-00001.h5`` ... and ``index.json``. Each shard
file has one group per sequence, ``/sequences/<sequence_id>/<feature>``, and every feature is a
per-frame array ``(T, ...)`` of any trailing shape, chunked along frames. Floating-point
features are stored as float32, or as float16 when named in ``ShardConfig.half_precision``
(bounded values such as ``exp(-k d)`` in [0, 1], rounding error <= ``HALF_TOLERANCE``);
integer and bool features keep their dtype.

Writing is atomic: each shard is written under a temporary name (``.shard-00000.h5.tmp-<pid>``),
all shards are renamed to their final names only when the writer closes, and ``index.json`` is
written last (temporary name, then rename). An exception inside ``with ShardWriter(...)``
removes everything the writer wrote; a killed writer leaves only hidden temporary files.

Reading: ``ShardDataset`` gives training windows (random access, files opened lazily in each
process, an LRU of open files and of decoded chunk blocks); ``iter_sequence`` reads one whole
sequence for inference; ``open_shard`` validates a shard file and raises ``ShardFormatError``
naming the file and the field.
"""

from __future__ import annotations

import json
import logging
import os
from collections import OrderedDict
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import torch
from torch.utils.data import Dataset

import grip

log = logging.getLogger(__name__)

SHARD_SCHEMA = "grip.shard"
SHARD_SCHEMA_VERSION = 1
INDEX_SCHEMA = "grip.shard.index"
INDEX_NAME = "index.json"
COMPRESSIONS = ("lzf", "gzip", "none")
HALF_TOLERANCE = 1e-3
_GROUP_RESERVED = ("n_frames", "features", "grip_version")
_MAX_HANDLES = 256  # open h5py datasets kept per ShardDataset and process (each small: HDF5's chunk cache is off)


class ShardFormatError(ValueError):
    """Shard data violates the schema; the message names the file (or folder) and the field or sequence."""

    def __init__(self, path: str | Path, where: str, problem: str) -> None:
        self.path, self.where, self.problem = str(path), where, problem
        super().__init__(f"{path}: {where}: {problem}")


@dataclass
class ShardConfig:
    """How shards are written; stored as JSON in every shard's attributes and in ``index.json``.

    Attributes:
        max_bytes: a shard is closed before its uncompressed size would exceed this (a single
            sequence larger than this gets a shard of its own).
        compression: "lzf", "gzip" (level 4) or "none".
        half_precision: features stored as float16 (bounded values, e.g. in [0, 1]).
        chunk_frames: chunk length along frames (a chunk is (min(chunk_frames, T), ...)).

    Defaults chosen by ``python -m bench shards``: float16 halves the bytes per frame and
    speeds reads; 32-frame chunks read 12-frame training windows 5-7 times faster than
    256-frame ones for about 2 % more bytes; gzip stores 14-16 % fewer bytes than lzf for
    15-20 % slower reads.
        shuffle: byte-shuffle filter before compression (helps float data).
        checksum: fletcher32 checksum per chunk, so corrupted data fails loudly on read.
    """

    max_bytes: int = 1 << 30
    compression: str = "gzip"
    half_precision: tuple[str, ...] = ("ambient", "proximity")
    chunk_frames: int = 32
    shuffle: bool = True
    checksum: bool = True

    def __post_init__(self) -> None:
        self.half_precision = tuple(self.half_precision)
        if self.compression not in COMPRESSIONS:
            raise ValueError(f"ShardConfig.compression is {self.compression!r}, expected one of {COMPRESSIONS}")
        if int(self.max_bytes) <= 0 or int(self.chunk_frames) < 1:
            raise ValueError(f"ShardConfig needs max_bytes > 0 and chunk_frames >= 1, got {self}")
        if not all(isinstance(name, str) for name in self.half_precision):
            raise ValueError(f"ShardConfig.half_precision must hold feature names, got {self.half_precision!r}")

    def to_json(self) -> dict[str, Any]:
        """A JSON-serialisable dict (``half_precision`` as a list)."""
        data = asdict(self)
        data["half_precision"] = list(self.half_precision)
        return data

    def filters(self) -> dict[str, Any]:
        """Keyword arguments for ``h5py.Group.create_dataset``."""
        compression = None if self.compression == "none" else self.compression
        return {
            "compression": compression,
            "shuffle": self.shuffle and compression is not None,
            "fletcher32": self.checksum,
        }


# ---------------------------------------------------------------------------------------------
# validation of what is written
# ---------------------------------------------------------------------------------------------


def _check_name(path: Path, what: str, name: object) -> None:
    """Sequence ids and feature names: non-empty str, no '/', not '.', no NUL."""
    if not isinstance(name, str) or not name or "/" in name or "\x00" in name or name in (".", ".."):
        raise ShardFormatError(path, what, f"{name!r} is not a valid name (a non-empty string without '/')")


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
        _check_name(self.folder, "sequence id", sequence_id)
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
            if key in _GROUP_RESERVED or key.startswith("provenance_"):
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
        self._file = h5py.File(self._tmp, "w")
        self._file.attrs.update(
            {
                "schema": SHARD_SCHEMA,
                "schema_version": SHARD_SCHEMA_VERSION,
                "shard": name,
                "complete": False,
                "config": json.dumps(self.config.to_json()),
                "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
            }
        )
        self._file.attrs.update(_provenance_attrs(self.provenance))
        self._file.create_group("sequences")

    def _write_group(self, sequence_id: str, arrays: dict[str, np.ndarray], attrs: dict[str, str]) -> None:
        """One group /sequences/<id>: a chunked dataset per feature, provenance and attrs."""
        sequences, n_frames = self._file["sequences"], next(iter(arrays.values())).shape[0]
        group = sequences.create_group(sequence_id)
        try:
            for name, arr in arrays.items():
                chunks = (min(self.config.chunk_frames, n_frames), *arr.shape[1:])
                group.create_dataset(name, data=arr, chunks=chunks, **self.config.filters())
            group.attrs.update(_provenance_attrs(self.provenance))
            group.attrs.update({"n_frames": n_frames, "features": json.dumps(list(arrays)), **attrs})
        except BaseException:
            del sequences[sequence_id]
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
        _fsync(self._tmp)
        entry = {"file": name, "sequences": list(self._shard_sequences), "n_frames": n_frames}
        entry["uncompressed_bytes"] = self._shard_bytes
        self._pending.append((self._tmp, self.folder / name, entry))
        log.info(
            "shard %s: %d sequences, %d frames, %d bytes", name, len(self._shard_sequences), n_frames, self._shard_bytes
        )
        self._file, self._tmp, self._shard_bytes, self._shard_sequences = None, None, 0, []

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
            "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
            "config": self.config.to_json(),
            "provenance": self.provenance,
            "n_sequences": len(self._sequences),
            "n_frames": sum(s["n_frames"] for s in self._sequences.values()),
            "features": self._features,
            "shards": shards,
            "sequences": self._sequences,
        }
        tmp = self.folder / f".{INDEX_NAME}.tmp-{os.getpid()}"
        tmp.write_text(json.dumps(index, indent=1))
        _fsync(tmp)
        os.replace(tmp, self.folder / INDEX_NAME)
        _fsync(self.folder)  # the renames themselves
        self._pending = []
        return list(self._published)


def _provenance_attrs(provenance: dict[str, str]) -> dict[str, str]:
    """HDF5 attributes of a provenance dict: ``grip_version`` and ``provenance_<key>``."""
    return {key if key == "grip_version" else f"provenance_{key}": value for key, value in provenance.items()}


def read_provenance(node: h5py.Group) -> dict[str, str]:
    """The provenance of a shard file or a sequence group (``grip_version`` and the caller's keys)."""
    out = {"grip_version": str(node.attrs.get("grip_version", ""))}
    out.update({k[len("provenance_") :]: str(v) for k, v in node.attrs.items() if k.startswith("provenance_")})
    return out


# ---------------------------------------------------------------------------------------------
# reading and validation
# ---------------------------------------------------------------------------------------------


def read_index(folder: str | Path) -> dict[str, Any]:
    """The parsed index of a shard folder; ShardFormatError if missing or invalid.

    A shard folder has ``index.json``. A folder without one whose subfolders are shard folders
    (the workflow's ``results/<dataset>/sensors/<sequence>/``) reads as one merged folder: the
    sequences of every subfolder, with shard paths relative to ``folder``
    (``merged_index``). Subfolders still being written (no index yet) are not part of it.
    """
    folder = Path(folder)
    path = folder / INDEX_NAME
    if path.is_file():
        return _read_index_file(path)
    subfolders = _indexed_subfolders(folder)
    if not subfolders:
        raise ShardFormatError(path, "index", "does not exist (not a shard folder, or its writer did not finish)")
    return merged_index(folder, subfolders)


def _read_index_file(path: Path) -> dict[str, Any]:
    try:
        index = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ShardFormatError(path, "index", f"is not readable JSON ({exc})") from exc
    if not isinstance(index, dict) or index.get("schema") != INDEX_SCHEMA:
        raise ShardFormatError(path, "schema", f"is not {INDEX_SCHEMA!r}")
    if index.get("schema_version") != SHARD_SCHEMA_VERSION:
        raise ShardFormatError(
            path, "schema_version", f"is {index.get('schema_version')!r}, this grip reads {SHARD_SCHEMA_VERSION}"
        )
    for key in ("config", "features", "shards", "sequences"):
        if not isinstance(index.get(key), dict | list):
            raise ShardFormatError(path, key, "is missing")
    for entry in index["sequences"].values():
        if not _is_plain_name(entry.get("shard")):
            raise ShardFormatError(path, "sequences.shard", f"{entry.get('shard')!r} is not a file name in the folder")
    return index


def _is_plain_name(name: Any) -> bool:
    """A file name inside the folder: no separators, not '.' or '..' (an index never points outside)."""
    return isinstance(name, str) and name not in ("", ".", "..") and "/" not in name and "\\" not in name


def _indexed_subfolders(folder: Path) -> list[Path]:
    """Subfolders (any depth, sorted) holding an index.json, not below another indexed one."""
    if not folder.is_dir():
        return []
    found = sorted(p.parent for p in folder.rglob(INDEX_NAME) if p.is_file() and p.parent != folder)
    return [f for f in found if not any(other in f.parents for other in found)]


def merged_index(folder: Path, subfolders: list[Path]) -> dict[str, Any]:
    """One index over several shard folders below ``folder``; they must share config, features and sensor
    provenance, and sequence ids must be unique (ShardFormatError names the first subfolder that differs)."""
    merged: dict[str, Any] | None = None
    for sub in subfolders:
        index = _read_index_file(sub / INDEX_NAME)
        prefix = sub.relative_to(folder).as_posix()
        if merged is None:
            merged = {**index, "shards": [], "sequences": {}, "n_sequences": 0, "n_frames": 0, "merged_from": []}
        else:
            first = f"differs from {merged['merged_from'][0]}/{INDEX_NAME}"
            for key in ("config", "features"):
                if index[key] != merged[key]:
                    raise ShardFormatError(sub / INDEX_NAME, key, first)
            mine, theirs = index.get("provenance", {}), merged.get("provenance", {})
            if mine.get("sensor_config") != theirs.get("sensor_config"):
                raise ShardFormatError(sub / INDEX_NAME, "provenance.sensor_config", first)
        merged["merged_from"].append(prefix)
        merged["shards"].extend({**shard, "file": f"{prefix}/{shard['file']}"} for shard in index["shards"])
        for sid, entry in index["sequences"].items():
            if sid in merged["sequences"]:
                raise ShardFormatError(sub / INDEX_NAME, f"sequence {sid!r}", "is also in another subfolder")
            merged["sequences"][sid] = {**entry, "shard": f"{prefix}/{entry['shard']}"}
            merged["n_frames"] += int(entry["n_frames"])
        merged["n_sequences"] = len(merged["sequences"])
    assert merged is not None
    return merged


def list_sequences(folder: str | Path) -> dict[str, int]:
    """Sequence id -> number of frames, in writing order, from ``folder/index.json``."""
    return {sid: int(entry["n_frames"]) for sid, entry in read_index(folder)["sequences"].items()}


def _open_hdf5(path: Path, rdcc_nbytes: int | None = None) -> h5py.File:
    """Open a shard read-only and check its header (schema, version, completeness); no per-sequence checks.

    ``rdcc_nbytes``: HDF5's chunk cache per dataset (None: HDF5's default, 1 MiB).
    """
    if not path.is_file():
        raise ShardFormatError(path, "file", "does not exist")
    try:
        f = h5py.File(path, "r", rdcc_nbytes=rdcc_nbytes)
    except OSError as exc:
        raise ShardFormatError(path, "file", f"is not a readable HDF5 file (corrupt or truncated: {exc})") from exc
    try:
        _check_header(path, f)
    except BaseException:
        f.close()
        raise
    return f


def _check_header(path: Path, f: h5py.File) -> None:
    """Root attributes: schema ``grip.shard``, version 1, marked complete; a ``sequences`` group."""
    try:
        schema, version, complete = (f.attrs.get(k) for k in ("schema", "schema_version", "complete"))
        has_sequences = isinstance(f.get("sequences"), h5py.Group)
    except (OSError, KeyError, RuntimeError) as exc:
        raise ShardFormatError(path, "header", f"is unreadable ({exc})") from exc
    if schema != SHARD_SCHEMA:
        raise ShardFormatError(path, "schema", f"is {schema!r}, expected {SHARD_SCHEMA!r}")
    if isinstance(version, str | bytes) or version != SHARD_SCHEMA_VERSION:
        raise ShardFormatError(path, "schema_version", f"is {version!r}, this grip reads {SHARD_SCHEMA_VERSION}")
    if not complete:
        raise ShardFormatError(path, "complete", "is not set: the shard was not finished")
    if not has_sequences:
        raise ShardFormatError(path, "sequences", "group is missing")


def _check_group(
    path: Path, sequence_id: str, group: h5py.Group, specs: dict[str, Any], required: list[str] | None
) -> None:
    """Every listed (and every required) feature of one sequence exists with shape (T, *spec) and its dtype."""
    n_frames = int(group.attrs["n_frames"])
    names = json.loads(group.attrs["features"])
    for name in dict.fromkeys([*names, *(required or ())]):
        where = f"sequence {sequence_id!r}, feature {name!r}"
        node, spec = group.get(name), specs.get(name)
        if not isinstance(node, h5py.Dataset) or spec is None:
            raise ShardFormatError(path, where, "is missing")
        expected = (n_frames, *spec["shape"])
        if node.shape != expected or node.dtype != np.dtype(spec["dtype"]):
            raise ShardFormatError(
                path, where, f"has shape {node.shape} {node.dtype}, expected {expected} {spec['dtype']}"
            )


def open_shard(path: str | Path, features: list[str] | None = None) -> h5py.File:
    """Open and fully validate one shard file (read-only; the caller closes it).

    Checks the header (schema, version, completed), and for every sequence group its frame
    count and that every feature it lists, and every name in ``features``, exists with shape
    (T, ...) and dtype as recorded. Raises ShardFormatError naming the file and the field for a
    file that is not HDF5, truncated, of another schema or version, or missing a feature.
    """
    path = Path(path)
    f = _open_hdf5(path)
    where = "features"
    try:
        specs = json.loads(f.attrs["features"])
        for sequence_id, group in f["sequences"].items():
            where = f"sequence {sequence_id!r}"
            _check_group(path, sequence_id, group, specs, features)
    except ShardFormatError:
        f.close()
        raise
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
        f.close()
        raise ShardFormatError(path, where, f"is unreadable or incomplete ({exc!r})") from exc
    return f


def _dataset_handle(path: Path, group: h5py.Group, sequence_id: str, name: str, n_frames: int) -> h5py.Dataset:
    """Feature ``name`` of one sequence group, checked to hold ``n_frames`` frames; errors name the file."""
    where = f"sequence {sequence_id!r}, feature {name!r}"
    try:
        node = group.get(name)
        frames = node.shape[0] if isinstance(node, h5py.Dataset) else None
    except (OSError, KeyError, ValueError, RuntimeError) as exc:
        raise ShardFormatError(path, where, f"is unreadable ({exc})") from exc
    if frames is None:
        raise ShardFormatError(path, where, "is missing")
    if frames != n_frames:
        raise ShardFormatError(path, where, f"has {frames} frames, the index says {n_frames}")
    return node


def _read_slice(node: h5py.Dataset, sequence_id: str, name: str, frames: slice) -> np.ndarray:
    """Frames ``frames`` of one feature, as stored (n, ...); a failed read (e.g. bad checksum) names the file."""
    try:
        return node[frames]
    except (OSError, ValueError, RuntimeError) as exc:
        where = f"sequence {sequence_id!r}, feature {name!r}"
        raise ShardFormatError(node.file.filename, where, f"is unreadable (corrupt data? {exc})") from exc


def _sequence_group(path: Path, f: h5py.File, sequence_id: str) -> h5py.Group:
    """The group /sequences/<sequence_id> of an open shard; ShardFormatError naming the file if absent."""
    try:
        group = f["sequences"].get(sequence_id)
    except (OSError, KeyError, RuntimeError) as exc:
        raise ShardFormatError(path, f"sequence {sequence_id!r}", f"is unreadable ({exc})") from exc
    if not isinstance(group, h5py.Group):
        raise ShardFormatError(path, f"sequence {sequence_id!r}", "is missing")
    return group


def _as_float32(arr: np.ndarray) -> np.ndarray:
    """Floating-point arrays as float32; integer and bool arrays unchanged."""
    return arr.astype(np.float32, copy=False) if arr.dtype.kind == "f" else arr


def iter_sequence(folder: str | Path, sequence_id: str, features: list[str] | None = None) -> dict[str, np.ndarray]:
    """Read one whole sequence for inference: feature name -> (T, ...) array.

    Floating-point features come back as float32 (float16 ones widened), integer and bool
    features as stored. ``features`` None reads every feature of the sequence.
    """
    folder = Path(folder)
    index = read_index(folder)
    entry = index["sequences"].get(sequence_id)
    if entry is None:
        raise KeyError(f"{folder}: sequence {sequence_id!r} is not in the shards")
    names = list(entry["features"] if features is None else features)
    path = folder / entry["shard"]
    with _open_hdf5(path) as f:
        group, n_frames = _sequence_group(path, f, sequence_id), int(entry["n_frames"])
        nodes = {n: _dataset_handle(path, group, sequence_id, n, n_frames) for n in names}
        return {n: _as_float32(_read_slice(node, sequence_id, n, slice(None))) for n, node in nodes.items()}


# ---------------------------------------------------------------------------------------------
# training dataset
# ---------------------------------------------------------------------------------------------


class _BlockCache:
    """LRU of decoded chunk-aligned blocks ``key -> (n, ...) array``, bounded by their total bytes."""

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes, self.nbytes = int(max_bytes), 0
        self._items: OrderedDict[tuple, np.ndarray] = OrderedDict()

    def get(self, key: tuple) -> np.ndarray | None:
        value = self._items.get(key)
        if value is not None:
            self._items.move_to_end(key)
        return value

    def put(self, key: tuple, value: np.ndarray) -> None:
        if value.nbytes > self.max_bytes:
            return
        self._items[key] = value
        self.nbytes += value.nbytes
        while self.nbytes > self.max_bytes:
            _, old = self._items.popitem(last=False)
            self.nbytes -= old.nbytes

    def clear(self) -> None:
        self._items.clear()
        self.nbytes = 0


class ShardDataset(Dataset):
    """Training windows from a shard folder, one item per (sequence, frame) centre position.

    Item ``i`` is frame ``t`` of sequence ``s`` (sequences in order, every frame of each): a dict
    with each requested feature as a float32 tensor (past + 1 + future, ...) holding frames
    t - past .. t + future, indices clamped to [0, T - 1] (edge frames repeated), plus
    ``sequence_index`` (int64 scalar, index into ``self.sequences``) and ``frame`` (int64 scalar).

    Files are opened lazily in each process (safe with DataLoader workers, fork or spawn), at
    most ``max_open_files`` at a time (LRU); reads touch only the chunks a window needs, and
    decoded chunks are kept in an LRU of at most ``cache_bytes`` per process.
    """

    def __init__(
        self,
        folder: str | Path,
        features: list[str],
        past: int = 1,
        future: int = 10,
        sequences: list[str] | None = None,
        max_open_files: int = 4,
        cache_bytes: int = 64 << 20,
    ) -> None:
        self.folder = Path(folder)
        index = read_index(self.folder)
        if not features or past < 0 or future < 0 or max_open_files < 1:
            raise ValueError("ShardDataset needs features, past >= 0, future >= 0 and max_open_files >= 1")
        self.features, self.past, self.future = list(features), int(past), int(future)
        self.max_open_files, self.cache_bytes = int(max_open_files), int(cache_bytes)
        self.sequences = list(index["sequences"] if sequences is None else sequences)
        if len(set(self.sequences)) != len(self.sequences):
            raise ValueError(f"{self.folder}: ShardDataset sequences contain duplicates")
        entries = [self._entry(index, sid) for sid in self.sequences]
        self._shards = [entry["shard"] for entry in entries]
        self._frames = np.array([int(entry["n_frames"]) for entry in entries], dtype=np.int64)
        self._ends = np.cumsum(self._frames)
        self._chunk = int(index["config"]["chunk_frames"])
        self._reset()

    def _entry(self, index: dict[str, Any], sequence_id: str) -> dict[str, Any]:
        entry = index["sequences"].get(sequence_id)
        if entry is None:
            raise KeyError(f"{self.folder}: sequence {sequence_id!r} is not in the shards")
        for name in self.features:
            if name not in entry["features"]:
                where = f"sequence {sequence_id!r}, feature {name!r}"
                raise ShardFormatError(self.folder / INDEX_NAME, where, "is missing")
        return entry

    def _reset(self) -> None:
        """Forget open files and cached blocks (a fresh process: nothing is shared across fork)."""
        self._pid = os.getpid()
        self._files: OrderedDict[str, h5py.File] = OrderedDict()
        self._handles: OrderedDict[tuple[int, str], h5py.Dataset] = OrderedDict()
        self._blocks = _BlockCache(self.cache_bytes)

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state.update(_pid=None, _files=OrderedDict(), _handles=OrderedDict(), _blocks=_BlockCache(self.cache_bytes))
        return state

    def __len__(self) -> int:
        return int(self._ends[-1]) if len(self._ends) else 0

    def locate(self, i: int) -> tuple[int, int]:
        """(sequence index, frame) of item ``i`` (negative ``i`` counts from the end)."""
        n = len(self)
        i = int(i) + n if int(i) < 0 else int(i)
        if not 0 <= i < n:
            raise IndexError(f"ShardDataset index {i} out of range for {n} items")
        s = int(np.searchsorted(self._ends, i, side="right"))
        return s, i - int(self._ends[s] - self._frames[s])

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        s, t = self.locate(i)
        item = {name: torch.from_numpy(self.window(s, t, name)) for name in self.features}
        item["sequence_index"] = torch.tensor(s, dtype=torch.int64)
        item["frame"] = torch.tensor(t, dtype=torch.int64)
        return item

    def window(self, s: int, t: int, name: str) -> np.ndarray:
        """Feature ``name`` of sequence ``s`` at frames t - past .. t + future, clamped: float32 (W, ...)."""
        frames = np.clip(np.arange(t - self.past, t + self.future + 1), 0, int(self._frames[s]) - 1)
        lo, hi = int(frames[0]), int(frames[-1]) + 1
        return self._read(s, name, lo, hi)[frames - lo].astype(np.float32)

    def _read(self, s: int, name: str, lo: int, hi: int) -> np.ndarray:
        """Frames lo..hi-1 (as stored) assembled from chunk-aligned blocks: (hi - lo, ...)."""
        c = min(self._chunk, int(self._frames[s]))
        first, last = lo // c, (hi - 1) // c
        blocks = [self._block(s, name, b, c) for b in range(first, last + 1)]
        data = blocks[0] if len(blocks) == 1 else np.concatenate(blocks)
        return data[lo - first * c : hi - first * c]

    def _block(self, s: int, name: str, b: int, c: int) -> np.ndarray:
        """Block ``b`` (frames b*c .. (b+1)*c - 1, one HDF5 chunk) of a feature, as stored, cached."""
        if self._pid != os.getpid():
            self._reset()
        key = (s, name, b)
        block = self._blocks.get(key)
        if block is None:
            frames = slice(b * c, min((b + 1) * c, int(self._frames[s])))
            block = _read_slice(self._handle(s, name), self.sequences[s], name, frames)
            self._blocks.put(key, block)
        return block

    def _handle(self, s: int, name: str) -> h5py.Dataset:
        """The open h5py dataset of feature ``name`` of sequence ``s``; LRU of ``_MAX_HANDLES``."""
        node = self._handles.get((s, name))
        if node is not None:
            self._handles.move_to_end((s, name))
            return node
        shard, sid, n_frames = self._shards[s], self.sequences[s], int(self._frames[s])
        path = self.folder / shard
        node = _dataset_handle(path, _sequence_group(path, self._file(shard), sid), sid, name, n_frames)
        self._handles[(s, name)] = node
        if len(self._handles) > _MAX_HANDLES:
            self._handles.popitem(last=False)
        return node

    def _file(self, shard: str) -> h5py.File:
        """The open shard file, opened on first use in this process; LRU of ``max_open_files``."""
        f = self._files.get(shard)
        if f is not None:
            self._files.move_to_end(shard)
            return f
        f = self._files[shard] = _open_hdf5(self.folder / shard, rdcc_nbytes=0)
        while len(self._files) > self.max_open_files:
            old_shard, old = self._files.popitem(last=False)
            for key in [key for key in self._handles if self._shards[key[0]] == old_shard]:
                del self._handles[key]
            old.close()
        return f

    def close(self) -> None:
        """Close this process's open files and drop cached blocks."""
        if getattr(self, "_pid", None) == os.getpid():
            for f in self._files.values():
                f.close()
        self._reset()
