"""Compute the sensor features of a sequence, batched over frames.

Per frame t and hand h (hands ordered (left, right)):
* ambient: 1024 points in a half ball of radius 0.2 m on the palm side, centred at the
  middle finger's base joint and rotated with the wrist; ``d`` = signed distance to the
  object surface; feature ``exp(-5 max(d, 0))`` (1 inside the object);
* proximity: the 99 sampled hand vertices; ``exp(-50 max(d, 0))``; signed ``d`` kept;
* future cues: for k = 1..n, the mean over the 99 vertices of ``max(d, 0)`` at frame
  t + k and its rate of change (m/s), frames past the end repeat the last one;
* voxel variant of the ambient sensor: occupied where ``d < 5 mm``.

Distances are taken in the object's frame (``R^T (p - t)``) against a structure built
once per object (``grip.geometry.distance.MeshDistance``).

``sequence_features`` is what the networks read of a sequence, named as in the shards: the sensors
plus the body's rotations in 6D and the ground truth; shard precompute (``grip.sensors.precompute``)
and the inference pipeline (``grip.inference.Pipeline.stage1_features``) both call it.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass

import numpy as np
import torch

from grip.body.base import BodyModel
from grip.data.sequence import Sequence
from grip.geometry.distance import MeshDistance
from grip.geometry.rotations import axis_angle_to_6d, axis_angle_to_matrix
from grip.runtime import ProcessCache
from grip.sensors.hemisphere import hemisphere_points, palm_axes_in_wrist_frame

HAND_INPUTS = ("flat", "mean", "sequence")
RIG_CACHE = 32  # sensor rigs a process keeps (``sensor_rig``: one per body shape and config)


@dataclass(frozen=True)
class SensorConfig:
    """Sensor settings (saved with every shard; ``digest`` names them)."""

    n_ambient: int = 1024
    ambient_radius: float = 0.2
    ambient_weight: float = 5.0
    proximity_weight: float = 50.0
    n_future: int = 10
    voxel_threshold: float = 0.005
    hand_input: str = "mean"  # stage-1 hands: "flat", "mean" or "sequence" (the file's own fingers)
    seed: int = 0
    chunk_frames: int = 2048

    def __post_init__(self) -> None:
        if self.hand_input not in HAND_INPUTS:
            raise ValueError(f"hand_input must be one of {HAND_INPUTS}, got {self.hand_input!r}")
        if self.n_future < 0 or self.n_ambient < 1:
            raise ValueError("n_future must be >= 0 and n_ambient >= 1")

    def digest(self) -> str:
        """Short hash of the settings that change the features (not chunking)."""
        values = {k: v for k, v in asdict(self).items() if k != "chunk_frames"}
        return hashlib.sha256(json.dumps(values, sort_keys=True).encode()).hexdigest()[:16]


@dataclass
class SensorFeatures:
    """Arrays for T frames (see the module docstring)."""

    ambient: np.ndarray  # (T, 2, A) float32 in [0, 1]
    ambient_sd: np.ndarray  # (T, 2, A) float32, metres
    proximity: np.ndarray  # (T, 2, 99) float32 in [0, 1]
    proximity_sd: np.ndarray  # (T, 2, 99) float32, metres
    future: np.ndarray  # (T, 2, n, 2) float32: mean distance (m), its rate (m/s)
    voxel: np.ndarray  # (T, 2, A) bool

    def as_dict(self) -> dict[str, np.ndarray]:
        return dict(self.__dict__)


class SensorRig:
    """Everything fixed for one body shape and config: the poser and the ambient points."""

    def __init__(self, body: BodyModel, shape: torch.Tensor, config: SensorConfig) -> None:
        self.body, self.config = body, config
        self.poser = body.hand_poser(shape)
        canonical = torch.tensor(hemisphere_points(config.n_ambient, config.ambient_radius, config.seed))
        axes = palm_axes_in_wrist_frame(body, shape)  # (2, 3, 3)
        self.ambient_local = (axes[:, None] @ canonical[None, :, :, None])[..., 0].to(body.dtype)  # (2, A, 3)

    def hand_points(self, rotations: torch.Tensor, translation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """World ambient points (B, 2, A, 3) and sampled vertices (B, 2, 99, 3)."""
        pose = self.poser.pose(rotations, translation)
        wrist_rot = pose.wrist_frames[..., :3, :3]  # (B, 2, 3, 3)
        ambient = torch.einsum("bhij,haj->bhai", wrist_rot, self.ambient_local)
        return ambient + pose.middle_base[:, :, None, :], pose.samples


_RIGS: ProcessCache[SensorRig] = ProcessCache(RIG_CACHE)


def sensor_rig(body: BodyModel, shape: np.ndarray | torch.Tensor, config: SensorConfig) -> SensorRig:
    """The ``SensorRig`` of ``body`` with shape (S,) under ``config``, built once per process (0.2-0.3 s on Anny)
    for the same body, shape values and config: a chunk job's sequences of one subject, its stages' pipelines;
    the last ``RIG_CACHE`` are kept."""
    values = np.asarray(torch.as_tensor(shape).detach().cpu(), dtype=np.float64)
    key = (body, values.shape, values.tobytes(), config.digest())
    return _RIGS.get(key, lambda: SensorRig(body, torch.as_tensor(values, dtype=body.dtype), config))


def sequence_rotations(
    body: BodyModel, seq: Sequence, config: SensorConfig, fingers: torch.Tensor | None = None
) -> torch.Tensor:
    """(T, J, 3, 3) body rotations with the stage's hands: ``fingers`` (T, 2, 15, 3, 3) if given."""
    if seq.n_joints != body.n_joints:
        raise ValueError(
            f"sequence {seq.sequence_id} has {seq.n_joints} joints, body model {body.name} has {body.n_joints}"
        )
    rot = seq.joint_rotations(body.dtype)
    if fingers is None and config.hand_input != "sequence":
        template = body.flat_hand() if config.hand_input == "flat" else body.mean_hand()
        fingers = template.to(body.dtype).expand(seq.n_frames, 2, 15, 3, 3)
    return rot if fingers is None else body.set_fingers(rot, fingers)


def compute_sensors(
    body: BodyModel,
    seq: Sequence,
    distance: MeshDistance,
    config: SensorConfig = SensorConfig(),
    fingers: torch.Tensor | None = None,
    rig: SensorRig | None = None,
    ambient: bool = True,
) -> SensorFeatures:
    """All sensor features of ``seq`` against its object (``distance`` built from its cleaned mesh).

    Args:
        fingers: optional (T, 2, 15, 3, 3) finger rotations (stage 2: the predicted hands);
            by default the stage-1 hands of ``config.hand_input``.
        rig: a ``SensorRig`` to reuse across sequences with the same body shape.
        ambient: False skips the ambient points (their features come back empty, (T, 2, 0)).
    """
    rig = rig or sensor_rig(body, seq.shape, config)
    rotations = sequence_rotations(body, seq, config, fingers)
    transl = torch.as_tensor(seq.root_transl, dtype=body.dtype)
    obj_rot = torch.as_tensor(seq.object_rotation, dtype=body.dtype)
    obj_t = torch.as_tensor(seq.object_transl, dtype=body.dtype)
    ambient_sd, proximity_sd = [], []
    with torch.no_grad():
        for start in range(0, seq.n_frames, config.chunk_frames):
            sl = slice(start, start + config.chunk_frames)
            ambient_points, samples = rig.hand_points(rotations[sl], transl[sl])
            points = torch.cat([ambient_points, samples], dim=2) if ambient else samples  # (B, 2, A + 99, 3)
            local = (points - obj_t[sl, None, None]) @ obj_rot[sl, None]  # R^T (p - t), row-vector form
            sd = distance.signed_distance(local)
            n_ambient = config.n_ambient if ambient else 0
            ambient_sd.append(sd[:, :, :n_ambient])
            proximity_sd.append(sd[:, :, n_ambient:])
    return _features(torch.cat(ambient_sd), torch.cat(proximity_sd), seq.fps, config)


def _features(ambient_sd: torch.Tensor, proximity_sd: torch.Tensor, fps: float, config: SensorConfig) -> SensorFeatures:
    ambient_d = ambient_sd.clamp_min(0)
    proximity_d = proximity_sd.clamp_min(0)
    mean = proximity_d.mean(dim=-1)  # (T, 2)
    future = future_cues(mean, config.n_future, fps)
    return SensorFeatures(
        ambient=torch.exp(-config.ambient_weight * ambient_d).numpy(),
        ambient_sd=ambient_sd.numpy(),
        proximity=torch.exp(-config.proximity_weight * proximity_d).numpy(),
        proximity_sd=proximity_sd.numpy(),
        future=future.numpy(),
        voxel=(ambient_sd < config.voxel_threshold).numpy(),
    )


def future_cues(mean_distance: torch.Tensor, n_future: int, fps: float) -> torch.Tensor:
    """(T, 2) mean distance per frame -> (T, 2, n, 2): distance and rate (m/s) at t+1..t+n, edges repeated."""
    T = mean_distance.shape[0]
    frames = torch.arange(T)[:, None] + torch.arange(0, n_future + 1)[None, :]  # (T, n + 1): t .. t+n
    ahead = mean_distance[frames.clamp(max=T - 1)]  # (T, n + 1, 2)
    rate = (ahead[:, 1:] - ahead[:, :-1]) * fps
    return torch.stack([ahead[:, 1:], rate], dim=-1).permute(0, 2, 1, 3).contiguous()


def body_rot6d(rotvec: np.ndarray) -> np.ndarray:
    """(T, J, 3) axis-angles -> (T, J, 6) float32, as the shards store them."""
    return axis_angle_to_6d(torch.as_tensor(rotvec)).numpy().astype(np.float32)


def sequence_features(
    body: BodyModel,
    seq: Sequence,
    distance: MeshDistance,
    config: SensorConfig,
    rig: SensorRig | None = None,
    ambient: bool = True,
    ground_truth: bool = True,
) -> dict[str, np.ndarray]:
    """Sensor features plus what the networks read beside them, all (T, ...), named as in the shards.

    Beside the stage-1 sensors (``SensorFeatures``; ``voxel`` as uint8): ``body_rot6d`` (T, J, 6)
    (the file's hands), ``body_shape`` (T, S), ``object_velocity`` (T, 3) m/s (world, backward
    difference, first frame 0) and, when the file has ground-truth hands and ``ground_truth``,
    ``hands_gt_rot6d`` (T, 2, 15, 6) and ``proximity_gt_sd`` (T, 2, 99) (signed distances of the
    ground-truth hands' samples). ``ambient`` False skips the ambient points (``compute_sensors``).
    """
    rig = rig or sensor_rig(body, seq.shape, config)
    features = compute_sensors(body, seq, distance, config, rig=rig, ambient=ambient).as_dict()
    features["voxel"] = features["voxel"].astype(np.uint8)
    features["body_rot6d"] = body_rot6d(seq.joint_rotvec())
    features["body_shape"] = np.broadcast_to(seq.shape.astype(np.float32), (seq.n_frames, seq.shape.size)).copy()
    # in the file's dtype, as the shards have stored it since v1 (the inference path's
    # ``grip.inference.steps.object_velocity`` differences in float64)
    velocity = np.diff(seq.object_transl, axis=0, prepend=seq.object_transl[:1]) * seq.fps
    features["object_velocity"] = velocity.astype(np.float32)
    if ground_truth and seq.hands_gt is not None:
        features["hands_gt_rot6d"] = body_rot6d(seq.hands_gt)
        gt_fingers = axis_angle_to_matrix(torch.as_tensor(seq.hands_gt, dtype=body.dtype))
        gt = compute_sensors(body, seq, distance, config, fingers=gt_fingers, rig=rig, ambient=False)
        features["proximity_gt_sd"] = gt.proximity_sd
    return features
