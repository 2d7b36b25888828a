"""Where torch runs: the device a command asked for and the threads a block uses; what a process keeps for its
next commands (``ProcessCache``)."""

from __future__ import annotations

import contextlib
from collections import OrderedDict
from collections.abc import Callable, Hashable, Iterator
from typing import Generic, TypeVar

import torch

V = TypeVar("V")


def resolve_device(name: str) -> torch.device:
    """A torch device; "cuda..." only when CUDA is available."""
    device = torch.device(name)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise RuntimeError(f"device {name!r} was asked for but CUDA is not available here")
    return device


@contextlib.contextmanager
def torch_threads(count: int | None) -> Iterator[None]:
    """Run the block with ``count`` torch intra-op threads (None: unchanged), then restore the setting.

    Per-frame work (ANet's steps, the streaming path, posing for previews) is small products at
    small batches: a second OpenMP thread does not speed them up, and its waits slow them down
    whenever another process uses the cores (measured on the 2-core benchmark machine under load:
    streaming median 55 frames/s with one thread, 41 with two).
    """
    before = torch.get_num_threads()
    if count is None or count == before:
        yield
        return
    torch.set_num_threads(count)
    try:
        yield
    finally:
        torch.set_num_threads(before)


class ProcessCache(Generic[V]):
    """The last ``size`` values ``get`` built, the least recently used dropped first: what one process builds once
    and its next commands reuse (the sequences of a chunk job: one subject's rigs, one stage's pipeline)."""

    def __init__(self, size: int) -> None:
        self.size = size
        self._values: OrderedDict[Hashable, V] = OrderedDict()

    def get(self, key: Hashable, build: Callable[[], V]) -> V:
        """The value kept under ``key``, else ``build()`` kept under it."""
        if key in self._values:
            self._values.move_to_end(key)
            return self._values[key]
        value = self._values[key] = build()
        while len(self._values) > self.size:
            self._values.popitem(last=False)
        return value

    def clear(self) -> None:
        self._values.clear()

    def __len__(self) -> int:
        return len(self._values)
