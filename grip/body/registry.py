"""Pick a body-model backend by name."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import torch

from grip.body.anny_backend import AnnyBody
from grip.body.base import BodyModel
from grip.body.smplx_backend import SmplxBody, resolve_model_file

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
    if name not in BACKENDS:
        raise ValueError(f"unknown body model {name!r}; choose one of {BACKENDS}")
    if name == "anny":
        return _constructed("anny", None, "neutral", dtype)
    model_file = resolve_model_file(model_dir, gender)  # the folder or GRIP_SMPLX_DIR, checked now
    return _constructed(name, str(model_file.parent), gender, dtype, model_file.stat().st_mtime_ns)


@lru_cache(maxsize=8)
def _constructed(name: str, model_dir: str | None, gender: str, dtype: torch.dtype, stamp: int = 0) -> BodyModel:
    """One model per (backend, model file and its mtime ``stamp``, gender, dtype) and process: a body model is
    never changed after its construction, and a process that runs many sequences (``grip batch``) builds it once
    (Anny: about 1 s)."""
    if name == "anny":
        return AnnyBody(dtype=dtype)
    return SmplxBody(model_dir, gender=gender, dtype=dtype)
