"""A dataset's body on Anny: fit Anny's phenotype and pose to the source body's joints (``retarget_body``).

The source sequence (SMPL-X) is posed with its own model; its joints become the fit's targets
(``grip.retarget.maps.smplx_fit_map``) and ``grip.data.fit`` solves the pose per frame. Anny's phenotype (and
the map's joint offsets) is solved once per subject (``subject_phenotype``): on the source body with the
subject's own betas in ``CALIBRATION_POSES`` fixed poses, so every sequence of a subject gets the same Anny
body whatever its motion or the chunk it runs in. The object and its motion are untouched; the input fingers
are carried over as the same anatomical rotations (``map_finger_rotvecs``), so flat stays flat.

What the fit is judged by is what the hand networks read: where the wrists are and how they are turned.
``hand_frames`` builds each hand's frame from the wrist and the index, middle and pinky bases of either
model, so the wrist orientation error compares like with like.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass

import numpy as np
import torch

from grip.body.base import BodyModel
from grip.data.fit import FitConfig, JointFit, JointMap, fit_joints, fit_shape, joint_positions
from grip.data.sequence import Sequence
from grip.geometry.rotations import geodesic_angle
from grip.retarget.maps import SMPLX_JOINTS, anny_fit_map, smplx_fit_map

CALIBRATION_POSES = 16  # fixed body poses a subject's phenotype is fitted on
CALIBRATION_SEED = 0
_PHENOTYPES: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}  # (models, betas, gender) -> (shape, offsets)


class RetargetError(ValueError):
    """A sequence cannot be retargeted (the message names the sequence and why)."""


@dataclass
class BodyRetarget:
    """Anny's sequence and how well it fits the source body.

    Attributes:
        sequence: the Anny sequence (phenotype, pose per frame; object, fps, labels as the source's).
        joint_error_mm: target joint -> mean distance over frames (mm), to the fitted point of the joints the
            map fits up to an offset.
        joint_offset_mm: those joints -> length of the fitted offset (mm): where the two models place them apart.
        wrist_position_mm: (2,) mean wrist distance per hand (left, right), mm; ``wrist_position_max_mm`` the max.
        wrist_angle_deg: (2,) mean angle between the hand frames per hand, degrees; ``wrist_angle_max_deg`` the max.
        seconds: the fit's time.
    """

    sequence: Sequence
    joint_error_mm: dict[str, float]
    joint_offset_mm: dict[str, float]
    wrist_position_mm: np.ndarray
    wrist_position_max_mm: float
    wrist_angle_deg: np.ndarray
    wrist_angle_max_deg: float
    seconds: float

    def summary(self) -> dict:
        return {
            "joint_error_mm": {k: round(v, 3) for k, v in self.joint_error_mm.items()},
            "joint_offset_mm": {k: round(v, 3) for k, v in self.joint_offset_mm.items()},
            "wrist_position_mm": [round(float(v), 3) for v in self.wrist_position_mm],
            "wrist_position_max_mm": round(self.wrist_position_max_mm, 3),
            "wrist_angle_deg": [round(float(v), 3) for v in self.wrist_angle_deg],
            "wrist_angle_max_deg": round(self.wrist_angle_max_deg, 3),
            "frames": self.sequence.n_frames,
            "seconds": round(self.seconds, 3),
        }


def posed_joints(body: BodyModel, seq: Sequence) -> np.ndarray:
    """(T, J, 3) world joint positions of ``seq`` on its own body model (float64)."""
    rotvec = seq.joint_rotvec().astype(np.float64)
    return joint_positions(body, seq.shape, rotvec, seq.root_transl.astype(np.float64))


def hand_frames(body: BodyModel, joints: np.ndarray) -> np.ndarray:
    """(T, J, 3) joint positions -> (T, 2, 4, 4) hand frames (left, right).

    Origin at the wrist; x towards the middle finger's base; z the normal of the plane through the wrist and
    the index and pinky bases (orthogonalised to x); y = z cross x. Built from joint positions alone, so two
    models' frames of the same hand pose agree up to where each puts those joints.
    """
    out = np.zeros((joints.shape[0], 2, 4, 4))
    out[..., 3, 3] = 1.0
    for side, hand in enumerate(body.hands):
        wrist, middle = joints[:, hand.wrist], joints[:, hand.middle_base]
        index, pinky = joints[:, hand.finger_joints[3]], joints[:, hand.finger_joints[12]]  # thumb, index, ...
        x = _unit(middle - wrist)
        z = np.cross(index - wrist, pinky - wrist)
        z = _unit(z - (z * x).sum(-1, keepdims=True) * x)
        out[:, side, :3, :3] = np.stack([x, np.cross(z, x), z], axis=-1)
        out[:, side, :3, 3] = wrist
    return out


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def map_finger_rotvecs(source: BodyModel, target: BodyModel, rotvec: np.ndarray) -> np.ndarray:
    """(T, 2, 15, 3) finger axis-angles of ``source`` -> the same anatomical rotations on ``target``.

    Both models define per-joint anatomical frames (flexion, twist, abduction; ``finger_frames``): the
    rotation's axis is carried from one frame to the other, its angle kept.
    """
    return np.einsum("hkij,thkj->thki", target.finger_frames.double().numpy(), finger_angles(source, rotvec))


def finger_angles(body: BodyModel, rotvec: np.ndarray) -> np.ndarray:
    """(T, 2, 15, 3) finger axis-angles -> anatomical angles (flexion, twist, abduction) of ``body``
    (``finger_frames^T @ rotvec``: the inverse of ``BodyModel.fingers_from_angles``)."""
    return np.einsum("hkji,thkj->thki", body.finger_frames.double().numpy(), rotvec)


def _on_fitted_body(seq: Sequence, source: BodyModel, target: BodyModel, fit: JointFit) -> Sequence:
    """``seq`` (on ``source``) with ``target``'s fitted body and the same fingers as anatomical rotations (the
    input fingers and any ground truth), float32 as sequence files store them."""
    rotvec = fit.rotvec.copy()
    fingers = map_finger_rotvecs(source, target, seq.pose[:, source.finger_joint_index().numpy() - 1])
    rotvec[:, target.finger_joint_index().numpy().reshape(-1)] = fingers.reshape(seq.n_frames, 30, 3)
    hands_gt = None if seq.hands_gt is None else map_finger_rotvecs(source, target, seq.hands_gt).astype(np.float32)
    return dataclasses.replace(
        seq,
        body_model=target.name,
        gender=getattr(target, "gender", "neutral"),
        shape=fit.shape.astype(np.float32),
        root_orient=rotvec[:, 0].astype(np.float32),
        pose=rotvec[:, 1:].astype(np.float32),
        root_transl=fit.translation.astype(np.float32),
        hands_gt=hands_gt,
    )


def calibration_poses(n_joints: int) -> np.ndarray:
    """(K, J, 3) the fixed poses a subject is fitted in: every body joint (SMPL-X 1..21: hips to wrists) turned
    by a seeded random rotation of up to about 40 degrees, root, jaw, eyes and fingers at rest."""
    rng = np.random.default_rng(CALIBRATION_SEED)
    rotvec = np.zeros((CALIBRATION_POSES, n_joints, 3))
    rotvec[:, 1:22] = rng.normal(0.0, 0.3, (CALIBRATION_POSES, 21, 3)).clip(-0.7, 0.7)
    return rotvec


def subject_phenotype(
    source: BodyModel, betas: np.ndarray, anny: BodyModel, joint_map: JointMap, config: FitConfig
) -> tuple[np.ndarray, np.ndarray]:
    """(S,) Anny phenotype and (K, 3) joint offsets of the subject whose source-body shape is ``betas``: fitted
    to the source body's joints in ``calibration_poses`` (kept per process: a chunk fits a subject once)."""
    key = (id(source), id(anny), getattr(source, "gender", ""), np.asarray(betas, np.float64).tobytes(), joint_map)
    if key not in _PHENOTYPES:
        rotvec = calibration_poses(len(source.joint_names))
        joints = joint_positions(source, np.asarray(betas, np.float64), rotvec, np.zeros((len(rotvec), 3)))
        targets = joints[:, [SMPLX_JOINTS.index(n) for n in joint_map.names]]
        calibration = dataclasses.replace(config, shape_frames=CALIBRATION_POSES)
        _PHENOTYPES[key] = fit_shape(anny, targets, joint_map, calibration)
    return _PHENOTYPES[key]


def retarget_body(seq: Sequence, source: BodyModel, anny: BodyModel, config: FitConfig | None = None) -> BodyRetarget:
    """Fit ``anny`` to ``seq`` (posed on ``source``, an SMPL-X model); see the module docstring."""
    if source.name != "smplx" or len(source.joint_names) != len(SMPLX_JOINTS):
        raise RetargetError(f"sequence {seq.sequence_id}: retargeting reads SMPL-X bodies, got {seq.body_model}")
    if seq.n_frames < 1:
        raise RetargetError(f"sequence {seq.sequence_id}: no frames")
    start = time.perf_counter()
    joints = posed_joints(source, seq)
    joint_map = smplx_fit_map()
    targets = joints[:, [SMPLX_JOINTS.index(n) for n in joint_map.names]]
    config = config or FitConfig()
    shape, offsets = subject_phenotype(source, seq.shape, anny, joint_map, config)
    fit = fit_joints(anny, targets, joint_map, config, shape=shape, offsets=offsets)
    moved = _on_fitted_body(seq, source, anny, fit)
    note = {"retarget_source_body": f"{seq.body_model}-{seq.gender}"}
    moved.provenance = {k: v for k, v in seq.provenance.items() if k != "created_utc"} | note
    fitted = joint_positions(anny, moved.shape, moved.joint_rotvec().astype(np.float64), moved.root_transl)
    theirs, ours = hand_frames(source, joints), hand_frames(anny, fitted)
    position = np.linalg.norm(theirs[..., :3, 3] - ours[..., :3, 3], axis=-1) * 1000.0  # (T, 2) mm
    angle = np.degrees(geodesic_angle(torch.as_tensor(theirs[..., :3, :3]), torch.as_tensor(ours[..., :3, :3])).numpy())
    result = BodyRetarget(
        sequence=moved,
        joint_error_mm=fit.joint_error_mm,
        joint_offset_mm=fit.offset_mm,
        wrist_position_mm=position.mean(0),
        wrist_position_max_mm=float(position.max()),
        wrist_angle_deg=angle.mean(0),
        wrist_angle_max_deg=float(angle.max()),
        seconds=time.perf_counter() - start,
    )
    moved.provenance["retarget_body"] = json.dumps(result.summary(), sort_keys=True)
    return result


def smplx_like(seq: Sequence, anny: BodyModel, smplx: BodyModel, config: FitConfig | None = None) -> Sequence:
    """An SMPL-X sequence posed like the Anny sequence ``seq`` (``anny_fit_map``; betas fitted once), fingers
    carried over as anatomical rotations: Anny's own sequences as a dataset in SMPL-X (benchmarks, tests)."""
    joints = posed_joints(anny, seq)
    joint_map = anny_fit_map()
    targets = joints[:, [anny.joint_names.index(n) for n in joint_map.names]]
    return _on_fitted_body(seq, anny, smplx, fit_joints(smplx, targets, joint_map, config))
