"""The physics stage (``grip check-physics``): is the object held by both hands at a sequence's contact frames?

The checked frames come from ``grip.physics.frames``: the carried frames (a hand touches the object and
the object is off its support) are the reading; the supported frames (touched while it rests) are checked
with a flat support present, touching the object's collision shape from below, and reported apart; frames
without contact are left out. Contact comes from the sequence's ``contact`` labels, else from where a hand
vertex is within ``grip.data.posing.CONTACT_REACH`` of the object. Each kind is subsampled by
``select_frames``.

Every checked frame is a fresh pybullet world in the object's frame (the object at the origin, the hands
and the support moved into its frame, gravity turned with them: the same problem as in world coordinates,
and the frame the synthetic data's gates simulate in). The object is dynamic, both hands static, each split
into one concave mesh per bone (Bullet keeps at most four contacts per body pair, see
``grip.body.hand_meshes.static_meshes``); only bones with a vertex within ``PHYSICS_REACH`` of the object
are added, and each forearm (``grip.body.forearms``) with a vertex within that reach of the object's
bounding box. Gravity is world -z, or the object's own -z (``gravity_world=False``, the older protocol on
objects in their canonical frame; supported frames are then not checked).

Hands are posed by ``grip.data.posing.HandPosing`` (closed surfaces (T, 2, V + 1, 3), world frame, metres).
The protocol (``grip.physics.protocols``) names the simulation settings; every summary carries them.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
import trimesh

from grip.body.base import HANDS, BodyModel
from grip.body.forearms import ForearmPoser
from grip.body.hand_meshes import HandBones
from grip.data.jsonable import json_ready
from grip.data.posing import HandPosing, PosedHands, contact_mask, signed_distances
from grip.data.sequence import Sequence
from grip.geometry.distance import MeshDistance
from grip.physics.frames import FrameKinds, evenly_spaced, frame_kinds, lowest_points, select_frames
from grip.physics.protocols import DEFAULT_PROTOCOL, protocol_config, protocol_readings
from grip.physics.stability import PhysicsConfig, StabilityChecker, StabilityReadings
from grip.runtime import ProcessCache

PHYSICS_REACH = 0.01  # m: hand bones with no vertex this close to the object are left out of the world
SUBJECT_CACHE_SIZE = 4  # body shapes whose ``SubjectRigs`` a process keeps (``subject_rigs``)
MM = 1000.0
UP = np.array([0.0, 0.0, 1.0])

__all__ = ["PhysicsFrames", "SequencePhysics", "check_sequence_physics", "physics_summary", "select_frames"]


@dataclass(frozen=True)
class PhysicsFrames:
    """The frames a check reads: the kinds of all T frames, the sampled carried (K1,) and supported (K2,)."""

    kinds: FrameKinds
    carried: np.ndarray
    supported: np.ndarray
    every: int
    max_frames: int
    max_supported: int

    def checked_supported(self, readings: StabilityReadings) -> np.ndarray:
        """The supported frames those readings cover (none when the check skipped them)."""
        return self.supported[: len(readings)]

    def sample(self, max_frames: int | None, max_supported: int | None) -> PhysicsFrames:
        """At most ``max_frames`` of the carried and ``max_supported`` of the supported frames of this plan, evenly
        spaced (None: all of that kind)."""
        carried = self.carried if max_frames is None else evenly_spaced(self.carried, max_frames)
        supported = self.supported if max_supported is None else evenly_spaced(self.supported, max_supported)
        return PhysicsFrames(
            self.kinds,
            carried,
            supported,
            self.every,
            self.max_frames if max_frames is None else min(max_frames, self.max_frames),
            self.max_supported if max_supported is None else min(max_supported, self.max_supported),
        )

    def left_out(self) -> dict[str, int]:
        """Frames not checked, by reason."""
        counts = self.kinds.counts()
        return {
            "no hand contact": counts["no_contact"],
            "carried, not sampled": counts["carried"] - len(self.carried),
            "supported, not sampled": counts["supported"] - len(self.supported),
        }


def plan_frames(
    seq: Sequence,
    mesh: trimesh.Trimesh,
    contact: np.ndarray,
    every: int = 3,
    max_frames: int = 40,
    max_supported: int | None = None,
) -> PhysicsFrames:
    """Kinds of the frames of ``seq`` with (T,) contact (any hand), and the sampled frames of each kind.

    ``max_supported``: at most this many supported frames (default: a third of ``max_frames``, rounded up).
    """
    max_supported = -(-max_frames // 3) if max_supported is None else max_supported
    hull = np.asarray(mesh.convex_hull.vertices)
    lowest = lowest_points(hull, seq.object_rotation, seq.object_transl)
    kinds = frame_kinds(lowest, contact)
    carried = select_frames(kinds.carried, every, max_frames)
    supported = select_frames(kinds.supported, every, max_supported)
    return PhysicsFrames(kinds, carried, supported, every, max_frames, max_supported)


@dataclass(frozen=True)
class SubjectRigs:
    """What the checks of one body shape share: its hand posing, both hands split by bone (left, right)
    and the forearms (about 0.4 s to build on Anny)."""

    posing: HandPosing
    hands: tuple[HandBones, HandBones]
    forearms: ForearmPoser


_SUBJECTS: ProcessCache[SubjectRigs] = ProcessCache(SUBJECT_CACHE_SIZE)


def subject_rigs(body: BodyModel, shape: np.ndarray) -> SubjectRigs:
    """The ``SubjectRigs`` of ``body`` with shape (S,), built once per process for the same body and shape
    values (the hand sets of one sequence, its input hands, a subject's other sequences); the last
    ``SUBJECT_CACHE_SIZE`` are kept."""
    values = np.asarray(shape)
    return _SUBJECTS.get((body, values.dtype.str, values.shape, values.tobytes()), lambda: _rigs(body, values))


def _rigs(body: BodyModel, shape: np.ndarray) -> SubjectRigs:
    shape_t = torch.as_tensor(shape, dtype=body.dtype)
    hands = (HandBones(body, shape_t, HANDS[0]), HandBones(body, shape_t, HANDS[1]))
    return SubjectRigs(HandPosing(body, shape), hands, ForearmPoser(body, shape_t))


class SequencePhysics:
    """Stability of the object held by both (static, per-bone) hands at chosen frames of a sequence."""

    def __init__(
        self, body: BodyModel, shape: np.ndarray, mesh: trimesh.Trimesh, config: PhysicsConfig | None = None
    ) -> None:
        self.config = config if config is not None else protocol_config(DEFAULT_PROTOCOL)
        self.checker = StabilityChecker(np.asarray(mesh.vertices), np.asarray(mesh.faces), self.config)
        rigs = subject_rigs(body, shape)
        self.body = body
        self.hands = list(rigs.hands)
        self.forearms = rigs.forearms
        self.reach_box = np.asarray(mesh.bounds) + np.array([[-1.0], [1.0]]) * PHYSICS_REACH  # object frame

    def __enter__(self) -> SequencePhysics:
        return self

    def __exit__(self, *exc: object) -> None:
        self.checker.close()

    def static_meshes(self, surfaces: np.ndarray, sd: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """One frame's (2, V + 1, 3) surfaces and (2, V + 1) signed distances -> per-bone static meshes, each
        (n, 3) of its own vertices and (f, 3) faces (``HandBones.static_meshes``)."""
        return [
            mesh for h, hand in enumerate(self.hands) for mesh in hand.static_meshes(surfaces[h], sd[h] < PHYSICS_REACH)
        ]

    def forearm_meshes(self, local: list[np.ndarray]) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per side (V, 3) forearm vertices in the object's frame -> the static meshes of those within reach
        (a vertex inside the object's bounding box grown by ``PHYSICS_REACH``)."""
        lo, hi = self.reach_box
        return [
            (v, faces)
            for v, faces in zip(local, self.forearms.faces, strict=True)
            if len(faces) and ((v >= lo) & (v <= hi)).all(axis=1).any()
        ]

    def check(
        self,
        seq: Sequence,
        hands: PosedHands,
        sd: np.ndarray,
        frames: np.ndarray,
        gravity_world: bool = True,
        on_support: bool = False,
        body_seq: Sequence | None = None,
    ) -> StabilityReadings:
        """Readings (K,) at ``frames`` (K,) of hands posed over the sequence, with (T, 2, V + 1) distances.

        ``on_support``: add a flat support against gravity that touches the object's collision shape from
        below (the table the object rests on). The forearms near the object are static too, posed from
        ``body_seq`` (default: ``seq``; the sequence the hands belong to). Each frame is simulated in the
        object's frame (see the module docstring).
        """
        frames = np.asarray(frames, dtype=np.int64)
        if len(frames) == 0:
            return StabilityReadings.stack([])
        body_seq = seq if body_seq is None else body_seq
        rotations = body_seq.joint_rotations(torch.float64)[frames].to(self.body.dtype)
        arms = self.forearms.vertices(rotations, torch.as_tensor(body_seq.root_transl[frames], dtype=self.body.dtype))
        readings = []
        for k, t in enumerate(frames):
            rotation = seq.object_rotation[t].astype(np.float64)
            transl = seq.object_transl[t].astype(np.float64)
            gravity = rotation.T @ -UP if gravity_world else -UP
            local = self.static_meshes(np.stack([(side - transl) @ rotation for side in hands.surfaces[t]]), sd[t])
            local += self.forearm_meshes([(side[k] - transl) @ rotation for side in arms])
            support = self.checker.resting_support(-gravity) if on_support else None
            readings.append(self.checker.check(local, np.eye(3), np.zeros(3), gravity, support=support))
        return StabilityReadings.stack(readings)

    def check_planned(
        self,
        seq: Sequence,
        hands: PosedHands,
        sd: np.ndarray,
        plan: PhysicsFrames,
        gravity_world: bool = True,
        body_seq: Sequence | None = None,
    ) -> tuple[StabilityReadings, StabilityReadings]:
        """Readings of the carried frames, and of the supported frames with their support present.

        With ``gravity_world=False`` no supported frame is checked (the support is a world surface).
        """
        carried = self.check(seq, hands, sd, plan.carried, gravity_world, body_seq=body_seq)
        supported_frames = plan.supported if gravity_world else plan.supported[:0]
        supported = self.check(seq, hands, sd, supported_frames, gravity_world, on_support=True, body_seq=body_seq)
        return carried, supported


def physics_arrays(
    plan: PhysicsFrames, carried: StabilityReadings, supported: StabilityReadings
) -> dict[str, np.ndarray]:
    """Per-frame arrays for an ``.npz``: ``frames`` (K1,) and every reading field (K1,) of the carried frames
    (m, rad, bool); the same with a ``supported_`` prefix for the supported frames (K2,)."""
    arrays = {"frames": np.asarray(plan.carried, dtype=np.int64)} | {k: np.asarray(v) for k, v in vars(carried).items()}
    arrays["supported_frames"] = np.asarray(plan.checked_supported(supported), dtype=np.int64)
    return arrays | {f"supported_{k}": np.asarray(v) for k, v in vars(supported).items()}


def readings_summary(frames: np.ndarray, readings: StabilityReadings) -> dict[str, Any]:
    """Shares and means of K readings (None where K = 0) and the failing frames (rule, hold)."""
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
    }


def physics_summary(
    plan: PhysicsFrames,
    carried: StabilityReadings,
    supported: StabilityReadings,
    config: PhysicsConfig,
    protocol: str = DEFAULT_PROTOCOL,
) -> dict[str, Any]:
    """The carried frames' readings at the top level, the supported frames' under ``supported``, what was
    checked and left out (``frame_kinds``, ``left_out``), the protocol, its readings and the config."""
    checked_supported = plan.checked_supported(supported)
    return {
        **readings_summary(plan.carried, carried),
        "supported": readings_summary(checked_supported, supported),
        "frame_kinds": plan.kinds.counts(),
        "left_out": plan.left_out() | {"supported, not checked": len(plan.supported) - len(checked_supported)},
        "protocol": protocol,
        "readings": protocol_readings(config),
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
    max_supported: int | None = None,
    protocol: str = DEFAULT_PROTOCOL,
    input_seq: Sequence | None = None,
    input_max_frames: int | None = None,
    input_max_supported: int | None = None,
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """``grip check-physics`` on one sequence: the hands of ``seq.pose`` at its subsampled carried frames,
    and at its supported frames with the support present.

    ``config``: the simulation (default: the ``protocol``'s). ``input_seq``: the same sequence with its input
    hands, checked on the same frames, or on at most ``input_max_frames`` carried and ``input_max_supported``
    supported of them, evenly spaced (None: all); its readings under ``input_hands``. Returns the JSON-ready
    summary (no timings: the same inputs give the same bytes) and the per-frame arrays (``physics_arrays``).
    """
    config = config if config is not None else protocol_config(protocol)
    hands = subject_rigs(body, seq.shape).posing(seq)
    sd = signed_distances(distance, seq, hands.surfaces)
    contact, source = contact_mask(seq.contact, sd[:, :, :-1])
    plan = plan_frames(seq, mesh, contact.any(axis=1), every, max_frames, max_supported)
    input_plan = plan.sample(input_max_frames, input_max_supported)
    empty = StabilityReadings.stack([])
    carried, supported = empty, empty
    inputs: dict[str, Any] | None = None
    if len(plan.carried) or len(plan.supported):
        with SequencePhysics(body, seq.shape, mesh, config) as physics:
            carried, supported = physics.check_planned(seq, hands, sd, plan, gravity_world)
            if input_seq is not None:
                inputs = input_physics(physics, body, seq, input_seq, distance, input_plan, gravity_world)
    elif input_seq is not None:
        inputs = readings_summary(input_plan.carried, empty) | {
            "supported": readings_summary(input_plan.supported, empty)
        }
    if inputs is not None:
        inputs |= {"max_frames": input_plan.max_frames, "max_supported": input_plan.max_supported}
    summary = {
        "sequence": seq.sequence_id,
        "object_id": seq.object_id,
        "frames": seq.n_frames,
        "contact_source": source,
        "contact_frames": int(contact.any(axis=1).sum()),
        "every": every,
        "max_frames": max_frames,
        "max_supported": plan.max_supported,
        "gravity": "world -z" if gravity_world else "object -z",
        "static_bodies": "both hands, one concave mesh per bone within 1 cm of the object; the forearms within "
        "1 cm of its bounding box; the support surface on supported frames",
        **physics_summary(plan, carried, supported, config, protocol),
    }
    if inputs is not None:
        summary["input_hands"] = inputs
    return json_ready(summary), physics_arrays(plan, carried, supported)


def input_physics(
    physics: SequencePhysics,
    body: BodyModel,
    seq: Sequence,
    input_seq: Sequence,
    distance: MeshDistance,
    plan: PhysicsFrames,
    gravity_world: bool,
) -> dict[str, Any]:
    """Readings of ``input_seq``'s hands (the input of ``seq``) on the frames ``plan`` chose for ``seq`` (or a
    ``PhysicsFrames.sample`` of them)."""
    if input_seq.n_frames != seq.n_frames:
        raise ValueError(f"input hands: {input_seq.n_frames} frames, the sequence has {seq.n_frames}")
    hands = subject_rigs(body, input_seq.shape).posing(input_seq)
    sd = signed_distances(distance, seq, hands.surfaces)
    carried, supported = physics.check_planned(seq, hands, sd, plan, gravity_world, body_seq=input_seq)
    checked = plan.checked_supported(supported)
    return readings_summary(plan.carried, carried) | {"supported": readings_summary(checked, supported)}
