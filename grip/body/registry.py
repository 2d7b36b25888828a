"""Pick a body-model backend by name."""

from __future__ import annotations

from pathlib import Path

import torch

from grip.body.anny_backend import AnnyBody
from grip.body.base import BodyModel
from grip.body.smplx_backend import SmplxBody

BACKENDS = ("anny", "smplx")


def load_body_model(
    name: str = "anny", model_dir: str | Path | None = None, gender: str = "neutral", dtype: torch.dtype = torch.float32
) -> BodyModel:
    """Construct a body model.

    Args:
        name: "anny" (default, open) or "smplx" (needs the user's model files).
        model_dir: SMPL-X only: the folder holding ``SMPLX_{NEUTRAL,MALE,FEMALE}.npz``.
        gender: SMPL-X only: "neutral", "male" or "female".
    """
    if name == "anny":
        return AnnyBody(dtype=dtype)
    if name == "smplx":
        return SmplxBody(model_dir, gender=gender, dtype=dtype)
    raise ValueError(f"unknown body model {name!r}; choose one of {BACKENDS}")
