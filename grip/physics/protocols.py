"""Named physics protocols: the simulation settings a check runs with, and the three readings of each run.

- ``grip`` (the default, calibrated on ground truth): soft finger pads (contact stiffness 3,000 N/m,
  damping 30 N s/m), object 0.2 kg, Coulomb friction 1.0, refitted V-HACD hulls at 100,000 voxels. These
  are the settings the synthetic data's gates accept grasps with (``grip.synth.gates.SYNTH_PHYSICS``), so
  ground truth and generated hands are read the same way. A rigid static hand cannot squeeze: with rigid
  contacts (stiffness 0) a held object rests only where it is caged or wedged, and sub-millimetre details
  decide. Measured on the demo's carried ground-truth frames (48 frames, object frame): 1 s hold 47/48
  with these pads, and see the model card for the rigid-contact and other settings.
- ``grasptta``: the displacement protocol of GraspTTA / ObMan: rigid contacts, object 1 kg, friction 3,
  V-HACD at 1,000 voxels; its number is the displacement after 35 steps.

Each run gives three readings (``protocol_readings``): the GRIP paper's rule (< 1 mm after 5 steps), the
35-step displacement, and the 1 s hold (< 2 cm).
"""

from __future__ import annotations

from typing import Any

from grip.physics.stability import PhysicsConfig

DEFAULT_PROTOCOL = "grip"
PROTOCOLS: dict[str, PhysicsConfig] = {
    "grip": PhysicsConfig(contact_stiffness=3000.0, contact_damping=30.0, rest_steps=12),
    "grasptta": PhysicsConfig(mass=1.0, friction=3.0, vhacd_resolution=1_000),
}


def protocol_config(name: str) -> PhysicsConfig:
    """The simulation settings of the protocol ``name`` (one of ``PROTOCOLS``)."""
    if name not in PROTOCOLS:
        raise ValueError(f"unknown physics protocol {name!r}: choose one of {', '.join(PROTOCOLS)}")
    return PROTOCOLS[name]


def protocol_readings(config: PhysicsConfig) -> dict[str, dict[str, Any]]:
    """The three readings of one run and their parameters, for every physics JSON."""
    return {
        "rule": {
            "steps": config.rule_steps,
            "threshold_mm": config.rule_threshold * 1000,
            "meaning": "stable when the object's centre of mass moves less than the threshold (GRIP paper)",
        },
        "displacement": {
            "steps": config.protocol_steps,
            "meaning": "centre-of-mass displacement after these steps, as a number (GraspTTA / ObMan)",
        },
        "hold": {
            "seconds": config.hold_seconds,
            "threshold_mm": config.hold_threshold * 1000,
            "meaning": "held when the object moves less than the threshold in this time",
        },
    }
