"""Model files for inference: where they are (``resolve_weights``), what they need (the body model, the
sensor config, from the header) and the digest that names a network not loaded from a file. Whether a file
is the one its card names is ``grip.models.verify.verify_weights``, called at every load.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import torch
from torch import nn

from grip.body import load_body_model
from grip.body.base import BodyModel
from grip.models import ModelFileError, read_header
from grip.models.config import to_json
from grip.paths import DEFAULT_WEIGHTS
from grip.sensors.features import SensorConfig


class MissingWeightsError(FileNotFoundError):
    """A model file that was asked for (or the default one) does not exist; the message names the way out."""


def state_digest(model: nn.Module) -> str:
    """``"state:"`` + sha256 of a network's config and weights, for one not loaded from a file."""
    digest = hashlib.sha256(json.dumps(to_json(model.config), sort_keys=True).encode())
    for name, tensor in sorted(model.state_dict().items()):
        digest.update(name.encode())
        digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return "state:" + digest.hexdigest()


def resolve_weights(kind: str, path: str | Path | None = None, required: bool = True) -> Path | None:
    """The model file of ``kind``: ``path`` when given (it must exist), else ``DEFAULT_WEIGHTS[kind]``;
    an absent default raises ``MissingWeightsError`` when ``required``, else gives None."""
    if path is not None:
        if not Path(path).is_file():
            raise MissingWeightsError(f"{kind} weights {path} do not exist")
        return Path(path)
    default = DEFAULT_WEIGHTS[kind]
    if default.is_file():
        return default
    if required:
        raise MissingWeightsError(
            f"no {kind} weights were given and the default {default} is absent: pass --{kind} PATH "
            f"(the model.safetensors that `grip train {kind}` writes)"
        )
    return None


def sensor_config_of(path: str | Path) -> SensorConfig:
    """The sensor config a model file's network reads (from its header's input spec)."""
    return SensorConfig(**read_header(path)["spec"]["sensor"])


def body_for_weights(path: str | Path, smplx_dir: str | Path | None = None, dtype=torch.float32) -> BodyModel:
    """The body model a model file was trained for (its header's ``body_model`` id: Anny, or SMPL-X of a
    gender, which needs ``smplx_dir``); ``load_model`` then checks the exact id."""
    body_id = str(read_header(path)["spec"]["body_model"])
    if body_id.startswith("anny"):
        return load_body_model("anny", dtype=dtype)
    if body_id.startswith("smplx-"):
        return load_body_model("smplx", model_dir=smplx_dir, gender=body_id.split("-")[1], dtype=dtype)
    raise ModelFileError(f"{path}: trained for body model {body_id!r}, which grip cannot load")
