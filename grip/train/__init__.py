"""Training of CNet, RNet and ANet from feature shards (generic loop, resume, logs, curves)."""

from grip.train.data import rnet_inputs_from_cnet, sensor_config_from_shards
from grip.train.trainer import TrainConfig, TrainResult, fit, train_anet, train_cnet, train_rnet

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
