"""Noise models applied to copies of sequences (training augmentation and robustness tests).

* arm noise: Gaussian axis-angle perturbation per frame of each arm's shoulder, elbow and
  wrist (std 0.01, 0.03, 0.03 rad by default), optionally temporally correlated (a
  first-order low-pass with time constant ``correlation_s``, rescaled to keep the std);
* hand-pose noise: Gaussian axis-angle perturbation of every finger joint (0.3 or 0.5 rad);
* hand-translation noise: the wrist moved by a Gaussian offset (0.01 or 0.02 m) through a
  rotation of the shoulder that displaces the wrist by that much (the body model has no
  free wrist translation), constant over a sequence or per frame;
* flat-hand and mean-hand inputs (``grip.data.input_hands.with_input_hands``): the fingers in
  ``pose`` replaced by identity or the model's mean hand.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import torch

from grip.body.base import HANDS, BodyModel
from grip.data.input_hands import with_fingers
from grip.data.sequence import Sequence
from grip.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle

__all__ = ["ArmNoise", "add_arm_noise", "add_hand_pose_noise", "add_hand_translation_noise"]


@dataclass(frozen=True)
class ArmNoise:
    """Per-joint standard deviations (rad) and optional temporal correlation (s; 0 = white)."""

    shoulder: float = 0.01
    elbow: float = 0.03
    wrist: float = 0.03
    correlation_s: float = 0.0


def _perturb(rotvec: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """Compose (..., 3) axis-angle rotations with (..., 3) axis-angle noise: R_noise @ R."""
    r = axis_angle_to_matrix(torch.as_tensor(rotvec, dtype=torch.float64))
    n = axis_angle_to_matrix(torch.as_tensor(noise, dtype=torch.float64))
    return matrix_to_axis_angle(n @ r).numpy()


def _correlated(rng: np.random.Generator, shape: tuple[int, ...], std: float, alpha: float) -> np.ndarray:
    white = rng.normal(0.0, 1.0, shape)
    if alpha >= 1.0:
        return white * std
    out = np.empty(shape)
    out[0] = white[0]
    for t in range(1, shape[0]):
        out[t] = (1 - alpha) * out[t - 1] + np.sqrt(1 - (1 - alpha) ** 2) * white[t]
    return out * std


def add_arm_noise(seq: Sequence, body: BodyModel, noise: ArmNoise, rng: np.random.Generator) -> Sequence:
    """A copy of ``seq`` with noisy shoulders, elbows and wrists in ``pose``."""
    pose = seq.pose.copy()
    alpha = 1.0 if noise.correlation_s <= 0 else 1.0 - np.exp(-1.0 / (noise.correlation_s * seq.fps))
    for side in HANDS:
        arm = body.arm_joints(side)
        for joint, std in ((arm.shoulder, noise.shoulder), (arm.elbow, noise.elbow), (arm.wrist, noise.wrist)):
            delta = _correlated(rng, (seq.n_frames, 3), std, alpha)
            pose[:, joint - 1] = _perturb(pose[:, joint - 1], delta)
    return dataclasses.replace(seq, pose=pose, provenance=seq.provenance | {"arm_noise": str(noise)})


def add_hand_pose_noise(seq: Sequence, body: BodyModel, std: float, rng: np.random.Generator) -> Sequence:
    """A copy whose input fingers (``pose``) are the ground truth perturbed by ``std`` rad axis-angle noise."""
    if seq.hands_gt is None:
        raise ValueError(f"sequence {seq.sequence_id}: hand-pose noise needs ground-truth hands")
    noisy = _perturb(seq.hands_gt, rng.normal(0.0, std, seq.hands_gt.shape))
    return with_fingers(seq, body, noisy, {"hand_pose_noise": f"{std:g}"})


def add_hand_translation_noise(
    seq: Sequence, body: BodyModel, std: float, rng: np.random.Generator, per_frame: bool = False
) -> Sequence:
    """A copy whose wrists are displaced by about ``std`` m (Gaussian), via a shoulder rotation."""
    rot = seq.joint_rotations(body.dtype)
    frames = body.rig(torch.as_tensor(seq.shape, dtype=body.dtype)).forward(
        rot, torch.as_tensor(seq.root_transl, dtype=body.dtype)
    )
    pose = seq.pose.copy()
    for side in HANDS:
        arm = body.arm_joints(side)
        length = float((frames[0, arm.wrist, :3, 3] - frames[0, arm.shoulder, :3, 3]).norm())
        count = seq.n_frames if per_frame else 1
        delta = np.broadcast_to(rng.normal(0.0, std / length, (count, 3)), (seq.n_frames, 3)).copy()
        pose[:, arm.shoulder - 1] = _perturb(pose[:, arm.shoulder - 1], delta)
    return dataclasses.replace(seq, pose=pose, provenance=seq.provenance | {"hand_translation_noise": f"{std:g}"})
