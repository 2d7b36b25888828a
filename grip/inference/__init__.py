"""Inference: the GRIP pipeline (ANet -> sensors -> CNet -> recomputed proximity -> RNet), batched and streaming.

``DEFAULT_WEIGHTS`` are the model files ``grip predict`` uses when no path is given: released
weights belong in ``grip/models/weights/``; until they are there, a run without ``--cnet``
stops with ``MissingWeightsError`` naming the path.

Modules: ``pipeline`` (``Pipeline``, batched), ``streaming`` (frame by frame), ``steps`` (the
per-stage pieces both share, and ``Prediction``), ``weights`` (model files), ``upgrade`` (writing
upgraded sequence files), ``stages`` (one stage at a time, for the workflow), ``cli``.

The pipeline's names are imported on first use (PEP 562), so ``grip --help`` and this package's
command-line parsers load no torch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from grip.lazy import lazy_names
from grip.paths import DEFAULT_WEIGHTS, WEIGHTS_DIR

MIRROR_MODES = ("none", "left", "average")  # ``Pipeline``'s ``mirror`` (grip.sensors.mirror)
DEFAULT_MIRROR = "none"  # grip predict's, the stages' and the workflow's

_LAZY = {"Pipeline": "grip.inference.pipeline"}
_LAZY |= dict.fromkeys(("PredictReport", "predict_many", "upgraded_sequence"), "grip.inference.upgrade")
_LAZY |= dict.fromkeys(
    ("MissingWeightsError", "body_for_weights", "resolve_weights", "sensor_config_of", "state_digest"),
    "grip.inference.weights",
)
_STEPS = ("FPS", "Prediction", "anet_step", "body_rot6d", "denoise_arms", "object_velocity", "refine")
_LAZY |= dict.fromkeys((*_STEPS, "replace_joints", "timed", "with_rotvec"), "grip.inference.steps")
_LAZY |= dict.fromkeys(("FrameOutput", "StreamingPredictor", "stream_sequence"), "grip.inference.streaming")

if TYPE_CHECKING:
    from grip.inference.pipeline import Pipeline
    from grip.inference.steps import (
        FPS,
        Prediction,
        anet_step,
        body_rot6d,
        denoise_arms,
        object_velocity,
        refine,
        replace_joints,
        timed,
        with_rotvec,
    )
    from grip.inference.streaming import FrameOutput, StreamingPredictor, stream_sequence
    from grip.inference.upgrade import PredictReport, predict_many, upgraded_sequence
    from grip.inference.weights import (
        MissingWeightsError,
        body_for_weights,
        resolve_weights,
        sensor_config_of,
        state_digest,
    )


__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())


__all__ = [
    "DEFAULT_MIRROR",
    "DEFAULT_WEIGHTS",
    "FPS",
    "MIRROR_MODES",
    "WEIGHTS_DIR",
    "FrameOutput",
    "MissingWeightsError",
    "Pipeline",
    "PredictReport",
    "Prediction",
    "StreamingPredictor",
    "anet_step",
    "body_for_weights",
    "body_rot6d",
    "denoise_arms",
    "object_velocity",
    "predict_many",
    "refine",
    "replace_joints",
    "resolve_weights",
    "sensor_config_of",
    "state_digest",
    "stream_sequence",
    "timed",
    "upgraded_sequence",
    "with_rotvec",
]
