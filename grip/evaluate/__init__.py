"""Evaluation: per-sequence metrics and physics (``sequence``), baselines (``baselines``), the paper's tables
(``tables``), the dataset report (``report``) and their CLIs (``cli``).

The names are imported on first use (PEP 562), so the evaluation commands' ``--help`` loads no torch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from grip.lazy import lazy_names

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


__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())


__all__ = [
    "HandEvaluator",
    "HandPosing",
    "PosedHands",
    "SequenceMetrics",
    "SequencePhysics",
    "check_sequence_physics",
    "select_frames",
]
