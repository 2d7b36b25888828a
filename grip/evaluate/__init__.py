"""Evaluation: per-sequence metrics (``sequence``), baselines (``baselines``), the paper's tables (``tables``),
the dataset report (``report``) and their CLIs (``cli``). The hand posing they share is
``grip.data.posing``; the physics stage is ``grip.physics.sequence``.

The names are imported on first use (PEP 562), so the evaluation commands' ``--help`` loads no torch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from grip.lazy import lazy_names

_LAZY = dict.fromkeys(("HandEvaluator", "SequenceMetrics"), "grip.evaluate.sequence")

if TYPE_CHECKING:
    from grip.evaluate.sequence import HandEvaluator, SequenceMetrics


__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())


__all__ = ["HandEvaluator", "SequenceMetrics"]
