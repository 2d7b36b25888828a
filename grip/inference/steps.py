"""The per-stage pieces the batched pipeline (``grip.inference.pipeline``) and the streaming path
(``grip.inference.streaming``) share: ANet's steps and windows, RNet's refinement, the joint and
timing helpers, and the output record ``Prediction``.

ANet (its ``ANetConfig.current_frame``; K arm joints = ``spec.arm_joints``, F = ``n_frames``):

* "clean" (the paper): trained with a CLEAN current frame and noisy next frames
  (training's ``anet_batch``). At inference no clean frame exists, so ANet runs
  autoregressively, one frame per step: the current frame of step t is what step t - 1 gave
  for frame t (the first frame is taken as given), the next F - 1 frames are the input arms.
  Step t emits R_t C_0 for frame t and keeps R_{t+1} C_1 as the next current frame. Its
  errors feed back, and can grow.
* "noisy": trained with every frame noisy, so every window t .. t+F-1 of the INPUT arms is
  run independently (batched); frame t is the chordal mean of the estimates R_t C_k of the
  windows t-k that hold it (k < F). Nothing feeds back.

CNet's step is the network's own ``CNet.predict_hands``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from grip.data.sequence import Sequence
from grip.data.windows import window_frames
from grip.geometry.rotations import matrix_to_6d, matrix_to_axis_angle, project_to_rotation, sixd_to_matrix
from grip.inference.projection import ProjectionReport
from grip.models import ANet, RNet
from grip.models.inputs import anet_inputs, rnet_inputs
from grip.sensors.features import body_rot6d

__all__ = [
    "FPS",
    "Prediction",
    "anet_step",
    "body_rot6d",
    "denoise_arms",
    "object_velocity",
    "refine",
    "replace_joints",
    "timed",
    "with_rotvec",
]

FPS = 30.0  # the rate every network was trained at


@dataclass
class Prediction:
    """The outputs for one sequence of T frames (float32).

    Attributes:
        hands: (T, 2, 15, 3, 3) final finger rotations (the contact projection's, else RNet's, else CNet's).
        hands_cnet: (T, 2, 15, 3, 3) CNet's finger rotations (the "w/o RNet" result).
        arms: (T, K, 3, 3) ANet's arm rotations of ``arm_joints``, or None without ANet.
        proximity_refine: (T, 2, 99) exp(-w d) recomputed on CNet's hands (RNet's input), or None.
        arm_joints: the joint indices of ``arms`` (left arm, then right).
        timings: seconds per stage ("anet", "sensors", "cnet", "recompute", "rnet", "projection"; "stream"
            for the streaming path) and "total".
        projection: what the contact projection did (``ProjectionReport``), or None without one.
    """

    sequence_id: str
    hands: torch.Tensor
    hands_cnet: torch.Tensor
    arms: torch.Tensor | None
    proximity_refine: np.ndarray | None
    arm_joints: tuple[int, ...]
    timings: dict[str, float]
    projection: ProjectionReport | None = None

    @property
    def n_frames(self) -> int:
        return int(self.hands.shape[0])


@contextlib.contextmanager
def timed(timings: dict[str, float], name: str) -> Iterator[None]:
    """Add the seconds the block takes to ``timings[name]``."""
    start = time.perf_counter()
    yield
    timings[name] = timings.get(name, 0.0) + time.perf_counter() - start


def object_velocity(transl: np.ndarray, fps: float) -> np.ndarray:
    """(T, 3) object translations -> (T, 3) float32 velocity (m/s): backward difference, 0 at frame 0."""
    transl = np.asarray(transl, dtype=np.float64)
    return (np.diff(transl, axis=0, prepend=transl[:1]) * fps).astype(np.float32)


def replace_joints(rotvec: np.ndarray, joints: Iterable[int], rotations: torch.Tensor) -> np.ndarray:
    """A copy of (T, J, 3) axis-angles with the joints ``joints`` set to (T, K, 3, 3) ``rotations``."""
    out = rotvec.copy()
    out[:, list(joints)] = matrix_to_axis_angle(rotations.double()).numpy()
    return out


def with_rotvec(seq: Sequence, rotvec: np.ndarray) -> Sequence:
    """``seq`` with its joint rotations (T, J, 3) replaced (root first)."""
    return dataclasses.replace(seq, root_orient=rotvec[:, 0], pose=rotvec[:, 1:])


def _placement(model: nn.Module) -> tuple[torch.device, torch.dtype]:
    """Where a network's weights are, and their dtype (its inputs go there)."""
    weight = next(model.parameters())
    return weight.device, weight.dtype


# -- ANet ---------------------------------------------------------------------------------------------


@torch.inference_mode()
def anet_step(
    anet: ANet,
    current: torch.Tensor,
    following: torch.Tensor,
    shape: np.ndarray,
    proximity: np.ndarray,
    rates: np.ndarray | torch.Tensor,
    velocity: np.ndarray,
) -> torch.Tensor:
    """One ANet step: (K, 3, 3) current arms, (F - 1, K, 3, 3) next input arms, shape (S,), proximity
    (2 frames, 2, 99), distance rates (2, F - 1), object velocity (F, 3) -> (F, K, 3, 3) denoised arms."""
    rot = torch.cat([current[None], following]).float()
    inputs = anet_inputs(
        matrix_to_6d(rot[0]),
        rot,
        torch.as_tensor(shape, dtype=torch.float32),
        torch.as_tensor(proximity),
        torch.as_tensor(rates),
        torch.as_tensor(velocity),
    )
    device, dtype = _placement(anet)
    corrections = anet({k: v[None].to(device, dtype) for k, v in inputs.items()}).corrections6d[0]
    return rot @ sixd_to_matrix(corrections.float().cpu())


def denoise_arms(
    anet: ANet, arms: torch.Tensor, shape: np.ndarray, proximity: np.ndarray, future: np.ndarray, velocity: np.ndarray
) -> torch.Tensor:
    """ANet over a whole sequence as its ``current_frame`` says (module docstring): input arms (T, K, 3, 3),
    shape (S,), stage-1 proximity (T, 2, 99), future cues (T, 2, n, 2), object velocity (T, 3) -> (T, K, 3, 3)."""
    n_frames, window = arms.shape[0], anet.config.n_frames
    frames = window_frames(n_frames, window - 1)  # (T, F), edges repeated
    if anet.config.current_frame == "noisy":
        return _denoise_windows(anet, arms, shape, proximity, future, velocity, frames)
    out = torch.empty(arms.shape, dtype=torch.float32)
    current = arms[0]
    for t in range(n_frames):
        j = frames[t]
        rates = future[t, :, : window - 1, 1]
        denoised = anet_step(anet, current, arms[j[1:]], shape, proximity[j[:2]], rates, velocity[j])
        out[t], current = denoised[0], denoised[1]
    return out


@torch.inference_mode()
def _denoise_windows(
    anet: ANet,
    arms: torch.Tensor,
    shape: np.ndarray,
    proximity: np.ndarray,
    future: np.ndarray,
    velocity: np.ndarray,
    frames: np.ndarray,
    batch_size: int = 4096,
) -> torch.Tensor:
    """ "noisy" ANet: every window (frames (T, F) of the input arms) independently, batched; each frame the
    chordal mean of the (up to F) estimates of the windows that hold it. -> (T, K, 3, 3)."""
    window = anet.config.n_frames
    rot = arms.float()[frames]  # (T, F, K, 3, 3)
    inputs = anet_inputs(
        matrix_to_6d(rot[:, 0]),
        rot,
        torch.as_tensor(shape, dtype=torch.float32).expand(len(frames), -1),
        torch.as_tensor(proximity)[frames[:, :2]],
        torch.as_tensor(future[:, :, : window - 1, 1]),
        torch.as_tensor(velocity, dtype=torch.float32)[frames],
    )
    device, dtype = _placement(anet)
    corrections = torch.cat(
        [
            anet({k: v[i : i + batch_size].to(device, dtype) for k, v in inputs.items()}).corrections6d.float().cpu()
            for i in range(0, len(frames), batch_size)
        ]
    )
    estimates = rot @ sixd_to_matrix(corrections)  # (T, F, K, 3, 3)
    sums = torch.zeros(arms.shape, dtype=torch.float32).index_add_(
        0, torch.as_tensor(frames.reshape(-1)), estimates.reshape(-1, *arms.shape[1:])
    )
    return project_to_rotation(sums)


# -- RNet ---------------------------------------------------------------------------------------------


@torch.inference_mode()
def refine(
    rnet: RNet,
    rot6d: np.ndarray,
    hands6d: torch.Tensor,
    shape: np.ndarray,
    proximity: np.ndarray,
    batch_size: int,
) -> torch.Tensor:
    """RNet on B frames: body rotations (B, J, 6), CNet's hands (B, 2, 15, 6) (raw 6D, as in training), the
    body shape (S,), recomputed proximity (B, 2, 99) -> refined hands (B, 2, 15, 6)."""
    n_frames = hands6d.shape[0]
    window = {
        "body_rot6d": torch.as_tensor(rot6d)[:, None],
        "hands_in_rot6d": hands6d[:, None],
        "body_shape": torch.as_tensor(shape, dtype=torch.float32).expand(n_frames, -1)[:, None],
        "proximity_in": torch.as_tensor(proximity)[:, None],
    }
    inputs, (device, dtype) = rnet_inputs(window, rnet.spec), _placement(rnet)
    chunks = []
    for start in range(0, n_frames, batch_size):
        chunk = {k: v[start : start + batch_size].to(device, dtype) for k, v in inputs.items()}
        chunks.append(rnet(chunk).float().cpu())
    return torch.cat(chunks)
