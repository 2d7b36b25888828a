"""Dataset splits of a shard folder: which sequence ids train, validate and test.

First that applies: explicit ids; a JSON or YAML mapping split -> ids; each sequence's own split (a
``split`` attribute in the shard index, else ``provenance["split"]`` of the sequence file it came from).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from grip.data.sequence import SequenceFormatError
from grip.data.shards import list_sequences, read_index
from grip.data.untrusted_hdf5 import open_untrusted

VAL_NAMES = ("val", "validation")


def read_split_mapping(path: Path) -> dict[str, Any]:
    """A JSON/YAML file mapping split -> sequence ids."""
    if not path.is_file():
        raise ValueError(f"{path}: does not exist")
    data = yaml.safe_load(path.read_text())  # JSON is YAML
    if not isinstance(data, dict):
        raise ValueError(f"{path}: must be a mapping")
    return data


def _sequence_split(source: str) -> str | None:
    """provenance["split"] of a sequence file (its ``provenance_split`` attribute), None when absent."""
    with open_untrusted(source, SequenceFormatError) as f:
        value = f.attrs.get("provenance_split")
    return None if value is None else str(value)


def derived_splits(shard_dir: Path) -> dict[str, list[str]]:
    """split -> sequence ids of a shard folder, from the index attributes or the source sequence files."""
    splits: dict[str, list[str]] = {}
    missing = []
    for sid, entry in read_index(shard_dir)["sequences"].items():
        attrs = entry.get("attrs", {})
        split = attrs.get("split")
        if split is None and attrs.get("source") and Path(attrs["source"]).is_file():
            split = _sequence_split(attrs["source"])
        if split is None:
            missing.append(sid)
        else:
            splits.setdefault(split, []).append(sid)
    if missing:
        raise ValueError(
            f"{shard_dir}: no split for {len(missing)} sequences ({missing[:3]}...): neither a 'split' shard "
            "attribute nor provenance['split'] in the source file; pass --train-split FILE or --train-ids/--val-ids"
        )
    return splits


def resolve_splits(
    shard_dir: Path,
    split_file: Path | None = None,
    train_ids: list[str] | None = None,
    val_ids: list[str] | None = None,
) -> tuple[list[str], list[str]]:
    """(training ids, validation ids): explicit ids, else the split file, else derived (``--help``)."""
    if train_ids is None or val_ids is None:
        splits = read_split_mapping(split_file) if split_file is not None else derived_splits(shard_dir)
        val_name = next((name for name in VAL_NAMES if name in splits), None)
        if "train" not in splits or val_name is None:
            source = split_file or f"{shard_dir} (derived)"
            raise ValueError(f"{source}: needs a 'train' and a 'val' (or 'validation') split, has {sorted(splits)}")
        train_ids = list(splits["train"]) if train_ids is None else train_ids
        val_ids = list(splits[val_name]) if val_ids is None else val_ids
    known = list_sequences(shard_dir)
    unknown = [sid for sid in [*train_ids, *val_ids] if sid not in known]
    if unknown:
        raise ValueError(f"{shard_dir}: has no sequences {unknown[:5]}")
    return [str(s) for s in train_ids], [str(s) for s in val_ids]
