"""Training of CNet, RNet and ANet from feature shards (generic loop, resume, logs, curves).

The names are imported on first use (PEP 562), so ``grip train --help`` loads no torch.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

_LAZY = dict.fromkeys(("rnet_inputs_from_cnet", "sensor_config_from_shards"), "grip.train.data")
_LAZY |= dict.fromkeys(("TrainConfig", "TrainResult", "fit", "train_anet", "train_cnet", "train_rnet"),
                       "grip.train.trainer")  # fmt: skip

if TYPE_CHECKING:
    from grip.train.data import rnet_inputs_from_cnet, sensor_config_from_shards
    from grip.train.trainer import TrainConfig, TrainResult, fit, train_anet, train_cnet, train_rnet


def __getattr__(name: str) -> Any:
    """Import a training name from its module on first access."""
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(_LAZY[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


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
