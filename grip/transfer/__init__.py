"""Grasp transfer (the paper's supplementary application): the same body motion with another object.

The library is ``core`` (placing the new object, running the pipeline, scoring); ``cli`` registers
``grip transfer``. The names are imported on first use (PEP 562), so ``grip transfer --help`` loads no torch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from grip.lazy import lazy_names

_NAMES = ("closest_hand_point", "contact_shift", "matched_mesh", "run_transfer", "size_of", "transfer_sequence")
_LAZY = dict.fromkeys(_NAMES, "grip.transfer.core")

if TYPE_CHECKING:
    from grip.transfer.core import (
        closest_hand_point,
        contact_shift,
        matched_mesh,
        run_transfer,
        size_of,
        transfer_sequence,
    )

__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())

__all__ = ["closest_hand_point", "contact_shift", "matched_mesh", "run_transfer", "size_of", "transfer_sequence"]
