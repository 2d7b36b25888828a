"""The hand sensors of GRIP (paper sections 3.2-3.3): ambient, proximity, future cues.

Names are imported on first use (PEP 562): a command-line parser in this package loads no torch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from grip.lazy import lazy_names

_LAZY: dict[str, str] = {}
_LAZY |= dict.fromkeys(("SensorConfig", "SensorFeatures", "compute_sensors"), "grip.sensors.features")
_LAZY |= dict.fromkeys(("hemisphere_points",), "grip.sensors.hemisphere")

if TYPE_CHECKING:
    from grip.sensors.features import SensorConfig, SensorFeatures, compute_sensors
    from grip.sensors.hemisphere import hemisphere_points

__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())

__all__ = ["SensorConfig", "SensorFeatures", "compute_sensors", "hemisphere_points"]
