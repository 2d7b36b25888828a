"""What each network reads: the shard feature names, the frame windows and the named-input assembly.

Training (``grip.train``) and inference (``grip.inference``) both build the networks' inputs here.
Windows are frames t .. t+k of one sequence, edges repeated (``grip.data.windows.window_frames``;
the training reader ``ShardDataset(past=0, future=k)`` reads the same ones): window index 0 is
frame t, 1 is t+1 and so on; none of the networks reads the past frame. CNet reads frames t, t+1
(k = 1), RNet frame t (k = 0), ANet frames t .. t+F-1 (k = F - 1). Future cues are per frame in
the shards ((T, 2, n, 2), cues of t+1 .. t+n); CNet and ANet read those of frame t, and a model
with ``n_future`` < n the first ``n_future``.
"""

from __future__ import annotations

import numpy as np
import torch

from grip.data.windows import window_frames
from grip.geometry.rotations import matrix_to_6d
from grip.models.cnet import AMBIENT_FEATURE
from grip.models.config import CNetConfig, InputSpec

GT_FEATURES = ["hands_gt_rot6d", "proximity_gt_sd"]
RNET_FEATURES = ["body_rot6d", "body_shape", "hands_in_rot6d", "proximity_in", *GT_FEATURES]
ANET_FEATURES = ["body_rot6d", "body_shape", "proximity", "future", "object_velocity"]

__all__ = [
    "ANET_FEATURES",
    "GT_FEATURES",
    "RNET_FEATURES",
    "anet_inputs",
    "cnet_features",
    "cnet_inputs",
    "rnet_inputs",
    "sequence_windows",
    "window_frames",
]


def sequence_windows(features: dict[str, np.ndarray], names: list[str], future: int) -> dict[str, torch.Tensor]:
    """Each frame's window of one sequence, as ``ShardDataset(past=0, future)`` reads them: (T, future + 1, ...)."""
    n_frames = next(iter(features.values())).shape[0]
    frames = window_frames(n_frames, future)
    return {name: torch.from_numpy(features[name][frames].astype(np.float32)) for name in names}


# -- CNet --------------------------------------------------------------------------------------------


def cnet_features(config: CNetConfig, targets: bool = True) -> list[str]:
    """The shard features CNet reads (and its training targets)."""
    names = ["body_rot6d", "body_shape"]
    if config.proximity:
        names.append("proximity")
    if config.ambient != "none":
        names.append(AMBIENT_FEATURE[config.ambient])
    if config.n_future > 0:
        names.append("future")
    return names + (GT_FEATURES if targets else [])


def cnet_inputs(window: dict[str, torch.Tensor], spec: InputSpec, config: CNetConfig) -> dict[str, torch.Tensor]:
    """Windows (B, >= 2, ...) -> CNet's named inputs (frames t and t+1)."""
    joints = torch.as_tensor(spec.body_joints)
    inputs = {
        "body_rot6d": window["body_rot6d"][:, :2][:, :, joints],
        "body_shape": window["body_shape"][:, 0],
    }
    if config.proximity:
        inputs["proximity"] = window["proximity"][:, :2]
    if config.ambient != "none":
        name = AMBIENT_FEATURE[config.ambient]
        inputs[name] = window[name][:, :2]
    if config.n_future > 0:
        inputs["future"] = window["future"][:, 0, :, : config.n_future]
    return inputs


# -- RNet --------------------------------------------------------------------------------------------


def rnet_inputs(window: dict[str, torch.Tensor], spec: InputSpec) -> dict[str, torch.Tensor]:
    """RNet windows (B, 1, ...) -> its named inputs."""
    return {
        "body_rot6d": window["body_rot6d"][:, 0][:, torch.as_tensor(spec.body_joints)],
        "hands_rot6d": window["hands_in_rot6d"][:, 0],
        "body_shape": window["body_shape"][:, 0],
        "proximity": window["proximity_in"][:, 0],
    }


# -- ANet --------------------------------------------------------------------------------------------


def anet_inputs(
    arm_rot6d: torch.Tensor,
    rot: torch.Tensor,
    body_shape: torch.Tensor,
    proximity: torch.Tensor,
    rates: torch.Tensor,
    object_velocity: torch.Tensor,
) -> dict[str, torch.Tensor]:
    """ANet's named inputs, for a batch or one window (then without the batch axis): the current arms
    ``arm_rot6d`` (..., K, 6), the input rotations ``rot`` (..., F, K, 3, 3) whose residuals
    R_{k-1}^T R_k it reads, and the sensor inputs as they go in (see ``grip.models.anet``)."""
    return {
        "arm_rot6d": arm_rot6d,
        "arm_residual6d": matrix_to_6d(rot[..., :-1, :, :, :].transpose(-1, -2) @ rot[..., 1:, :, :, :]),
        "body_shape": body_shape,
        "proximity": proximity,
        "rates": rates,
        "object_velocity": object_velocity,
    }
