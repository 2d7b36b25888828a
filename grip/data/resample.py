"""Resampling sequences to the canonical frame rate (30 fps).

Target frame ``k`` is at time ``k / fps_out``; its position in the source is the
fractional frame index ``p_k = k * fps_in / fps_out``, for every ``p_k`` within
``[0, T - 1]`` (the output never extrapolates past the last source frame).

* Integer ratios ``fps_in / fps_out = n`` (GRAB: 120 -> 30, n = 4) decimate: the
  output keeps source frames ``0, n, 2n, ...`` exactly, values untouched.
* Any other rate interpolates between the frames ``i = floor(p)`` and ``i + 1``
  with weight ``w = p - i``: translations (and other vectors) linearly,
  rotations (root, every joint, ground-truth fingers, the object) by slerp, i.e.
  the geodesic ``R_i exp(w log(R_i^T R_{i+1}))`` along the shortest arc (the same
  curve as unit-quaternion slerp, ``roma.unitquat_slerp``), so results stay
  rotations. Where ``w == 0`` the source value is copied unchanged.
* Labels (per-hand contact, phase) take the nearest source frame.

Equal rates return an unchanged copy.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import roma
import torch

from grip.data.sequence import Sequence

TARGET_FPS = 30.0
_RATIO_TOLERANCE = 1e-6


def decimation_step(fps_in: float, fps_out: float = TARGET_FPS) -> int | None:
    """``n`` when ``fps_in / fps_out`` is an integer ``n >= 1`` (within 1e-6), else None."""
    ratio = fps_in / fps_out
    step = round(ratio)
    return int(step) if step >= 1 and abs(ratio - step) <= _RATIO_TOLERANCE * max(1.0, ratio) else None


def frame_positions(n_frames: int, fps_in: float, fps_out: float = TARGET_FPS) -> np.ndarray:
    """(K,) fractional source-frame indices of the output frames, all in ``[0, n_frames - 1]``."""
    if n_frames < 1:
        raise ValueError("a sequence needs at least one frame")
    if not (math.isfinite(fps_in) and math.isfinite(fps_out) and fps_in > 0 and fps_out > 0):
        raise ValueError(f"frame rates must be positive, got {fps_in} and {fps_out}")
    step = decimation_step(fps_in, fps_out)
    if step is not None:
        return np.arange(0, n_frames, step, dtype=np.float64)
    ratio = fps_in / fps_out
    count = math.floor((n_frames - 1) / ratio + 1e-9) + 1
    positions = np.arange(count, dtype=np.float64) * ratio
    snapped = np.round(positions)
    positions = np.where(np.abs(positions - snapped) < 1e-9, snapped, positions)
    return np.minimum(positions, n_frames - 1)


def _bracket(positions: np.ndarray, n_frames: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frame pairs (K,), (K,) and weights (K,) for fractional positions."""
    lower = np.clip(np.floor(positions).astype(np.int64), 0, n_frames - 1)
    upper = np.minimum(lower + 1, n_frames - 1)
    return lower, upper, positions - lower


def sample_linear(values: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """(T, ...) values at fractional frames (K,) -> (K, ...), linear interpolation."""
    values = np.asarray(values, dtype=np.float64)
    lower, upper, weight = _bracket(np.asarray(positions, dtype=np.float64), values.shape[0])
    w = weight.reshape((-1,) + (1,) * (values.ndim - 1))
    out = (1.0 - w) * values[lower] + w * values[upper]
    return np.where(w == 0, values[lower], out)


def sample_nearest(values: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """(T, ...) labels at fractional frames (K,) -> (K, ...), nearest source frame."""
    values = np.asarray(values)
    index = np.clip(np.floor(np.asarray(positions) + 0.5).astype(np.int64), 0, values.shape[0] - 1)
    return values[index]


def _project_rotations(matrices: np.ndarray) -> np.ndarray:
    """(N, 3, 3) near-rotations -> the nearest rotations (SVD, determinant +1)."""
    u, _, vt = np.linalg.svd(matrices)
    fix = np.ones((len(matrices), 3))
    fix[:, 2] = np.sign(np.linalg.det(u @ vt))
    return (u * fix[:, None, :]) @ vt


def _slerp(r0: np.ndarray, r1: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """(N, 3, 3) x (N, 3, 3) x (N,) -> (N, 3, 3): ``r0 exp(w log(r0^T r1))``."""
    a, b = torch.as_tensor(r0), torch.as_tensor(r1)
    relative = roma.rotmat_to_rotvec(a.transpose(-1, -2) @ b)
    return (a @ roma.rotvec_to_rotmat(torch.as_tensor(weight)[:, None] * relative)).numpy()


def sample_rotmat(rotmat: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """(T, ..., 3, 3) rotation matrices at fractional frames (K,) -> (K, ..., 3, 3), slerp."""
    rotmat = np.asarray(rotmat, dtype=np.float64)
    lower, upper, weight = _bracket(np.asarray(positions, dtype=np.float64), rotmat.shape[0])
    out = rotmat[lower].copy()
    moving = np.flatnonzero(weight != 0)
    if moving.size:  # inputs within tolerance of SO(3): project before log / exp
        r0 = _project_rotations(rotmat[lower[moving]].reshape(-1, 3, 3))
        r1 = _project_rotations(rotmat[upper[moving]].reshape(-1, 3, 3))
        w = np.repeat(weight[moving], r0.shape[0] // moving.size)
        out[moving] = _slerp(r0, r1, w).reshape(out[moving].shape)
    return out


def sample_rotvec(rotvec: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """(T, ..., 3) axis-angles at fractional frames (K,) -> (K, ..., 3), slerp.

    Interpolated entries come back with angles in [0, pi]; entries at integer
    positions are the source values unchanged.
    """
    rotvec = np.asarray(rotvec, dtype=np.float64)
    lower, upper, weight = _bracket(np.asarray(positions, dtype=np.float64), rotvec.shape[0])
    out = rotvec[lower].copy()
    moving = np.flatnonzero(weight != 0)
    if moving.size:
        r0 = roma.rotvec_to_rotmat(torch.as_tensor(rotvec[lower[moving]].reshape(-1, 3))).numpy()
        r1 = roma.rotvec_to_rotmat(torch.as_tensor(rotvec[upper[moving]].reshape(-1, 3))).numpy()
        w = np.repeat(weight[moving], r0.shape[0] // moving.size)
        slerped = roma.rotmat_to_rotvec(torch.as_tensor(_slerp(r0, r1, w))).numpy()
        out[moving] = slerped.reshape(out[moving].shape)
    return out


def resample_sequence(seq: Sequence, fps: float = TARGET_FPS) -> Sequence:
    """A copy of ``seq`` at ``fps``: decimation for integer ratios, else interpolation.

    Rotations (root_orient, pose, object_rotation, hands_gt) by slerp, translations
    linearly, contact and phase from the nearest frame. ``provenance['source_fps']``
    records the original rate when it changes.
    """
    if abs(seq.fps - fps) <= _RATIO_TOLERANCE * fps:
        return dataclasses.replace(seq, fps=float(fps))
    positions = frame_positions(seq.n_frames, float(seq.fps), fps)
    provenance = {**seq.provenance, "source_fps": f"{float(seq.fps):g}"}
    return dataclasses.replace(
        seq,
        fps=float(fps),
        root_orient=sample_rotvec(seq.root_orient, positions),
        root_transl=sample_linear(seq.root_transl, positions),
        pose=sample_rotvec(seq.pose, positions),
        object_rotation=sample_rotmat(seq.object_rotation, positions),
        object_transl=sample_linear(seq.object_transl, positions),
        hands_gt=None if seq.hands_gt is None else sample_rotvec(seq.hands_gt, positions),
        contact=None if seq.contact is None else sample_nearest(seq.contact, positions),
        phase=None if seq.phase is None else sample_nearest(seq.phase, positions),
        provenance=provenance,
    )
