"""Inference: the GRIP pipeline (ANet -> sensors -> CNet -> recomputed proximity -> RNet), batched and streaming.

``DEFAULT_WEIGHTS`` are the model files ``grip predict`` uses when no path is given: released
weights belong in ``grip/models/weights/``; until they are there, a run without ``--cnet``
stops with ``MissingWeightsError`` naming the path.

The pipeline's names are imported on first use (PEP 562), so ``grip --help`` and this package's
command-line parsers load no torch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from grip.lazy import lazy_names
from grip.paths import DEFAULT_WEIGHTS, WEIGHTS_DIR

_LAZY = dict.fromkeys(("MissingWeightsError", "Pipeline", "Prediction", "PredictReport", "body_for_weights",
                       "resolve_weights", "upgraded_sequence"), "grip.inference.predict")  # fmt: skip
_LAZY |= dict.fromkeys(("FrameOutput", "StreamingPredictor", "stream_sequence"), "grip.inference.streaming")

if TYPE_CHECKING:
    from grip.inference.predict import (
        MissingWeightsError,
        Pipeline,
        Prediction,
        PredictReport,
        body_for_weights,
        resolve_weights,
        upgraded_sequence,
    )
    from grip.inference.streaming import FrameOutput, StreamingPredictor, stream_sequence


__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())


__all__ = [
    "DEFAULT_WEIGHTS",
    "WEIGHTS_DIR",
    "FrameOutput",
    "MissingWeightsError",
    "Pipeline",
    "PredictReport",
    "Prediction",
    "StreamingPredictor",
    "body_for_weights",
    "resolve_weights",
    "stream_sequence",
    "upgraded_sequence",
]
