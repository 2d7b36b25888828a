"""Feature shards, reading: the index (one folder, or a folder of them merged), whole sequences for
inference (``iter_sequence``) and full validation of a shard file (``open_shard``). The format:
``grip.data.shards``; training windows: ``grip.data.shard_dataset``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from grip.data.shard_format import (
    INDEX_NAME,
    INDEX_SCHEMA,
    SHARD_SCHEMA,
    SHARD_SCHEMA_VERSION,
    ShardFormatError,
    group_name,
)
from grip.data.untrusted_hdf5 import open_untrusted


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


def open_hdf5(path: Path, rdcc_nbytes: int | None = None) -> h5py.File:
    """Open a shard read-only and check its header (schema, version, completeness); no per-sequence checks.

    ``rdcc_nbytes``: HDF5's chunk cache per dataset (None: HDF5's default, 1 MiB).
    """
    if not path.is_file():
        raise ShardFormatError(path, "file", "does not exist")
    f = open_untrusted(path, ShardFormatError, "file", rdcc_nbytes=rdcc_nbytes)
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
    f = open_hdf5(path)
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


def dataset_handle(path: Path, group: h5py.Group, sequence_id: str, name: str, n_frames: int) -> h5py.Dataset:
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


def read_slice(node: h5py.Dataset, sequence_id: str, name: str, frames: slice) -> np.ndarray:
    """Frames ``frames`` of one feature, as stored (n, ...); a failed read (e.g. bad checksum) names the file."""
    try:
        return node[frames]
    except (OSError, ValueError, RuntimeError) as exc:
        where = f"sequence {sequence_id!r}, feature {name!r}"
        raise ShardFormatError(node.file.filename, where, f"is unreadable (corrupt data? {exc})") from exc


def sequence_group(path: Path, f: h5py.File, sequence_id: str) -> h5py.Group:
    """The group /sequences/<group_name(sequence_id)> of an open shard; ShardFormatError naming the file if absent."""
    try:
        group = f["sequences"].get(group_name(sequence_id))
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
    with open_hdf5(path) as f:
        group, n_frames = sequence_group(path, f, sequence_id), int(entry["n_frames"])
        nodes = {n: dataset_handle(path, group, sequence_id, n, n_frames) for n in names}
        return {n: _as_float32(read_slice(node, sequence_id, n, slice(None))) for n, node in nodes.items()}
