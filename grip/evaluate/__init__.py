"""Evaluation: per-sequence metrics and physics (``sequence``), baselines (``baselines``), the paper's tables
(``tables``), the dataset report (``report``) and their CLIs (``cli``).

The names are imported on first use (PEP 562), so the evaluation commands' ``--help`` loads no torch.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

_LAZY = dict.fromkeys(("HandEvaluator", "HandPosing", "PosedHands", "SequenceMetrics", "SequencePhysics",
                       "check_sequence_physics", "select_frames"), "grip.evaluate.sequence")  # fmt: skip

if TYPE_CHECKING:
    from grip.evaluate.sequence import (
        HandEvaluator,
        HandPosing,
        PosedHands,
        SequenceMetrics,
        SequencePhysics,
        check_sequence_physics,
        select_frames,
    )


def __getattr__(name: str) -> Any:
    """Import an evaluation name from ``grip.evaluate.sequence`` on first access."""
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(_LAZY[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


__all__ = [
    "HandEvaluator",
    "HandPosing",
    "PosedHands",
    "SequenceMetrics",
    "SequencePhysics",
    "check_sequence_physics",
    "select_frames",
]
