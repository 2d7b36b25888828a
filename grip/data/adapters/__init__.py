"""Dataset adapters: dataset files -> canonical sequences (docs/sequence_format.md).

``get_adapter(name, **options)`` builds one by name (``generic``, ``grab``,
``intercap``, ``mogaze``, ``behave``, ``skeleton``); see ``grip.data.adapters.base`` for the interface.
"""

from __future__ import annotations

from typing import Any

from grip.data.adapters.base import Adapter, AdapterError, SequenceEntry, check_sequence_id, sequence_path
from grip.data.adapters.behave import BehaveAdapter, SmplhModelError
from grip.data.adapters.generic import GenericAdapter
from grip.data.adapters.grab import GrabAdapter
from grip.data.adapters.intercap import InterCapAdapter
from grip.data.adapters.mogaze import MogazeAdapter
from grip.data.adapters.skeleton import SkeletonAdapter

ADAPTERS: dict[str, type[Adapter]] = {
    GenericAdapter.name: GenericAdapter,
    GrabAdapter.name: GrabAdapter,
    InterCapAdapter.name: InterCapAdapter,
    MogazeAdapter.name: MogazeAdapter,
    BehaveAdapter.name: BehaveAdapter,
    SkeletonAdapter.name: SkeletonAdapter,
}


def get_adapter(name: str, **options: Any) -> Adapter:
    """The adapter called ``name``, built with ``options`` (e.g. ``smplx_dir=...``)."""
    if name not in ADAPTERS:
        raise ValueError(f"unknown dataset adapter {name!r}; known: {sorted(ADAPTERS)}")
    return ADAPTERS[name](**options)


__all__ = [
    "ADAPTERS",
    "Adapter",
    "AdapterError",
    "BehaveAdapter",
    "GenericAdapter",
    "GrabAdapter",
    "InterCapAdapter",
    "MogazeAdapter",
    "SequenceEntry",
    "SkeletonAdapter",
    "SmplhModelError",
    "check_sequence_id",
    "get_adapter",
    "sequence_path",
]
