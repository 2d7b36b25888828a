"""The hand sensors of GRIP (paper sections 3.2-3.3): ambient, proximity, future cues."""

from grip.sensors.features import SensorConfig, SensorFeatures, compute_sensors
from grip.sensors.hemisphere import hemisphere_points

__all__ = ["SensorConfig", "SensorFeatures", "compute_sensors", "hemisphere_points"]
