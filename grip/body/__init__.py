"""Body models with real hands: one interface (``BodyModel``), Anny and SMPL-X backends.

Names are imported on first use (PEP 562): a command-line parser in this package loads no torch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from grip.lazy import lazy_names

_LAZY: dict[str, str] = {}
_LAZY |= dict.fromkeys(("FINGERS", "HANDS", "BodyModel", "HandPose", "HandSpec"), "grip.body.base")
_LAZY |= dict.fromkeys(("load_body_model",), "grip.body.registry")

if TYPE_CHECKING:
    from grip.body.base import FINGERS, HANDS, BodyModel, HandPose, HandSpec
    from grip.body.registry import load_body_model

__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())

__all__ = ["FINGERS", "HANDS", "BodyModel", "HandPose", "HandSpec", "load_body_model"]
