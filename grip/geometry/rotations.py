"""Rotation conversions with one documented 6D convention.

Convention (used everywhere in grip): the 6D representation of a rotation matrix
``R`` is its first two COLUMNS, concatenated: ``r6 = [R[:, 0], R[:, 1]]`` of shape
``(..., 6)`` (Zhou et al. 2019). Decoding orthonormalises them with Gram-Schmidt
(``roma.special_gramschmidt``) and completes the third column by a cross product.

Matrices act on column vectors (``x' = R @ x``). Axis-angle vectors are
``angle * unit_axis`` in radians.
"""

from __future__ import annotations

import math

import roma
import torch


def matrix_to_6d(rotmat: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) rotation matrices -> (..., 6): first two columns."""
    return torch.cat([rotmat[..., :, 0], rotmat[..., :, 1]], dim=-1)


def sixd_to_matrix(r6: torch.Tensor) -> torch.Tensor:
    """(..., 6) -> (..., 3, 3) rotation matrices (Gram-Schmidt on the two columns)."""
    columns = torch.stack([r6[..., 0:3], r6[..., 3:6]], dim=-1)  # (..., 3, 2)
    return roma.special_gramschmidt(columns)


def axis_angle_to_matrix(rotvec: torch.Tensor) -> torch.Tensor:
    """(..., 3) axis-angle -> (..., 3, 3)."""
    return roma.rotvec_to_rotmat(rotvec)


def matrix_to_axis_angle(rotmat: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) -> (..., 3) axis-angle with angle in [0, pi]."""
    return roma.rotmat_to_rotvec(rotmat)


def axis_angle_to_6d(rotvec: torch.Tensor) -> torch.Tensor:
    """(..., 3) -> (..., 6)."""
    return matrix_to_6d(axis_angle_to_matrix(rotvec))


def sixd_to_axis_angle(r6: torch.Tensor) -> torch.Tensor:
    """(..., 6) -> (..., 3)."""
    return matrix_to_axis_angle(sixd_to_matrix(r6))


def skew(v: torch.Tensor) -> torch.Tensor:
    """(..., 3) -> (..., 3, 3) cross-product matrices ``[v]_x`` (``[v]_x w = v x w``)."""
    zero = torch.zeros_like(v[..., 0])
    x, y, z = v.unbind(-1)
    return torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], dim=-1).reshape(*v.shape, 3)


def geodesic_angle(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) x (..., 3, 3) -> (...,) angle of a^T b in radians."""
    return roma.rotmat_geodesic_distance(a, b)


def project_to_rotation(matrix: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) any matrices -> the nearest rotations (Frobenius; ``roma.special_procrustes``).

    Applied to a sum of rotations it gives their chordal L2 mean."""
    return roma.special_procrustes(matrix)


def smooth_rotations(rotations: torch.Tensor, sigma: float) -> torch.Tensor:
    """(T, ..., 3, 3) rotations over time -> the same, each the Gaussian-weighted chordal mean of its frames
    within 3 ``sigma`` (frames; the window shrinks at the ends: only frames that exist count). ``sigma`` 0: a copy.
    """
    if sigma < 0:
        raise ValueError(f"sigma must be >= 0, got {sigma}")
    n_frames = rotations.shape[0]
    radius = min(math.ceil(3 * sigma), n_frames - 1) if n_frames else 0
    if radius <= 0:
        return rotations.clone()
    offsets = torch.arange(-radius, radius + 1)
    weights = torch.exp(-0.5 * (offsets / sigma) ** 2).to(torch.float64)
    frames = torch.arange(n_frames)
    total = torch.zeros(rotations.shape, dtype=torch.float64)
    for offset, weight in zip(offsets.tolist(), weights, strict=True):
        source = frames + offset
        inside = (source >= 0) & (source < n_frames)
        total[frames[inside]] += weight * rotations[source[inside]].double()
    return project_to_rotation(total).to(rotations.dtype)


def rigid(rotmat: torch.Tensor, translation: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3), (..., 3) -> (..., 4, 4) homogeneous transforms."""
    out = torch.zeros((*rotmat.shape[:-2], 4, 4), dtype=rotmat.dtype, device=rotmat.device)
    out[..., :3, :3] = rotmat
    out[..., :3, 3] = translation
    out[..., 3, 3] = 1.0
    return out
