"""Per-sequence evaluation: pose the hands, measure them against the object (and ground truth), check physics.

Hands are posed with the body model's fast path (``HandPoser``): the closed hand surfaces (T, 2, V + 1, 3)
(the last vertex of each hand is its wrist cap's centre) and the 16 hand joints (T, 2, 16, 3), world
frame, metres. Everything measured against the object is measured in the object's frame, ``R^T (p - t)``,
with the object's ``MeshDistance`` (exact near the surface) and its ``PenetrationVolume``.

Frame masks (T, 2), one column per hand:

* contact: the ``contact`` labels (of the sequence, else of the ground truth's file) if present, else frames
  where some vertex of the reference hands (ground truth where there is one, else the evaluated hands) is
  within ``CONTACT_REACH`` (5 mm) of the object. Penetration means, heatmaps and the physics frames use it
  (``grip check-physics``: the sequence's labels, else its own hands).
* grasp: the frames that should be in contact, for the contact ratio: the ``contact`` labels (restricted
  to the grasp and manipulation phases when there are phases), else the grasp and manipulation phases
  (both hands), else the ground truth's contact frames.

Physics: every checked frame is a fresh pybullet world with the object dynamic at its pose and both hands
static, each split into one concave mesh per bone (Bullet keeps at most four contacts per body pair, see
``GraspHand.static_meshes``); only bones with a vertex within ``PHYSICS_REACH`` of the object are added.
Nothing else (no body, no table) is static. Gravity is world -z, or the object's own -z
(``gravity_world=False``, the older protocol on objects in their canonical frame).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
import trimesh

from grip.body.base import HANDS, BodyModel
from grip.data.sequence import PHASES, Sequence
from grip.geometry.distance import MeshDistance
from grip.geometry.rotations import axis_angle_to_matrix
from grip.metrics import (
    DEFAULT_CONFIG,
    MetricConfig,
    PenetrationVolume,
    acceleration_error,
    contact_consistency,
    contact_heatmap,
    contact_ratio,
    heatmap_similarity,
    jitter,
    max_penetration_depth,
    mpjpe,
    mpvpe,
    timing_error,
    velocity_error,
)
from grip.physics import PhysicsConfig, StabilityChecker, StabilityReadings

CONTACT_REACH = 0.005  # m: a hand is in contact when one of its vertices is this close to the object
PHYSICS_REACH = 0.01  # m: hand bones with no vertex this close to the object are left out of the world
GRASP_PHASES = (PHASES.index("grasp"), PHASES.index("manipulation"))
MM = 1000.0


# -- posing ----------------------------------------------------------------------------------


@dataclass
class PosedHands:
    """Both hands over T frames, world frame, metres.

    Attributes:
        surfaces: (T, 2, V + 1, 3) closed surfaces (last vertex: the wrist cap's centre).
        joints: (T, 2, 16, 3) wrist then the 15 finger joints (canonical order).
    """

    surfaces: np.ndarray
    joints: np.ndarray

    @property
    def vertices(self) -> np.ndarray:
        """(T, 2, V, 3) the hand-surface vertices of the body model (no cap centre)."""
        return self.surfaces[:, :, :-1]


def sequence_fingers(seq: Sequence, body: BodyModel) -> np.ndarray:
    """(T, 2, 15, 3, 3) the finger rotations in ``seq.pose`` (the hands being evaluated)."""
    check_body(seq, body)
    rot = seq.joint_rotations(torch.float64)
    return body.get_fingers(rot).numpy()


def ground_truth_fingers(seq: Sequence) -> np.ndarray:
    """(T, 2, 15, 3, 3) the ground-truth finger rotations; ValueError if the file has none."""
    if seq.hands_gt is None:
        raise ValueError(f"sequence {seq.sequence_id}: no ground-truth hands (hands_gt)")
    return axis_angle_to_matrix(torch.as_tensor(seq.hands_gt, dtype=torch.float64)).numpy()


def check_body(seq: Sequence, body: BodyModel) -> None:
    """ValueError unless ``seq`` was written for ``body`` (same model name and joint count)."""
    if seq.body_model != body.name or seq.n_joints != body.n_joints:
        raise ValueError(f"sequence {seq.sequence_id} is a {seq.body_model} sequence with {seq.n_joints} joints; "
                         f"the body model is {body.name} with {body.n_joints}")  # fmt: skip


class HandPosing:
    """Poses both hands of one body shape; ``faces`` (per hand (F, 3)) index the closed surfaces."""

    def __init__(self, body: BodyModel, shape: np.ndarray, chunk: int = 512) -> None:
        self.body, self.chunk = body, chunk
        self.shape = torch.as_tensor(np.asarray(shape), dtype=body.dtype)
        self.poser = body.hand_poser(self.shape)
        self.faces = [np.vstack(hand.surface_faces).astype(np.int64) for hand in body.hands]

    def __call__(self, seq: Sequence, fingers: np.ndarray | None = None) -> PosedHands:
        """The hands of ``seq``'s body with ``fingers`` (T, 2, 15, 3, 3) (default: those in ``seq.pose``)."""
        check_body(seq, self.body)
        rot = seq.joint_rotations(torch.float64)
        if fingers is not None:
            fingers = torch.tensor(np.asarray(fingers), dtype=torch.float64)  # a copy: the input may be read-only
            if fingers.shape != (seq.n_frames, 2, 15, 3, 3):
                raise ValueError(f"fingers must be ({seq.n_frames}, 2, 15, 3, 3), got {tuple(fingers.shape)}")
            rot = self.body.set_fingers(rot, fingers)
        rot = rot.to(self.body.dtype)  # converted in float64 first: equal axis-angles give equal hands
        transl = torch.as_tensor(seq.root_transl, dtype=self.body.dtype)
        surfaces, joints = [], []
        with torch.no_grad():
            for start in range(0, seq.n_frames, self.chunk):
                sl = slice(start, start + self.chunk)
                per_hand = self.poser.surfaces(rot[sl], transl[sl])
                surfaces.append(torch.stack(per_hand, dim=1).double().numpy())
                joints.append(self.poser.pose(rot[sl], transl[sl]).joints.double().numpy())
        return PosedHands(np.concatenate(surfaces), np.concatenate(joints))


def to_object_frame(points: np.ndarray, seq: Sequence) -> np.ndarray:
    """(T, ..., 3) world points -> the object's frame of each frame, ``R^T (p - t)``."""
    points = np.asarray(points, dtype=np.float64)
    extra = (1,) * (points.ndim - 2)
    rotation = seq.object_rotation.reshape(seq.n_frames, *extra, 3, 3).astype(np.float64)
    transl = seq.object_transl.reshape(seq.n_frames, *extra, 3).astype(np.float64)
    return np.einsum("t...ji,t...j->t...i", rotation, points - transl)


def signed_distances(distance: MeshDistance, seq: Sequence, points: np.ndarray) -> np.ndarray:
    """(T, ..., 3) world points -> (T, ...) signed distances (m, negative inside) to the object."""
    local = torch.as_tensor(to_object_frame(points, seq), dtype=torch.float32)
    return distance.signed_distance(local).double().numpy()


# -- frame masks -------------------------------------------------------------------------------


def touching(sd: np.ndarray, reach: float = CONTACT_REACH) -> np.ndarray:
    """(T, 2, V) signed distances -> (T, 2) bool: some vertex inside or within ``reach`` of the object."""
    return np.asarray(sd).min(axis=-1) <= reach


def contact_mask(labels: np.ndarray | None, reference_sd: np.ndarray) -> tuple[np.ndarray, str]:
    """(T, 2) contact frames and where they come from: the (T, 2) contact labels, else ``touching(reference_sd)``."""
    if labels is not None:
        return np.asarray(labels, dtype=bool), "labels"
    return touching(reference_sd), "distance"


def grasp_mask(labels: np.ndarray | None, phases: np.ndarray | None,
               gt_sd: np.ndarray | None) -> tuple[np.ndarray | None, str]:  # fmt: skip
    """(T, 2) frames that should be in contact (for the contact ratio) and their source; None if unknown.

    From the (T, 2) contact labels (within the grasp phases when the (T,) phases are known), else the phases,
    else the ground truth's (T, 2, V) distances."""
    phase = None if phases is None else np.isin(phases, GRASP_PHASES)
    if labels is not None:
        labels = np.asarray(labels, dtype=bool)
        return (labels, "labels") if phase is None else (labels & phase[:, None], "labels in grasp phases")
    if phase is not None:
        return np.repeat(phase[:, None], 2, axis=1), "grasp phases"
    if gt_sd is not None:
        return touching(gt_sd), "ground-truth distance"
    return None, "none"


def select_frames(mask: np.ndarray, every: int = 3, max_frames: int = 40) -> np.ndarray:
    """(K,) frame indices: the True frames of a (T,) mask, every ``every``-th, at most ``max_frames`` evenly spaced."""
    if every < 1 or max_frames < 0:
        raise ValueError(f"every must be >= 1 and max_frames >= 0, got {every} and {max_frames}")
    frames = np.flatnonzero(np.asarray(mask, dtype=bool))[::every]
    if len(frames) > max_frames:
        frames = frames[np.unique(np.round(np.linspace(0, len(frames) - 1, max_frames)).astype(np.int64))]
    return frames


# -- metrics ------------------------------------------------------------------------------------


@dataclass
class SequenceMetrics:
    """``summary``: JSON-ready per-sequence results and ``arrays``: per-frame and per-vertex arrays (see
    ``HandEvaluator.evaluate``); ``hands``: the evaluated hands and ``sd`` (T, 2, V + 1) their distances."""

    summary: dict[str, Any]
    arrays: dict[str, np.ndarray]
    hands: PosedHands
    sd: np.ndarray


class HandEvaluator:
    """Metrics of any hands on one sequence; the object, the ground truth and the frame masks are built once.

    ``gt_sequence``: the sequence holding the ground truth (``hands_gt``, posed on its own body), e.g. the
    sequence itself or a reference file; None when there is none. Contact labels and phases are the
    sequence's, else the reference's.
    """

    def __init__(
        self,
        body: BodyModel,
        seq: Sequence,
        mesh: trimesh.Trimesh,
        distance: MeshDistance,
        gt_sequence: Sequence | None = None,
        config: MetricConfig = DEFAULT_CONFIG,
    ) -> None:
        self.body, self.seq, self.distance, self.config = body, seq, distance, config
        self.posing = HandPosing(body, seq.shape)
        self.penetration = PenetrationVolume(np.asarray(mesh.vertices), np.asarray(mesh.faces), self.posing.faces,
                                             config)  # fmt: skip
        self.gt: PosedHands | None = None
        self.gt_sd: np.ndarray | None = None
        if gt_sequence is not None and gt_sequence.hands_gt is not None:
            if gt_sequence.n_frames != seq.n_frames:
                raise ValueError(f"reference {gt_sequence.sequence_id} has {gt_sequence.n_frames} frames, "
                                 f"sequence {seq.sequence_id} has {seq.n_frames}")  # fmt: skip
            self.gt = self.posing(gt_sequence, ground_truth_fingers(gt_sequence))
            self.gt_sd = signed_distances(distance, seq, self.gt.surfaces)
        labelled = [s for s in (seq, gt_sequence) if s is not None]
        self.labels = next((s.contact for s in labelled if s.contact is not None), None)
        phases = next((s.phase for s in labelled if s.phase is not None), None)
        gt_sd = None if self.gt_sd is None else self.gt_sd[:, :, :-1]
        self.grasp, self.grasp_source = grasp_mask(self.labels, phases, gt_sd)

    def contact(self, sd: np.ndarray) -> tuple[np.ndarray, str]:
        """(T, 2) contact frames: labels, else the ground truth's distances, else the given (T, 2, V) ones'."""
        if self.labels is None and self.gt_sd is not None:
            return touching(self.gt_sd), "ground-truth distance"
        return contact_mask(self.labels, sd)

    def pose(self, fingers: np.ndarray | None = None, on: Sequence | None = None) -> tuple[PosedHands, np.ndarray]:
        """Hands with ``fingers`` (T, 2, 15, 3, 3) on the body of ``on`` (default: the sequence), and their
        (T, 2, V + 1) signed distances to the object."""
        hands = self.posing(self.seq if on is None else on, fingers)
        return hands, signed_distances(self.distance, self.seq, hands.surfaces)

    def evaluate(self, fingers: np.ndarray | None = None, on: Sequence | None = None) -> SequenceMetrics:
        """Metrics of the hands with ``fingers`` (default: ``seq.pose``'s) on the body of ``on`` (default: seq).

        Summary (JSON-ready, NaN as None): per hand (``hands.left`` / ``hands.right``) penetration (exact and
        voxel, cm^3: mean over contact frames, max over all frames), max penetration depth (mm), contact ratio,
        jitter (mm/s^3), and with ground truth MPVPE, MPJPE (mm, wrist excluded), CC (mm), velocity and
        acceleration error, ground-truth jitter, grasp/release timing error (frames); counts used to weight
        means across sequences; the heatmap similarity (Pearson, IoU) with ground truth.
        Arrays: ``penetration_exact``, ``penetration_voxel`` (T, 2) cm^3, ``depth`` (T, 2) mm, ``contact``,
        ``grasp``, ``touching`` (T, 2) bool, ``heatmap`` (2, V) contact frequency over each hand's contact
        frames, ``heatmap_frames`` (2,), and with ground truth ``heatmap_gt`` (2, V).
        """
        hands, sd_closed = self.pose(fingers, on)
        sd = sd_closed[:, :, :-1]
        contact, contact_source = self.contact(sd)
        local = to_object_frame(hands.surfaces, self.seq)
        exact, voxel = self.penetration.exact(local), self.penetration.voxel(local)
        depth = max_penetration_depth(sd)
        hand_touching = touching(sd)
        heatmap = _masked_heatmap(sd, contact, self.config)
        per_hand: dict[str, dict[str, Any]] = {side: {} for side in HANDS}
        ratio = np.full(2, np.nan) if self.grasp is None else contact_ratio(sd, self.grasp, self.config)
        fps = self.seq.fps
        hand_jitter = _smoothness(jitter, 4, hands.vertices, fps)
        for h, side in enumerate(HANDS):
            mask = contact[:, h]
            per_hand[side] |= {
                "frames": self.seq.n_frames,
                "contact_frames": int(mask.sum()),
                "grasp_frames": 0 if self.grasp is None else int(self.grasp[:, h].sum()),
                "penetration_exact_cm3_mean": _masked_mean(exact[:, h], mask),
                "penetration_exact_cm3_max": float(exact[:, h].max()),
                "penetration_voxel_cm3_mean": _masked_mean(voxel[:, h], mask),
                "penetration_voxel_cm3_max": float(voxel[:, h].max()),
                "penetration_depth_mm_max": float(depth[:, h].max()),
                "contact_ratio": float(ratio[h]),
                "jitter_mm_s3": float(hand_jitter[h]),
            }
        arrays = {"penetration_exact": exact, "penetration_voxel": voxel, "depth": depth, "contact": contact,
                  "touching": hand_touching, "heatmap": heatmap, "heatmap_frames": contact.sum(axis=0)}  # fmt: skip
        if self.grasp is not None:
            arrays["grasp"] = self.grasp
        summary: dict[str, Any] = {
            "sequence": self.seq.sequence_id,
            "object_id": self.seq.object_id,
            "body_model": self.body.name,
            "frames": self.seq.n_frames,
            "fps": fps,
            "has_ground_truth": self.gt is not None,
            "contact_source": contact_source,
            "grasp_source": self.grasp_source,
        }
        if self.gt is not None:
            self._ground_truth_metrics(hands, sd, hand_touching, per_hand, arrays, summary)
        summary["hands"] = per_hand
        summary["config"] = asdict(self.config)
        return SequenceMetrics(json_ready(summary), arrays, hands, sd_closed)

    def _ground_truth_metrics(self, hands: PosedHands, sd: np.ndarray, hand_touching: np.ndarray,
                              per_hand: dict, arrays: dict, summary: dict) -> None:  # fmt: skip
        """Add the metrics against ground truth (in place)."""
        gt, gt_sd = self.gt, self.gt_sd[:, :, :-1]
        fps, config = self.seq.fps, self.config
        vertex_error = mpvpe(hands.vertices, gt.vertices)
        joint_error = mpjpe(hands.joints, gt.joints)
        cc = contact_consistency(hands.vertices, gt.vertices, gt_sd, config)
        velocity = _smoothness(velocity_error, 2, hands.vertices, fps, gt.vertices)
        acceleration = _smoothness(acceleration_error, 3, hands.vertices, fps, gt.vertices)
        gt_jitter = _smoothness(jitter, 4, gt.vertices, fps)
        timing = timing_error(hand_touching, touching(gt_sd), config)
        heatmap_gt = _masked_heatmap(gt_sd, arrays["contact"], config)
        similarity = heatmap_similarity(heatmap_gt, arrays["heatmap"], config)
        arrays["heatmap_gt"] = heatmap_gt
        for h, side in enumerate(HANDS):
            per_hand[side] |= {
                "mpvpe_mm": float(vertex_error[h]),
                "mpjpe_mm": float(joint_error[h]),
                "cc_mm": float(cc.error[h]),
                "cc_contacts": int(cc.n_contact[h]),
                "velocity_error_mm_s": float(velocity[h]),
                "acceleration_error_mm_s2": float(acceleration[h]),
                "jitter_gt_mm_s3": float(gt_jitter[h]),
                "grasp_timing_error_frames": float(timing.grasp_error[h]),
                "release_timing_error_frames": float(timing.release_error[h]),
                "grasps_gt": int(timing.n_grasps[h]),
                "grasps_missed": int(timing.missed_grasps[h]),
                "grasps_extra": int(timing.extra_grasps[h]),
                "releases_gt": int(timing.n_releases[h]),
                "releases_missed": int(timing.missed_releases[h]),
                "releases_extra": int(timing.extra_releases[h]),
            }
        summary["heatmap_similarity"] = {"pearson": similarity.pearson.tolist(), "iou": similarity.iou.tolist()}


def _masked_heatmap(sd: np.ndarray, mask: np.ndarray, config: MetricConfig) -> np.ndarray:
    """(2, V) per hand, the contact frequency of each vertex over that hand's masked frames (0 where none)."""
    out = np.zeros((2, sd.shape[2]))
    for h in range(2):
        if mask[:, h].any():
            out[h] = contact_heatmap(sd[mask[:, h]], config)[h]
    return out


def _masked_mean(values: np.ndarray, mask: np.ndarray) -> float:
    """Mean of (T,) values over a (T,) mask; NaN for an empty mask."""
    return float(values[mask].mean()) if mask.any() else math.nan


def _smoothness(metric, min_frames: int, positions: np.ndarray, fps: float, *more: np.ndarray) -> np.ndarray:
    """(2,) ``metric(positions, *more, fps)``, or NaN where the sequence has fewer than ``min_frames`` frames."""
    if positions.shape[0] < min_frames:
        return np.full(2, np.nan)
    return metric(positions, *more, fps)


# -- physics ------------------------------------------------------------------------------------


class SequencePhysics:
    """Stability of the object held by both (static, per-bone) hands at chosen frames of a sequence."""

    def __init__(self, body: BodyModel, shape: np.ndarray, mesh: trimesh.Trimesh,
                 config: PhysicsConfig | None = None) -> None:  # fmt: skip
        from grip.synth.hand import GraspHand

        self.config = config if config is not None else PhysicsConfig()
        self.checker = StabilityChecker(np.asarray(mesh.vertices), np.asarray(mesh.faces), self.config)
        shape_t = torch.as_tensor(np.asarray(shape), dtype=body.dtype)
        self.hands = [GraspHand(body, shape_t, side) for side in HANDS]

    def __enter__(self) -> SequencePhysics:
        return self

    def __exit__(self, *exc: object) -> None:
        self.checker.close()

    def static_meshes(self, surfaces: np.ndarray, sd: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """One frame's (2, V + 1, 3) world surfaces and (2, V + 1) signed distances -> per-bone static meshes."""
        return [mesh for h, hand in enumerate(self.hands)
                for mesh in hand.static_meshes(surfaces[h], sd[h] < PHYSICS_REACH)]  # fmt: skip

    def check(self, seq: Sequence, hands: PosedHands, sd: np.ndarray, frames: np.ndarray,
              gravity_world: bool = True) -> StabilityReadings:  # fmt: skip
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


def check_sequence_physics(body: BodyModel, seq: Sequence, mesh: trimesh.Trimesh, distance: MeshDistance,
                           config: PhysicsConfig | None = None, every: int = 3, max_frames: int = 40,
                           gravity_world: bool = True) -> tuple[dict[str, Any], dict[str, np.ndarray]]:  # fmt: skip
    """``grip check-physics`` on one sequence: the hands of ``seq.pose`` at its subsampled contact frames.

    Contact frames: the file's labels, else where a hand vertex is within ``CONTACT_REACH`` of the object.
    Returns the JSON-ready summary and the per-frame arrays (``physics_arrays``).
    """
    start = time.perf_counter()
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
        "seconds": round(time.perf_counter() - start, 3),
    }
    return json_ready(summary), physics_arrays(frames, readings)


# -- JSON ---------------------------------------------------------------------------------------


def json_ready(value: Any) -> Any:
    """A copy of nested dicts/lists/numpy values with numpy scalars and arrays as Python ones, NaN/inf as None."""
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
