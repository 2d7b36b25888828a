"""Inference: the GRIP pipeline (ANet -> sensors -> CNet -> recomputed proximity -> RNet), batched and streaming.

``DEFAULT_WEIGHTS`` are the model files ``grip predict`` uses when no path is given: released
weights belong in ``grip/models/weights/``; until they are there, a run without ``--cnet``
stops with ``MissingWeightsError`` naming the path.
"""

from grip.paths import PACKAGE_DIR

WEIGHTS_DIR = PACKAGE_DIR / "models" / "weights"
DEFAULT_WEIGHTS = {kind: WEIGHTS_DIR / f"{kind}.safetensors" for kind in ("cnet", "rnet", "anet")}

from grip.inference.predict import (  # noqa: E402  (after the constants predict.py reads)
    MissingWeightsError,
    Pipeline,
    Prediction,
    PredictReport,
    body_for_weights,
    resolve_weights,
    upgraded_sequence,
)
from grip.inference.streaming import FrameOutput, StreamingPredictor, stream_sequence  # noqa: E402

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
