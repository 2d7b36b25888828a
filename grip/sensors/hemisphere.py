"""Ambient-sensor points: uniform in a half ball on the palm side of each hand."""

from __future__ import annotations

import numpy as np
import torch

from grip.body.base import BodyModel
from grip.body.hands import palm_frame


def hemisphere_points(count: int, radius: float, seed: int) -> np.ndarray:
    """(count, 3) points uniform in the half ball {|q| <= radius, q_z >= 0}; deterministic."""
    rng = np.random.default_rng(seed)
    direction = rng.standard_normal((count, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    direction[:, 2] = np.abs(direction[:, 2])
    return direction * (radius * rng.uniform(0.0, 1.0, (count, 1)) ** (1.0 / 3.0))


def palm_axes_in_wrist_frame(body: BodyModel, shape: torch.Tensor | None = None) -> torch.Tensor:
    """(2, 3, 3) per hand, the columns (distal, radial, volar) in the wrist's own frame.

    Read at the flat hand. The ambient points are given in these axes (z = volar),
    so both hands' point sets are mirror images of each other.
    """
    poser = body.hand_poser(shape)
    rot = body.identity_rotations(1)
    pose = poser.pose(rot, torch.zeros(1, 3, dtype=rot.dtype))
    out = []
    for h, hand in enumerate(body.hands):
        joints = pose.joints[0, h].double().numpy()
        distal, radial, volar = palm_frame(joints, hand.side, 0, 7, 4, 13)
        wrist = pose.wrist_frames[0, h, :3, :3].double().numpy()
        out.append(wrist.T @ np.column_stack([distal, radial, volar]))
    return torch.tensor(np.stack(out))
