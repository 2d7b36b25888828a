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

This module is the entry point: the names live in ``grip.data.shard_format`` (constants, errors,
``ShardConfig``), ``grip.data.shard_writer`` (``ShardWriter``), ``grip.data.shard_reader`` (index,
``iter_sequence``, ``open_shard``) and ``grip.data.shard_dataset`` (``ShardDataset``).
"""

from grip.data.shard_dataset import ShardDataset
from grip.data.shard_format import (
    COMPRESSIONS,
    HALF_TOLERANCE,
    INDEX_NAME,
    INDEX_SCHEMA,
    SHARD_SCHEMA,
    SHARD_SCHEMA_VERSION,
    ShardConfig,
    ShardFormatError,
)
from grip.data.shard_reader import (
    iter_sequence,
    list_sequences,
    merged_index,
    open_shard,
    read_index,
    read_provenance,
)
from grip.data.shard_writer import ShardWriter

__all__ = [
    "COMPRESSIONS",
    "HALF_TOLERANCE",
    "INDEX_NAME",
    "INDEX_SCHEMA",
    "SHARD_SCHEMA",
    "SHARD_SCHEMA_VERSION",
    "ShardConfig",
    "ShardDataset",
    "ShardFormatError",
    "ShardWriter",
    "iter_sequence",
    "list_sequences",
    "merged_index",
    "open_shard",
    "read_index",
    "read_provenance",
]
