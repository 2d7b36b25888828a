"""Physics: the pybullet world (``stability``, DIRECT mode; convex decompositions in ``vhacd``) and the physics
stage on a sequence's carried and supported frames (``frames`` picks them, ``sequence`` checks them,
``grip check-physics`` in ``cli``), under a named protocol (``protocols``).

The names are imported on first use (PEP 562), so ``grip check-physics --help`` loads no pybullet or torch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from grip.lazy import lazy_names

_STABILITY = (
    "MassProperties",
    "ObjectShape",
    "PhysicsConfig",
    "StabilityChecker",
    "StabilityReading",
    "StabilityReadings",
    "Support",
    "free_fall_displacement",
    "mass_properties",
    "object_shape",
)
_LAZY = (
    dict.fromkeys(_STABILITY, "grip.physics.stability")
    | dict.fromkeys(("Decomposition", "VhacdSettings", "decompose"), "grip.physics.vhacd")
    | dict.fromkeys(("SequencePhysics", "check_sequence_physics", "plan_frames"), "grip.physics.sequence")
    | dict.fromkeys(("FrameKinds", "frame_kinds", "select_frames"), "grip.physics.frames")
    | dict.fromkeys(("DEFAULT_PROTOCOL", "PROTOCOLS", "protocol_config"), "grip.physics.protocols")
)

if TYPE_CHECKING:
    from grip.physics.frames import FrameKinds, frame_kinds, select_frames
    from grip.physics.protocols import DEFAULT_PROTOCOL, PROTOCOLS, protocol_config
    from grip.physics.sequence import SequencePhysics, check_sequence_physics, plan_frames
    from grip.physics.stability import (
        MassProperties,
        ObjectShape,
        PhysicsConfig,
        StabilityChecker,
        StabilityReading,
        StabilityReadings,
        Support,
        free_fall_displacement,
        mass_properties,
        object_shape,
    )
    from grip.physics.vhacd import Decomposition, VhacdSettings, decompose

__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())

__all__ = [
    "DEFAULT_PROTOCOL",
    "PROTOCOLS",
    "Decomposition",
    "FrameKinds",
    "MassProperties",
    "ObjectShape",
    "PhysicsConfig",
    "SequencePhysics",
    "StabilityChecker",
    "StabilityReading",
    "StabilityReadings",
    "Support",
    "VhacdSettings",
    "check_sequence_physics",
    "decompose",
    "frame_kinds",
    "free_fall_displacement",
    "mass_properties",
    "object_shape",
    "plan_frames",
    "protocol_config",
    "select_frames",
]
