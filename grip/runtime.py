"""Where torch runs: the device a command asked for and the threads a block uses."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch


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
