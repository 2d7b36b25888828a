"""Feature shards, the format (schema ``grip.shard`` v1): its constants, errors and write settings.

The layout and the reading and writing rules are in ``grip.data.shards`` (the package's entry point); the
writer is ``grip.data.shard_writer``, the readers ``grip.data.shard_reader`` (whole sequences, validation)
and ``grip.data.shard_dataset`` (training windows).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

SHARD_SCHEMA = "grip.shard"
SHARD_SCHEMA_VERSION = 1
INDEX_SCHEMA = "grip.shard.index"
INDEX_NAME = "index.json"
COMPRESSIONS = ("lzf", "gzip", "none")
HALF_TOLERANCE = 1e-3
GROUP_RESERVED = ("n_frames", "features", "grip_version")


def group_name(sequence_id: str) -> str:
    """The HDF5 group of a sequence under ``/sequences``: its id with ``%`` and ``/`` percent-escaped.

    Dataset ids nest (GRAB ``s1/mug_drink_1``, InterCap ``01/01/Seg_0``); an HDF5 name with ``/`` would
    be a path of groups, so the id is escaped, reversibly and one to one; ids without ``%`` or ``/``
    are their own group name. The index keeps the ids themselves.
    """
    return sequence_id.replace("%", "%25").replace("/", "%2F")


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
