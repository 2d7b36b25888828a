"""Per-sequence evaluation: pose the hands, measure them against the object (and ground truth).

Hands are posed by ``grip.data.posing.HandPosing``: the closed hand surfaces (T, 2, V + 1, 3) (the last vertex
of each hand is its wrist cap's centre) and the 16 hand joints (T, 2, 16, 3), world frame, metres. Everything
measured against the object is measured in the object's frame, ``R^T (p - t)``, with the object's
``MeshDistance`` (exact near the surface) and its ``PenetrationVolume``.

Frame masks (T, 2), one column per hand:

* contact: the ``contact`` labels (of the sequence, else of the ground truth's file) if present, else frames
  where some vertex of the reference hands (ground truth where there is one, else the evaluated hands) is
  within ``CONTACT_REACH`` (5 mm) of the object (``grip.data.posing.contact_mask``). Penetration means,
  heatmaps and the physics frames use it (``grip check-physics``, ``grip.physics.sequence``: the sequence's
  labels, else its own hands).
* grasp: the frames that should be in contact, for the contact ratio: the ``contact`` labels (restricted
  to the grasp and manipulation phases when there are phases), else the grasp and manipulation phases
  (both hands), else the ground truth's contact frames.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import trimesh

from grip.body.base import HANDS, BodyModel
from grip.data.jsonable import json_ready
from grip.data.posing import (
    HandPosing,
    PosedHands,
    contact_mask,
    ground_truth_fingers,
    sequence_fingers,
    signed_distances,
    to_object_frame,
    touching,
)
from grip.data.sequence import PHASES, Sequence
from grip.geometry.distance import MeshDistance
from grip.metrics import (
    DEFAULT_CONFIG,
    MetricConfig,
    PenetrationVolume,
    acceleration_error,
    contact_consistency,
    contact_heatmap,
    contact_ratio,
    contact_slip,
    finger_steps,
    heatmap_similarity,
    jitter,
    label_agreement,
    max_penetration_depth,
    mpjpe,
    mpvpe,
    timing_error,
    unheld_motion,
    velocity_error,
)

GRASP_PHASES = (PHASES.index("grasp"), PHASES.index("manipulation"))

__all__ = ["HandEvaluator", "SequenceMetrics", "grasp_mask"]


def body_fit_summary(seq: Sequence) -> dict[str, Any] | None:
    """How well the body was fitted at ingestion (the skeleton adapter's provenance: joint map, error per joint
    and overall, the fitted joint offsets, mm); None for a sequence that came with its body model's parameters."""
    if "fit_joint_error_mm" not in seq.provenance:
        return None
    return {
        "joint_map": seq.provenance.get("joint_map"),
        "joint_error_mm": json.loads(seq.provenance["fit_joint_error_mm"]),
        "joint_offset_mm": json.loads(seq.provenance.get("fit_joint_offset_mm", "{}")),
        "mean_error_mm": float(seq.provenance["fit_mean_error_mm"]) if "fit_mean_error_mm" in seq.provenance else None,
        "max_error_mm": float(seq.provenance["fit_max_error_mm"]) if "fit_max_error_mm" in seq.provenance else None,
    }


def grasp_mask(
    labels: np.ndarray | None, phases: np.ndarray | None, gt_sd: np.ndarray | None
) -> tuple[np.ndarray | None, str]:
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
        self.hull = np.asarray(mesh.convex_hull.vertices)  # (P, 3): the object's extreme points
        self.posing = HandPosing(body, seq.shape)
        self.penetration = PenetrationVolume(
            np.asarray(mesh.vertices), np.asarray(mesh.faces), self.posing.faces, config
        )
        self.gt: PosedHands | None = None
        self.gt_sd: np.ndarray | None = None
        if gt_sequence is not None and gt_sequence.hands_gt is not None:
            if gt_sequence.n_frames != seq.n_frames:
                raise ValueError(
                    f"reference {gt_sequence.sequence_id} has {gt_sequence.n_frames} frames, "
                    f"sequence {seq.sequence_id} has {seq.n_frames}"
                )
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
        jitter (mm/s^3), the 95th percentile of the largest finger-joint rotation from a frame to the next
        (degrees: all frames, frames free of the object, contact frames; ``grip.metrics.finger_steps``), contact
        slip (mm per frame, ``grip.metrics.interaction``), with contact labels the share
        of labelled frames touching and of unlabelled frames touching; the object's motion while no hand touches
        it (``object_unheld_motion``: frames, cm); and with ground truth MPVPE, MPJPE (mm, wrist excluded),
        CC (mm), velocity and acceleration error, ground-truth jitter, grasp/release timing error (frames);
        counts used to weight means across sequences; the heatmap similarity (Pearson, IoU) with ground truth.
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
        rotations = sequence_fingers(self.seq if on is None else on, self.body) if fingers is None else fingers
        steps = finger_steps(rotations)  # (T - 1, 2) degrees
        slip = contact_slip(local[:, :, :-1], sd, self.grasp, self.config)
        agreement = None if self.labels is None else label_agreement(hand_touching, self.labels)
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
                "finger_step_p95_deg": _percentile(steps[:, h], 95),
                "finger_step_p95_deg_free": _percentile(steps[~mask[:-1], h], 95),
                "finger_step_p95_deg_contact": _percentile(steps[mask[:-1], h], 95),
                "slip_mm_per_frame": float(slip[h]),
            }
            if agreement is not None:
                per_hand[side] |= {
                    "labelled_touching_share": float(agreement.labelled_touching[h]),
                    "unlabelled_touching_share": float(agreement.unlabelled_touching[h]),
                }
        arrays = {
            "penetration_exact": exact,
            "penetration_voxel": voxel,
            "depth": depth,
            "contact": contact,
            "touching": hand_touching,
            "heatmap": heatmap,
            "heatmap_frames": contact.sum(axis=0),
        }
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
            "object_unheld_motion": self.unheld(hand_touching.any(axis=1))._asdict(),
        }
        if self.gt is not None:
            self._ground_truth_metrics(hands, sd, hand_touching, per_hand, arrays, summary)
        summary["hands"] = per_hand
        summary["config"] = asdict(self.config)
        return SequenceMetrics(json_ready(summary), arrays, hands, sd_closed)

    def unheld(self, touching_any: np.ndarray):
        """``UnheldMotion`` of the object over (T,) frames where some hand touches it (``touching_any``)."""
        points = np.einsum("tij,pj->tpi", self.seq.object_rotation.astype(np.float64), self.hull)
        return unheld_motion(points + self.seq.object_transl[:, None].astype(np.float64), touching_any)

    def _ground_truth_metrics(
        self, hands: PosedHands, sd: np.ndarray, hand_touching: np.ndarray, per_hand: dict, arrays: dict, summary: dict
    ) -> None:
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


def _percentile(values: np.ndarray, q: float) -> float:
    """The q-th percentile of (N,) values; NaN when there are none."""
    return float(np.percentile(values, q)) if len(values) else math.nan


def _masked_mean(values: np.ndarray, mask: np.ndarray) -> float:
    """Mean of (T,) values over a (T,) mask; NaN for an empty mask."""
    return float(values[mask].mean()) if mask.any() else math.nan


def _smoothness(metric, min_frames: int, positions: np.ndarray, fps: float, *more: np.ndarray) -> np.ndarray:
    """(2,) ``metric(positions, *more, fps)``, or NaN where the sequence has fewer than ``min_frames`` frames."""
    if positions.shape[0] < min_frames:
        return np.full(2, np.nan)
    return metric(positions, *more, fps)
