"""The networks (CNet, RNet, ANet), their configs and input spec, losses, and model files."""

from grip.models.anet import ANet, ANetOutput
from grip.models.checkpoint import (
    ModelFileError,
    build_model,
    load_model,
    load_model_for_spec,
    read_header,
    save_model,
)
from grip.models.cnet import CNet, CNetOutput
from grip.models.config import ANetConfig, CNetConfig, InputSpec, RNetConfig, SpecMismatchError
from grip.models.handfk import CanonicalHand
from grip.models.losses import LossConfig
from grip.models.rnet import RNet

__all__ = [
    "ANet",
    "ANetConfig",
    "ANetOutput",
    "CNet",
    "CNetConfig",
    "CNetOutput",
    "CanonicalHand",
    "InputSpec",
    "LossConfig",
    "ModelFileError",
    "RNet",
    "RNetConfig",
    "SpecMismatchError",
    "build_model",
    "load_model",
    "load_model_for_spec",
    "read_header",
    "save_model",
]
