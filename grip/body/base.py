"""The body-model interface shared by every backend.

Conventions:
* Hands are ordered ``HANDS = ("left", "right")`` in every ``(..., 2, ...)`` array.
* The 15 finger joints of a hand are in the canonical order thumb, index, middle,
  ring, pinky, three joints each from the palm outwards (``FINGER_JOINT_NAMES``).
* ``rotations`` (B, J, 3, 3) are the model's own per-joint rotation parameters
  (root at index 0 = global orientation); ``translation`` (B, 3) is the model's
  own root translation. What a parameter means is the backend's convention; the
  canonical sequence file records the backend by name.
* Finger poses can also be given as anatomical angles (B, 2, 15, 3) =
  (flexion, twist, abduction) in radians, the rotation vector in each joint's
  anatomical frame (``finger_frames``); limits are boxes in that space.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
import torch

from grip.body.kinematics import Rig, SkinnedPoints
from grip.geometry.rotations import axis_angle_to_matrix

HANDS = ("left", "right")
FINGERS = ("thumb", "index", "middle", "ring", "pinky")
FINGER_JOINT_NAMES = tuple(f"{f}{k}" for f in FINGERS for k in (1, 2, 3))
N_FINGER_JOINTS = 15
N_HAND_SAMPLES = 99


@dataclass(frozen=True)
class HandSpec:
    """Indices that define one hand on a body model.

    Attributes:
        side: "left" or "right".
        wrist: joint index of the wrist.
        middle_base: joint index of the middle finger's base (MCP) joint.
        finger_joints: (15,) joint indices in canonical order.
        sample_vertices: (99,) body-vertex indices of the proximity-sensor sample.
        surface_vertices: (Vh,) body-vertex indices of the hand surface.
        surface_faces: (F, 3) faces into ``surface_vertices`` plus one extra vertex
            (index Vh, the wrist cap's centre = mean of ``cap_loop``), closed.
        cap_loop: (L,) indices into ``surface_vertices`` of the wrist boundary loop.
        fingertip_vertices: (5,) body-vertex indices of the fingertips, canonical order.
    """

    side: str
    wrist: int
    middle_base: int
    finger_joints: np.ndarray
    sample_vertices: np.ndarray
    surface_vertices: np.ndarray
    surface_faces: np.ndarray
    cap_loop: np.ndarray
    fingertip_vertices: np.ndarray


@dataclass(frozen=True)
class ArmJoints:
    """Joint indices of one arm, from the trunk outwards.

    ``chain`` are the joints arm inverse kinematics moves (shoulder to wrist,
    twist bones included where the model has them); ``denoise`` are the joints
    ANet corrects (shoulder and elbow; the wrist is the last entry of ``chain``).
    """

    side: str
    shoulder: int
    elbow: int
    wrist: int
    chain: tuple[int, ...]
    denoise: tuple[int, ...]


@dataclass
class BodyOutput:
    """Full-body forward result: vertices (B, V, 3), joint positions (B, J, 3)."""

    vertices: torch.Tensor
    joints: torch.Tensor


@dataclass
class HandPose:
    """What the sensors need, for both hands (order ``HANDS``).

    Attributes:
        wrist_frames: (B, 2, 4, 4) world frames of the wrists.
        middle_base: (B, 2, 3) middle-finger base joint positions (ambient-sensor origin).
        joints: (B, 2, 16, 3) wrist then the 15 finger joints (canonical order).
        samples: (B, 2, 99, 3) the sampled hand vertices.
    """

    wrist_frames: torch.Tensor
    middle_base: torch.Tensor
    joints: torch.Tensor
    samples: torch.Tensor


class BodyModel(ABC):
    """A parametric body with two real hands."""

    name: str
    joint_names: list[str]
    parents: list[int]
    faces: np.ndarray
    hands: tuple[HandSpec, HandSpec]
    finger_frames: torch.Tensor  # (2, 15, 3, 3): anatomical axes (columns) in parameter axes
    finger_limits: torch.Tensor  # (2, 15, 3, 2): [min, max] of (flexion, twist, abduction)
    dtype: torch.dtype

    # -- shape and pose conventions ------------------------------------------------
    @abstractmethod
    def arm_joints(self, side: str) -> ArmJoints:
        """The joints of the ``side`` ("left" or "right") arm."""

    @abstractmethod
    def body_joints(self) -> np.ndarray:
        """(Nb,) joint indices the networks read as the body pose: no root, no hands, no toes or eyes."""

    @property
    def n_joints(self) -> int:
        return len(self.parents)

    @property
    @abstractmethod
    def shape_dim(self) -> int:
        """Length of the shape vector (phenotype or betas)."""

    @abstractmethod
    def default_shape(self) -> torch.Tensor:
        """(S,) the average body."""

    def _descendants(self, joint: int) -> list[int]:
        """``joint`` and every joint below it (parents precede children)."""
        out = [joint]
        for j, p in enumerate(self.parents):
            if p in out:
                out.append(j)
        return out

    def identity_rotations(self, batch: int) -> torch.Tensor:
        """(B, J, 3, 3) all-identity rotation parameters."""
        return torch.eye(3, dtype=self.dtype).expand(batch, self.n_joints, 3, 3).clone()

    def flat_hand(self) -> torch.Tensor:
        """(2, 15, 3, 3) identity finger rotations (the model's rest hand)."""
        return torch.eye(3, dtype=self.dtype).expand(2, N_FINGER_JOINTS, 3, 3).clone()

    @abstractmethod
    def mean_hand(self) -> torch.Tensor:
        """(2, 15, 3, 3) the relaxed mean hand."""

    # -- the model's own full-body implementation ------------------------------------
    @abstractmethod
    def forward(self, shape: torch.Tensor, rotations: torch.Tensor, translation: torch.Tensor) -> BodyOutput:
        """Full body. shape (S,), rotations (B, J, 3, 3), translation (B, 3)."""

    # -- what the fast path is built from --------------------------------------------
    @abstractmethod
    def rig(self, shape: torch.Tensor) -> Rig:
        """The posable tree of all J joints for one shape (S,)."""

    @abstractmethod
    def skinned_points(self, shape: torch.Tensor, vertex_ids: np.ndarray) -> SkinnedPoints:
        """Rest positions and weights of the vertices ``vertex_ids`` for one shape."""

    def pose_feature(self, rotations: torch.Tensor) -> torch.Tensor | None:
        """(B, P) input of pose-corrective blend shapes, or None for models without them."""
        return None

    # -- finger helpers ---------------------------------------------------------------
    def finger_joint_index(self) -> torch.Tensor:
        """(2, 15) joint indices of both hands' finger joints."""
        return torch.tensor(np.stack([h.finger_joints for h in self.hands]), dtype=torch.long)

    def set_fingers(self, rotations: torch.Tensor, fingers: torch.Tensor) -> torch.Tensor:
        """A copy of (B, J, 3, 3) ``rotations`` with both hands' (B, 2, 15, 3, 3) finger rotations."""
        out = rotations.clone()
        out[:, self.finger_joint_index().reshape(-1)] = fingers.reshape(fingers.shape[0], 30, 3, 3).to(out.dtype)
        return out

    def get_fingers(self, rotations: torch.Tensor) -> torch.Tensor:
        """(B, J, 3, 3) -> (B, 2, 15, 3, 3) finger rotations."""
        return rotations[:, self.finger_joint_index()]

    def fingers_from_angles(self, angles: torch.Tensor) -> torch.Tensor:
        """(..., 2, 15, 3) anatomical angles -> (..., 2, 15, 3, 3) rotation parameters."""
        frames = self.finger_frames.to(angles.dtype)
        rotvec = (frames @ angles[..., None])[..., 0]
        return axis_angle_to_matrix(rotvec)

    def clamp_finger_angles(self, angles: torch.Tensor) -> torch.Tensor:
        """(..., 2, 15, 3) angles clamped into ``finger_limits``."""
        limits = self.finger_limits.to(angles.dtype)
        return torch.maximum(torch.minimum(angles, limits[..., 1]), limits[..., 0])

    def hand_poser(self, shape: torch.Tensor | None = None) -> HandPoser:
        """The fast path for one shape (default: ``default_shape()``)."""
        return HandPoser(self, self.default_shape() if shape is None else shape)


class HandPoser:
    """Poses only what the sensors need: hand joints, 2x99 samples, hand surfaces.

    Built once per body shape (a sequence has one); then each call is FK on the
    bones above and in the hands plus LBS of a few hundred vertices.
    """

    def __init__(self, model: BodyModel, shape: torch.Tensor) -> None:
        self.model = model
        full = model.rig(shape)
        hand_joints = [int(j) for h in model.hands for j in (h.wrist, *h.finger_joints)]
        sample_ids = np.concatenate([h.sample_vertices for h in model.hands])
        points = model.skinned_points(shape, sample_ids)
        used = sorted(set(points.joint_index[points.weight > 0].tolist()) | set(hand_joints))
        self.rig, self.kept = full.subset(used)
        position = {j: k for k, j in enumerate(self.kept)}
        self._kept = torch.tensor(self.kept, dtype=torch.long)
        self._joint_pos = torch.tensor(
            [[position[int(h.wrist)]] + [position[int(j)] for j in h.finger_joints] for h in model.hands],
            dtype=torch.long,
        )  # (2, 16)
        self._middle = torch.tensor([position[int(h.middle_base)] for h in model.hands], dtype=torch.long)
        self.samples = points.remap(position)
        surface_ids = np.concatenate([h.surface_vertices for h in model.hands])
        surface = model.skinned_points(shape, surface_ids)
        surface_used = sorted(set(surface.joint_index[surface.weight > 0].tolist()))
        self.surface_rig, surface_kept = full.subset(surface_used)
        self.surface_kept = torch.tensor(surface_kept, dtype=torch.long)
        self.surface = surface.remap({j: k for k, j in enumerate(surface_kept)})
        self.surface_split = [len(h.surface_vertices) for h in model.hands]

    def pose(self, rotations: torch.Tensor, translation: torch.Tensor) -> HandPose:
        """(B, J, 3, 3), (B, 3) -> ``HandPose``."""
        frames = self.rig.forward(rotations[:, self._kept], translation)
        transforms = self.rig.skinning_transforms(frames)
        feature = self.model.pose_feature(rotations) if self.samples.posedirs is not None else None
        samples = self.samples.pose(transforms, feature).reshape(rotations.shape[0], 2, N_HAND_SAMPLES, 3)
        joints = frames[:, self._joint_pos, :3, 3]
        return HandPose(
            wrist_frames=frames[:, self._joint_pos[:, 0]],
            middle_base=frames[:, self._middle, :3, 3],
            joints=joints,
            samples=samples,
        )

    def surfaces(self, rotations: torch.Tensor, translation: torch.Tensor) -> list[torch.Tensor]:
        """Closed hand surfaces: per hand (B, Vh + 1, 3), faces in ``HandSpec.surface_faces``."""
        frames = self.surface_rig.forward(rotations[:, self.surface_kept], translation)
        feature = self.model.pose_feature(rotations) if self.surface.posedirs is not None else None
        verts = self.surface.pose(self.surface_rig.skinning_transforms(frames), feature)
        out = []
        for hand, part in zip(self.model.hands, torch.split(verts, self.surface_split, dim=1), strict=False):
            centre = part[:, torch.as_tensor(hand.cap_loop, dtype=torch.long)].mean(1, keepdim=True)
            out.append(torch.cat([part, centre], dim=1))
        return out
