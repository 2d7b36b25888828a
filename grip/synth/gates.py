"""The engine's gates, read on a written sequence: what every synthetic file it keeps must pass.

A grasp candidate passes the gates as a static pose in the object's frame (``grip.synth.grasp``,
``grip.synth.library``). The sequence composed from it is not the candidate: the second hand of
a two-handed carry is solved by IK frame by frame, fingers are interpolated, the carried object
tilts. So the same gates are read again on the frames of the composed sequence, from its own
arrays (the ground-truth hands posed by the body model in float64), before it is written:

* depth: the deepest grasping-hand vertex inside the object over every held frame (the mesh's
  distance structure: exact near the surface) is at most ``GraspConfig.max_depth``;
* volume: the exact hand-object intersection volume (manifold3d) at ``volume_frames`` held
  frames (evenly spaced, plus the deepest one) is at most ``GraspConfig.max_volume_cm3``;
* contact: on every held frame each grasping hand has the contacts of the sequence's grasp type
  (``grip.synth.grasp_types``; power: its thumb and ``min_fingers`` other finger pads within
  ``contact_threshold`` of the surface; the type is the file's ``grasp_type`` provenance);
* physics: on ``carried_checks`` evenly spaced carried frames (the object off the table) the
  object, among the static hands, passes the 5-step rule and the 1 s hold with the world's
  gravity on at least ``min_rule_share`` and ``min_hold_share`` of them; and the 1 s hold on each
  carried frame where the fingers are farthest from those of the first carried frame
  (``finger_change_frames``: one frame per excursion of fingers that adjust while held,
  ``grip.synth.adjust``, per in-hand turn or second grasp; a static hold has none).
  A touch (``grip.synth.grasp_types.TOUCH``: it holds nothing, the object stays on the table) has no
  physics gate.

Everything is read from the sequence's own arrays, so any file the engine wrote (canonical, or
converted to the generic format) can be checked again (``check_sequence``): held frames are the
``manipulation`` phase, the grasping hands those in contact on most held frames, the table is
where the object rests at frame 0, and carried frames are held frames with the object's lowest
point more than 5 mm above it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from grip.body import load_body_model
from grip.body.base import HANDS
from grip.data.sequence import PHASES, Sequence
from grip.geometry.rotations import axis_angle_to_matrix
from grip.mesh.cleaned import distance_for_mesh, load_clean_mesh
from grip.metrics.penetration import intersection_volume, solid
from grip.physics.frames import lowest_points as object_lowest_points
from grip.physics.protocols import DEFAULT_PROTOCOL, protocol_config
from grip.physics.stability import PhysicsConfig
from grip.synth.grasp import GraspConfig
from grip.synth.grasp_types import POWER, GraspType, grasp_type
from grip.synth.hand import GraspHand
from grip.synth.library import GraspSource

LIFT_CLEARANCE = 0.005  # m above the table: a frame is carried
FINGER_CHANGE = 0.02  # rad: a held frame whose fingers differ more from the grasp is a change (finger_change_frames)
# Soft finger pads: a static rigid hand cannot squeeze, so compliant contacts (3000 N/m, 30 N s/m) stand in
# for the pads' give. Measured on 32 candidates of 4 objects: 1 s holds went from 4 (rigid) to 8.
# These are the calibrated ``grip`` protocol's settings: the physics stage reads written data the same way,
# but every hold runs its full second here (no early end at rest: the shipped training data was made so, and
# its config hash stays; the early end changes no verdict on the demo but moves hold travels by up to 1.2 mm).
SYNTH_PHYSICS = dataclasses.replace(protocol_config(DEFAULT_PROTOCOL), rest_steps=0)


@dataclass(frozen=True)
class SequenceGateConfig:
    """How the written frames are gated (the geometric thresholds are ``GraspConfig``'s)."""

    volume_frames: int = 4
    carried_checks: int = 8
    min_rule_share: float = 0.75
    min_hold_share: float = 0.875


@dataclass
class GateReading:
    """The gates read on one sequence; ``failures`` names every gate it failed (empty: it passed)."""

    held_frames: int = 0
    depth_mm: float = 0.0
    volume_cm3: float = 0.0
    min_fingers: int = 5  # fewest fingers in contact (thumb included) on a held frame, over grasping hands
    carried_checked: int = 0
    rule_passed: int = 0
    carried_held: int = 0
    failed_frames: list[int] = field(default_factory=list)  # carried frames that did not hold
    adjusted_checked: int = 0  # carried frames where the fingers change most (finger_change_frames)
    adjusted_held: int = 0
    failures: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.failures


def hand_surfaces(seq: Sequence, body, poser, frames: np.ndarray | None = None) -> list[np.ndarray]:
    """Both hands' closed surfaces [(F, V + 1, 3)] x 2 (world, float64) from the file's ground-truth fingers.

    ``body`` is the sequence's body model, ``poser`` its ``HandPoser`` for the sequence's shape;
    ``frames`` (F,) selects frames (default: all).
    """
    rot = seq.joint_rotations(body.dtype)
    fingers = axis_angle_to_matrix(torch.as_tensor(seq.hands_gt, dtype=body.dtype))
    transl = torch.as_tensor(seq.root_transl, dtype=body.dtype)
    if frames is not None:
        rot, fingers, transl = rot[frames], fingers[frames], transl[frames]
    with torch.no_grad():
        return [s.double().numpy() for s in poser.surfaces(body.set_fingers(rot, fingers), transl)]


def to_object_frame(points: np.ndarray, rotation: np.ndarray, transl: np.ndarray) -> np.ndarray:
    """(T, V, 3) world points, object poses (T, 3, 3) / (T, 3) -> (T, V, 3) in the object's frame."""
    return np.einsum("tji,tvj->tvi", rotation, points - transl[:, None])


def held_frames(seq: Sequence) -> np.ndarray:
    """(H,) frame indices of the manipulation phase."""
    if seq.phase is None:
        raise ValueError(f"{seq.sequence_id}: the gates need the phase of every frame")
    return np.flatnonzero(seq.phase == PHASES.index("manipulation"))


def lowest_points(seq: Sequence, object_vertices: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """(F,) height of the object's lowest vertex (V, 3) at ``frames`` (F,)."""
    return object_lowest_points(object_vertices, seq.object_rotation[frames], seq.object_transl[frames])


def carried_frames(seq: Sequence, object_vertices: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """The ``frames`` whose object is lifted more than ``LIFT_CLEARANCE`` above where it rests at frame 0."""
    table = lowest_points(seq, object_vertices, np.array([0]))[0]
    return frames[lowest_points(seq, object_vertices, frames) > table + LIFT_CLEARANCE]


def grasping_hands(seq: Sequence, held: np.ndarray) -> list[int]:
    """Indices into (left, right) of the hands in contact on more than half of the ``held`` frames."""
    if seq.contact is None:
        raise ValueError(f"{seq.sequence_id}: the gates need the contact labels of every frame")
    return [h for h in range(2) if seq.contact[held, h].mean() > 0.5]


def finger_change_frames(seq: Sequence, held: np.ndarray, hands: list[int]) -> np.ndarray:
    """(K,) of the frames ``held`` (held or carried ones, in order), those where the ``hands``' ground-truth fingers
    are farthest from their pose at the first of them: one frame per run of frames that differ from it by more
    than ``FINGER_CHANGE`` (an adjustment's excursion, an in-hand turn, a regrasp's second grasp)."""
    if not len(held) or not hands:
        return held[:0]
    fingers = seq.hands_gt[held][:, hands]  # (H, G, 15, 3) axis-angle
    change = np.abs(fingers - fingers[0]).max(axis=(1, 2, 3))  # (H,) rad
    moving = np.r_[False, change > FINGER_CHANGE, False]
    edges = np.flatnonzero(np.diff(moving.astype(np.int8)))
    return np.array([held[a + int(change[a:b].argmax())] for a, b in zip(edges[::2], edges[1::2], strict=True)], int)


def spaced(frames: np.ndarray, count: int) -> np.ndarray:
    """Up to ``count`` evenly spaced entries of ``frames`` (first and last included)."""
    if len(frames) == 0:
        return frames
    pick = np.unique(np.linspace(0, len(frames) - 1, count).round().astype(int))
    return frames[pick]


class SequenceGates:
    """Reads the gates on composed sequences of one object; see the module docstring.

    ``source`` is the object's ``GraspSource`` (distance structure, exact solid, physics checker,
    static hand meshes), ``hands`` one subject's ``GraspHand`` per side.
    """

    def __init__(self, source, config: SequenceGateConfig = SequenceGateConfig()) -> None:
        self.source, self.config, self.grasp = source, config, source.config
        self.object_vertices = np.asarray(source.mesh.vertices)

    def check(self, seq: Sequence, hands: dict, kind: GraspType = POWER) -> GateReading:
        """All gates on ``seq`` (its ground-truth hands, grasps of type ``kind``) for the subject whose hands
        are ``hands``."""
        reading = GateReading()
        held = held_frames(seq)
        reading.held_frames = len(held)
        if not len(held):
            reading.failures.append("no held frame")
            return reading
        surfaces = hand_surfaces(seq, hands["left"].body, hands["left"].poser, held)
        R, t = seq.object_rotation[held], seq.object_transl[held]
        grasping = grasping_hands(seq, held)
        if not grasping:
            reading.failures.append("no hand is in contact on most held frames")
            return reading
        for h in grasping:
            local = to_object_frame(surfaces[h], R, t)
            sd = self.source.distance.signed_distance(torch.as_tensor(local, dtype=torch.float32)).double().numpy()
            depth = np.maximum(0.0, -sd.min(1))  # (H,)
            reading.depth_mm = max(reading.depth_mm, float(depth.max()) * 1000)
            groups = hands[HANDS[h]].groups
            pads = np.stack([np.abs(sd[:, p]).min(1) <= self.grasp.contact_threshold for p in groups.pads], 1)
            palm = np.abs(sd[:, groups.palm]).min(1) <= self.grasp.contact_threshold
            reading.min_fingers = min(reading.min_fingers, int(pads.sum(1).min()))
            ok = kind.contact_ok(pads, palm, self.grasp.min_fingers)
            if not ok.all():
                needs = kind.describe(self.grasp.min_fingers).replace("; ", ", ")  # one failure, one "; " apart
                reading.failures.append(
                    f"{HANDS[h]} hand: {kind.name} grasp ({needs}) fingers in contact on "
                    f"{int(ok.sum())}/{len(held)} held frames"
                )
            faces = hands[HANDS[h]].faces
            checked = np.unique(np.r_[spaced(np.arange(len(held)), self.config.volume_frames), depth.argmax()])
            for k in checked:
                volume = intersection_volume(solid(local[k], faces, f"{HANDS[h]} hand"), self.source.solid)
                reading.volume_cm3 = max(reading.volume_cm3, float(volume))
        if reading.depth_mm > self.grasp.max_depth * 1000:
            reading.failures.append(
                f"a held frame {reading.depth_mm:.2f} mm deep (gate {self.grasp.max_depth * 1000:g})"
            )
        if reading.volume_cm3 > self.grasp.max_volume_cm3:
            reading.failures.append(
                f"penetration {reading.volume_cm3:.2f} cm^3 on a held frame (gate {self.grasp.max_volume_cm3:g})"
            )
        if kind.holds:  # a touch holds nothing: the object stays on the table
            self._physics(seq, hands, held, reading)
        return reading

    def _physics(self, seq: Sequence, hands: dict, held: np.ndarray, reading: GateReading) -> None:
        """The 5-step rule and the 1 s hold, world gravity, on evenly spaced carried frames; the 1 s hold too on
        each carried frame where the fingers change most (``finger_change_frames``)."""
        carried = carried_frames(seq, self.object_vertices, held)
        frames = spaced(carried, self.config.carried_checks)
        if not len(frames):
            reading.failures.append("the object is never lifted off the table")
            return
        grasping = grasping_hands(seq, held)
        changed = finger_change_frames(seq, carried, grasping)  # against the fingers of the first carried frame
        readings = self._simulate(seq, hands, grasping, np.r_[frames, changed], cached=len(frames))
        for t, found in zip(frames, readings[: len(frames)], strict=True):
            reading.rule_passed += int(found.rule_stable)
            reading.carried_held += int(found.hold_stable)
            if not found.hold_stable:
                reading.failed_frames.append(int(t))
        reading.carried_checked = n = len(frames)
        if reading.rule_passed < self.config.min_rule_share * n:
            reading.failures.append(f"5-step rule on {reading.rule_passed}/{n} carried frames")
        if reading.carried_held < self.config.min_hold_share * n:
            reading.failures.append(f"1 s hold on {reading.carried_held}/{n} carried frames")
        reading.adjusted_checked = len(changed)
        reading.adjusted_held = sum(int(r.hold_stable) for r in readings[len(frames) :])
        if reading.adjusted_held < reading.adjusted_checked:
            reading.failures.append(
                f"1 s hold on {reading.adjusted_held}/{reading.adjusted_checked} frames where the fingers change"
            )

    def _simulate(self, seq: Sequence, hands: dict, grasping: list[int], frames: np.ndarray, cached: int) -> list:
        """The physics reading of each of ``frames``; the first ``cached`` share readings between frames whose
        gravity (object frame) and hands agree to 1 degree and 1 mm (the same problem), the rest are each
        simulated."""
        surfaces = hand_surfaces(seq, hands["left"].body, hands["left"].poser, frames)
        simulated: list[tuple[np.ndarray, np.ndarray, object]] = []
        out = []
        for k, t in enumerate(frames):
            R, tr = seq.object_rotation[t], seq.object_transl[t]
            local = [(surfaces[h][k] - tr) @ R for h in grasping]  # R^T (p - t)
            gravity = R.T @ np.array([0.0, 0.0, -1.0])
            anchor = np.concatenate([v[:: max(1, len(v) // 64)] for v in local])
            found = next(
                (
                    r
                    for g, a, r in simulated
                    if g @ gravity > np.cos(np.radians(1.0)) and np.abs(a - anchor).max() < 1e-3
                ),
                None,
            )
            if found is None or k >= cached:
                meshes = [
                    m for h, v in zip(grasping, local, strict=True) for m in self.source.static(hands[HANDS[h]], v)
                ]
                found = self.source.physics.check(meshes, np.eye(3), np.zeros(3), gravity)
                if k < cached:
                    simulated.append((gravity, anchor, found))
            out.append(found)
        return out


def _file_grasp_type(seq: Sequence) -> GraspType:
    """The grasp type a file's ``grasp_type`` provenance names (power when it names none)."""
    try:
        return grasp_type(seq.provenance.get("grasp_type", POWER.name))
    except ValueError as exc:
        raise ValueError(f"{seq.sequence_id}: provenance grasp_type: {exc}") from None


def check_sequence(
    seq: Sequence,
    mesh_path: str | Path,
    grasp=None,
    physics: PhysicsConfig = SYNTH_PHYSICS,
    config: SequenceGateConfig = SequenceGateConfig(),
) -> GateReading:
    """The gates on any synthetic sequence (Anny, ground-truth hands, contact and phase labels) and its mesh;
    the grasp type is the file's ``grasp_type`` provenance (power for files older than grasp types)."""
    if seq.hands_gt is None:
        raise ValueError(f"{seq.sequence_id}: the gates need the ground-truth hands")
    body = load_body_model(seq.body_model, dtype=torch.float64)
    shape = torch.as_tensor(seq.shape, dtype=torch.float64)
    hands = {side: GraspHand(body, shape, side) for side in HANDS}
    source = GraspSource(load_clean_mesh(mesh_path), distance_for_mesh(mesh_path), grasp or GraspConfig(), physics)
    try:
        return SequenceGates(source, config).check(seq, hands, _file_grasp_type(seq))
    finally:
        source.close()
