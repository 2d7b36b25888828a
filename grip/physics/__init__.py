"""Physics checks: does a static hand (and body, table) hold the object? pybullet, DIRECT mode (``stability``)."""

from grip.physics.stability import (
    MassProperties,
    PhysicsConfig,
    StabilityChecker,
    StabilityReading,
    StabilityReadings,
    free_fall_displacement,
    mass_properties,
)
from grip.physics.vhacd import Decomposition, VhacdSettings, decompose

__all__ = [
    "Decomposition",
    "MassProperties",
    "PhysicsConfig",
    "StabilityChecker",
    "StabilityReading",
    "StabilityReadings",
    "VhacdSettings",
    "decompose",
    "free_fall_displacement",
    "mass_properties",
]
