"""Feature shards, the training reader: ``ShardDataset``, every frame's window of features (random access).

Files are opened lazily in each process (safe with DataLoader workers), with an LRU of open files and of
decoded chunk blocks. The windows are ``grip.data.windows.window_frames``; the format: ``grip.data.shards``.
"""

from __future__ import annotations

import os
from collections import OrderedDict
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import torch
from torch.utils.data import Dataset

from grip.data.shard_format import INDEX_NAME, ShardFormatError
from grip.data.shard_reader import dataset_handle, open_hdf5, read_index, read_slice, sequence_group
from grip.data.windows import window_frames

_MAX_HANDLES = 256  # open h5py datasets kept per ShardDataset and process (each small: HDF5's chunk cache is off)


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
        frames = window_frames(int(self._frames[s]), self.future, self.past, at=t)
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
            block = read_slice(self._handle(s, name), self.sequences[s], name, frames)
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
        node = dataset_handle(path, sequence_group(path, self._file(shard), sid), sid, name, n_frames)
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
        f = self._files[shard] = open_hdf5(self.folder / shard, rdcc_nbytes=0)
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
