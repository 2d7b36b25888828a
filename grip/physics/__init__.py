"""Physics: the pybullet world (``stability``, DIRECT mode; convex decompositions in ``vhacd``) and the physics
stage on a sequence's contact frames (``sequence``, ``grip check-physics`` in ``cli``).

The names are imported on first use (PEP 562), so ``grip check-physics --help`` loads no pybullet or torch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from grip.lazy import lazy_names

_STABILITY = (
    "MassProperties",
    "PhysicsConfig",
    "StabilityChecker",
    "StabilityReading",
    "StabilityReadings",
    "free_fall_displacement",
    "mass_properties",
)
_LAZY = (
    dict.fromkeys(_STABILITY, "grip.physics.stability")
    | dict.fromkeys(("Decomposition", "VhacdSettings", "decompose"), "grip.physics.vhacd")
    | dict.fromkeys(("SequencePhysics", "check_sequence_physics", "select_frames"), "grip.physics.sequence")
)

if TYPE_CHECKING:
    from grip.physics.sequence import SequencePhysics, check_sequence_physics, select_frames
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

__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())

__all__ = [
    "Decomposition",
    "MassProperties",
    "PhysicsConfig",
    "SequencePhysics",
    "StabilityChecker",
    "StabilityReading",
    "StabilityReadings",
    "VhacdSettings",
    "check_sequence_physics",
    "decompose",
    "free_fall_displacement",
    "mass_properties",
    "select_frames",
]
