"""Training of CNet, RNet and ANet from feature shards (generic loop, resume, logs, curves).

The names are imported on first use (PEP 562), so ``grip train --help`` loads no torch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from grip.lazy import lazy_names

_LAZY = {"rnet_inputs_from_cnet": "grip.train.data", "sensor_config_from_shards": "grip.sensors.precompute"}
_TRAINER = ("TrainConfig", "TrainResult", "fit", "train_anet", "train_cnet", "train_rnet")
_LAZY |= dict.fromkeys(_TRAINER, "grip.train.trainer")

if TYPE_CHECKING:
    from grip.sensors.precompute import sensor_config_from_shards
    from grip.train.data import rnet_inputs_from_cnet
    from grip.train.trainer import TrainConfig, TrainResult, fit, train_anet, train_cnet, train_rnet


__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())


__all__ = [
    "TrainConfig",
    "TrainResult",
    "fit",
    "rnet_inputs_from_cnet",
    "sensor_config_from_shards",
    "train_anet",
    "train_cnet",
    "train_rnet",
]
