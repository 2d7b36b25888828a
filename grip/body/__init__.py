"""Body models with real hands: one interface (``BodyModel``), Anny and SMPL-X backends."""

from grip.body.base import FINGERS, HANDS, BodyModel, HandPose, HandSpec
from grip.body.registry import load_body_model

__all__ = ["FINGERS", "HANDS", "BodyModel", "HandPose", "HandSpec", "load_body_model"]
