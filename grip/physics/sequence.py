"""The physics stage (``grip check-physics``): is the object held by both hands at a sequence's contact frames?

Every checked frame is a fresh pybullet world with the object dynamic at its pose and both hands
static, each split into one concave mesh per bone (Bullet keeps at most four contacts per body pair, see
``grip.body.hand_meshes.static_meshes``); only bones with a vertex within ``PHYSICS_REACH`` of the object
are added. Nothing else (no body, no table) is static. Gravity is world -z, or the object's own -z
(``gravity_world=False``, the older protocol on objects in their canonical frame).

Hands are posed by ``grip.data.posing.HandPosing`` (closed surfaces (T, 2, V + 1, 3), world frame, metres);
the checked frames are the contact frames (the sequence's ``contact`` labels, else where a hand vertex is
within ``grip.data.posing.CONTACT_REACH`` of the object), subsampled by ``select_frames``.
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import numpy as np
import torch
import trimesh

from grip.body.base import HANDS, BodyModel
from grip.body.hand_meshes import HandBones
from grip.data.jsonable import json_ready
from grip.data.posing import HandPosing, PosedHands, contact_mask, signed_distances
from grip.data.sequence import Sequence
from grip.geometry.distance import MeshDistance
from grip.physics.stability import PhysicsConfig, StabilityChecker, StabilityReadings

PHYSICS_REACH = 0.01  # m: hand bones with no vertex this close to the object are left out of the world
MM = 1000.0


def select_frames(mask: np.ndarray, every: int = 3, max_frames: int = 40) -> np.ndarray:
    """(K,) frame indices: the True frames of a (T,) mask, every ``every``-th, at most ``max_frames`` evenly spaced."""
    if every < 1 or max_frames < 0:
        raise ValueError(f"every must be >= 1 and max_frames >= 0, got {every} and {max_frames}")
    frames = np.flatnonzero(np.asarray(mask, dtype=bool))[::every]
    if len(frames) > max_frames:
        frames = frames[np.unique(np.round(np.linspace(0, len(frames) - 1, max_frames)).astype(np.int64))]
    return frames


class SequencePhysics:
    """Stability of the object held by both (static, per-bone) hands at chosen frames of a sequence."""

    def __init__(
        self, body: BodyModel, shape: np.ndarray, mesh: trimesh.Trimesh, config: PhysicsConfig | None = None
    ) -> None:
        self.config = config if config is not None else PhysicsConfig()
        self.checker = StabilityChecker(np.asarray(mesh.vertices), np.asarray(mesh.faces), self.config)
        shape_t = torch.as_tensor(np.asarray(shape), dtype=body.dtype)
        self.hands = [HandBones(body, shape_t, side) for side in HANDS]

    def __enter__(self) -> SequencePhysics:
        return self

    def __exit__(self, *exc: object) -> None:
        self.checker.close()

    def static_meshes(self, surfaces: np.ndarray, sd: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """One frame's (2, V + 1, 3) world surfaces and (2, V + 1) signed distances -> per-bone static meshes."""
        return [
            mesh for h, hand in enumerate(self.hands) for mesh in hand.static_meshes(surfaces[h], sd[h] < PHYSICS_REACH)
        ]

    def check(
        self, seq: Sequence, hands: PosedHands, sd: np.ndarray, frames: np.ndarray, gravity_world: bool = True
    ) -> StabilityReadings:
        """Readings (K,) at ``frames`` (K,) of hands posed over the sequence, with (T, 2, V + 1) distances."""
        readings = []
        for t in np.asarray(frames, dtype=np.int64):
            rotation = seq.object_rotation[t].astype(np.float64)
            down = np.array([0.0, 0.0, -1.0])
            gravity = down if gravity_world else rotation @ down
            meshes = self.static_meshes(hands.surfaces[t], sd[t])
            readings.append(self.checker.check(meshes, rotation, seq.object_transl[t].astype(np.float64), gravity))
        return StabilityReadings.stack(readings)


def physics_arrays(frames: np.ndarray, readings: StabilityReadings) -> dict[str, np.ndarray]:
    """Per-frame arrays for an ``.npz``: ``frames`` (K,) and every reading field (K,) (m, rad, bool)."""
    return {"frames": np.asarray(frames, dtype=np.int64)} | {k: np.asarray(v) for k, v in vars(readings).items()}


def physics_summary(frames: np.ndarray, readings: StabilityReadings, config: PhysicsConfig) -> dict[str, Any]:
    """Shares and means of K readings (None where K = 0), failing frames (rule, hold), the config."""
    n = len(frames)

    def share(flags: np.ndarray) -> float | None:
        return float(np.mean(flags)) if n else None

    def mean_mm(values: np.ndarray) -> float | None:
        return float(MM * np.mean(values)) if n else None

    return {
        "frames_checked": n,
        "rule_stable_share": share(readings.rule_stable),
        "hold_stable_share": share(readings.hold_stable),
        "rule_displacement_mm_mean": mean_mm(readings.rule_displacement),
        "protocol_displacement_mm_mean": mean_mm(readings.protocol_displacement),
        "hold_displacement_mm_mean": mean_mm(readings.hold_displacement),
        "failing_frames": {
            "rule": [int(t) for t, ok in zip(frames, readings.rule_stable, strict=True) if not ok],
            "hold": [int(t) for t, ok in zip(frames, readings.hold_stable, strict=True) if not ok],
        },
        "physics_config": asdict(config),
    }


def check_sequence_physics(
    body: BodyModel,
    seq: Sequence,
    mesh: trimesh.Trimesh,
    distance: MeshDistance,
    config: PhysicsConfig | None = None,
    every: int = 3,
    max_frames: int = 40,
    gravity_world: bool = True,
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """``grip check-physics`` on one sequence: the hands of ``seq.pose`` at its subsampled contact frames.

    Contact frames: the file's labels, else where a hand vertex is within ``CONTACT_REACH`` of the object.
    Returns the JSON-ready summary (no timings: the same inputs give the same bytes) and the per-frame
    arrays (``physics_arrays``).
    """
    config = config if config is not None else PhysicsConfig()
    hands = HandPosing(body, seq.shape)(seq)
    sd = signed_distances(distance, seq, hands.surfaces)
    contact, source = contact_mask(seq.contact, sd[:, :, :-1])
    frames = select_frames(contact.any(axis=1), every, max_frames)
    if len(frames):
        with SequencePhysics(body, seq.shape, mesh, config) as physics:
            readings = physics.check(seq, hands, sd, frames, gravity_world)
    else:
        readings = StabilityReadings.stack([])
    summary = {
        "sequence": seq.sequence_id,
        "object_id": seq.object_id,
        "frames": seq.n_frames,
        "contact_source": source,
        "contact_frames": int(contact.any(axis=1).sum()),
        "every": every,
        "max_frames": max_frames,
        "gravity": "world -z" if gravity_world else "object -z",
        "static_bodies": "both hands, one concave mesh per bone within 1 cm of the object",
        **physics_summary(frames, readings, config),
    }
    return json_ready(summary), physics_arrays(frames, readings)
