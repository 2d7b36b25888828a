"""Evaluation: per-sequence metrics and physics (``sequence``), baselines (``baselines``), the paper's tables
(``tables``), the dataset report (``report``) and their CLIs (``cli``)."""

from grip.evaluate.sequence import (
    HandEvaluator,
    HandPosing,
    PosedHands,
    SequenceMetrics,
    SequencePhysics,
    check_sequence_physics,
    select_frames,
)

__all__ = [
    "HandEvaluator",
    "HandPosing",
    "PosedHands",
    "SequenceMetrics",
    "SequencePhysics",
    "check_sequence_physics",
    "select_frames",
]
