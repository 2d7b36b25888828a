"""Chunks of sequences: the unit of work of the workflow's per-sequence stages (one job, one process per chunk).

A chunk holds sequences of one object, so the object's mesh, distance structure and collision shape load once
per job. An object's sequences are spread over ``ceil(n / size)`` chunks by a hash of the sequence id (CRC-32),
not by their order: adding or removing a sequence changes only its own chunk (unless the object's chunk count
changes), so an incremental run reruns that chunk alone. Chunks hold about ``size`` sequences (the hash spreads
them evenly on average, not exactly).
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Mapping
from dataclasses import dataclass


@dataclass(frozen=True)
class Chunk:
    """One job's sequences: ``index`` (unique in the plan, for rule names), ``name`` (``<object>.<k>``, for logs)."""

    index: int
    name: str
    object_id: str
    members: tuple[str, ...]


def bucket_of(sequence_id: str, buckets: int) -> int:
    """The chunk of ``sequence_id`` among its object's ``buckets`` (stable across runs and machines)."""
    return zlib.crc32(sequence_id.encode("utf-8")) % buckets


def plan_chunks(objects: Mapping[str, str], size: int) -> list[Chunk]:
    """Chunks of ``objects`` (sequence id -> object id), per object in object order; members in table order.

    ValueError for a size below 1. Empty chunks (the hash put no sequence there) are left out.
    """
    if size < 1:
        raise ValueError(f"chunk size must be at least 1, got {size}")
    by_object: dict[str, list[str]] = {}
    for sequence, object_id in objects.items():
        by_object.setdefault(object_id, []).append(sequence)
    chunks: list[Chunk] = []
    for object_id in sorted(by_object):
        members = by_object[object_id]
        buckets = math.ceil(len(members) / size)
        for k in range(buckets):
            chosen = tuple(s for s in members if bucket_of(s, buckets) == k)
            if chosen:
                chunks.append(Chunk(len(chunks), f"{object_id}.{k}", object_id, chosen))
    return chunks
