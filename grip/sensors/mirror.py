"""The networks' features of the mirror-image scene, computed from the features themselves.

Reflect a whole interaction (body, both hands and object) in the body's sagittal plane and every
feature the networks read maps exactly onto a feature of the original (``grip.body.mirror``): the
left hand's sensors become the right hand's and the other way round, index for index (the hand
samples and the ambient points are mirror images), joint rotations go to their partner joint as
``K^T R K``, the object's world velocity is reflected, and the shape is unchanged. So a network can be
run on the mirror-image scene without building it, and a hand it predicts there mirrored back.

``mirror_features(features, body)`` maps a dict named as in the shards (any leading axes:
(T, ...) per frame or (B, F, ...) windows): ``body_rot6d`` (..., J, 6); the hands (..., 2, 15, 6)
``hands_gt_rot6d``, ``hands_in_rot6d``; per hand (..., 2, N) ``proximity``, ``proximity_in``,
``proximity_sd``, ``proximity_gt_sd``, ``ambient``, ``ambient_sd``, ``voxel``; ``future`` (..., 2, n, 2);
``object_velocity`` (..., 3); ``body_shape`` as it is. ``mirror_hands6d`` maps (..., 2, 15, 6) hands,
raw network outputs included. Mirroring twice gives back the input.
"""

from __future__ import annotations

import numpy as np
import torch

from grip.body.base import BodyModel
from grip.body.mirror import REFLECTION, body_mirror
from grip.geometry.rotations import matrix_to_6d, sixd_to_matrix

PER_HAND = ("proximity", "proximity_in", "proximity_sd", "proximity_gt_sd", "ambient", "ambient_sd", "voxel")
HANDS_6D = ("hands_gt_rot6d", "hands_in_rot6d")
UNCHANGED = ("body_shape",)
MIRRORED_FEATURES = frozenset((*UNCHANGED, *PER_HAND, *HANDS_6D, "future", "body_rot6d", "object_velocity"))

__all__ = ["MIRRORED_FEATURES", "mirror_features", "mirror_hands6d"]

Array = np.ndarray | torch.Tensor


def mirror_features(features: dict[str, Array], body: BodyModel) -> dict[str, Array]:
    """The features of the mirror-image scene (module docstring) for ``body`` (``grip.body.mirror.body_mirror``,
    ``MirrorError`` unless it is symmetric); each value keeps its type and dtype. ValueError for a feature
    name this module does not know how to mirror."""
    mirror = body_mirror(body)
    out: dict[str, Array] = {}
    for name, value in features.items():
        if name in UNCHANGED:
            out[name] = value
        elif name in PER_HAND:
            out[name] = _swap_hands(value, axis=-2)
        elif name == "future":
            out[name] = _swap_hands(value, axis=-3)
        elif name in HANDS_6D:
            out[name] = mirror_hands6d(value, body)
        elif name == "body_rot6d":
            out[name] = _apply(value, lambda x: matrix_to_6d(mirror.rotations(sixd_to_matrix(x))))
        elif name == "object_velocity":
            out[name] = _apply(value, lambda x: x @ torch.as_tensor(REFLECTION, dtype=x.dtype))
        else:
            known = ", ".join(sorted(MIRRORED_FEATURES))
            raise ValueError(f"feature {name!r} has no mirror image (grip.sensors.mirror knows {known})")
    return out


def mirror_hands6d(hands6d: Array, body: BodyModel) -> Array:
    """(..., 2, 15, 6) hands (left, right) -> those of the mirror-image scene, exact on raw (not orthonormal)
    6D wherever the finger reflections keep the first two axes among themselves (Anny: diag(-1, 1, 1)),
    else through the rotation matrices."""
    reflection = body_mirror(body).finger_reflection(body)[::-1].copy()  # (2, 15, 3, 3), the SOURCE hand's K per output
    return _apply(_swap_hands(hands6d, axis=-3), lambda x: _conjugate6d(x, torch.as_tensor(reflection, dtype=x.dtype)))


def _conjugate6d(x: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
    """(..., 6) raw 6D of R -> the 6D of K^T R K for (broadcast) K (..., 3, 3)."""
    if torch.all(k[..., 2, :2].abs() < 1e-9):  # K^T R K's first columns read only R's first two
        columns = torch.stack([x[..., :3], x[..., 3:]], dim=-1)  # (..., 3, 2)
        mapped = k.transpose(-1, -2) @ columns @ k[..., :2, :2]
        return torch.cat([mapped[..., 0], mapped[..., 1]], dim=-1)
    return matrix_to_6d(k.transpose(-1, -2) @ sixd_to_matrix(x) @ k)


def _swap_hands(value: Array, axis: int) -> Array:
    """``value`` with its hand axis (length 2) reversed."""
    if value.shape[axis] != 2:
        raise ValueError(f"expected 2 hands on axis {axis}, got shape {tuple(value.shape)}")
    if isinstance(value, torch.Tensor):
        return value.flip(axis)
    return np.flip(value, axis=axis).copy()


def _apply(value: Array, function) -> Array:
    """``function`` on a float64 tensor copy of ``value``, returned as ``value``'s type and dtype."""
    if isinstance(value, torch.Tensor):
        return function(value.double()).to(value.dtype)
    return function(torch.from_numpy(np.asarray(value, dtype=np.float64))).numpy().astype(value.dtype)
