"""Both hands of a sequence posed with the body model, and measured against the object.

Hands are posed with the body model's fast path (``HandPoser``): the closed hand surfaces (T, 2, V + 1, 3)
(the last vertex of each hand is its wrist cap's centre) and the 16 hand joints (T, 2, 16, 3), world
frame, metres. Everything measured against the object is measured in the object's frame, ``R^T (p - t)``,
with the object's ``MeshDistance`` (exact near the surface).

Contact frames (T, 2), one column per hand: the ``contact`` labels if present, else frames where some vertex
of the reference hands is within ``CONTACT_REACH`` (5 mm) of the object (``contact_mask``).

Shared by the physics check (``grip.physics.sequence``), the evaluation (``grip.evaluate``) and grasp
transfer (``grip.transfer``); it needs only the body model and the sequence, so it lives at the data level.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from grip.body.base import BodyModel
from grip.data.sequence import Sequence
from grip.geometry.distance import MeshDistance
from grip.geometry.rotations import axis_angle_to_matrix

CONTACT_REACH = 0.005  # m: a hand is in contact when one of its vertices is this close to the object


@dataclass
class PosedHands:
    """Both hands over T frames, world frame, metres.

    Attributes:
        surfaces: (T, 2, V + 1, 3) closed surfaces (last vertex: the wrist cap's centre).
        joints: (T, 2, 16, 3) wrist then the 15 finger joints (canonical order).
    """

    surfaces: np.ndarray
    joints: np.ndarray

    @property
    def vertices(self) -> np.ndarray:
        """(T, 2, V, 3) the hand-surface vertices of the body model (no cap centre)."""
        return self.surfaces[:, :, :-1]


def sequence_fingers(seq: Sequence, body: BodyModel) -> np.ndarray:
    """(T, 2, 15, 3, 3) the finger rotations in ``seq.pose`` (the hands being evaluated)."""
    seq.check_body_model(body)
    rot = seq.joint_rotations(torch.float64)
    return body.get_fingers(rot).numpy()


def ground_truth_fingers(seq: Sequence) -> np.ndarray:
    """(T, 2, 15, 3, 3) the ground-truth finger rotations; ValueError if the file has none."""
    if seq.hands_gt is None:
        raise ValueError(f"sequence {seq.sequence_id}: no ground-truth hands (hands_gt)")
    return axis_angle_to_matrix(torch.as_tensor(seq.hands_gt, dtype=torch.float64)).numpy()


class HandPosing:
    """Poses both hands of one body shape; ``faces`` (per hand (F, 3)) index the closed surfaces."""

    def __init__(self, body: BodyModel, shape: np.ndarray, chunk: int = 512) -> None:
        self.body, self.chunk = body, chunk
        self.shape = torch.as_tensor(np.asarray(shape), dtype=body.dtype)
        self.poser = body.hand_poser(self.shape)
        self.faces = [np.vstack(hand.surface_faces).astype(np.int64) for hand in body.hands]

    def __call__(self, seq: Sequence, fingers: np.ndarray | None = None) -> PosedHands:
        """The hands of ``seq``'s body with ``fingers`` (T, 2, 15, 3, 3) (default: those in ``seq.pose``)."""
        seq.check_body_model(self.body)
        rot = seq.joint_rotations(torch.float64)
        if fingers is not None:
            fingers = torch.tensor(np.asarray(fingers), dtype=torch.float64)  # a copy: the input may be read-only
            if fingers.shape != (seq.n_frames, 2, 15, 3, 3):
                raise ValueError(f"fingers must be ({seq.n_frames}, 2, 15, 3, 3), got {tuple(fingers.shape)}")
            rot = self.body.set_fingers(rot, fingers)
        rot = rot.to(self.body.dtype)  # converted in float64 first: equal axis-angles give equal hands
        transl = torch.as_tensor(seq.root_transl, dtype=self.body.dtype)
        surfaces, joints = [], []
        with torch.no_grad():
            for start in range(0, seq.n_frames, self.chunk):
                sl = slice(start, start + self.chunk)
                per_hand = self.poser.surfaces(rot[sl], transl[sl])
                surfaces.append(torch.stack(per_hand, dim=1).double().numpy())
                joints.append(self.poser.pose(rot[sl], transl[sl]).joints.double().numpy())
        return PosedHands(np.concatenate(surfaces), np.concatenate(joints))


def to_object_frame(points: np.ndarray, seq: Sequence) -> np.ndarray:
    """(T, ..., 3) world points -> the object's frame of each frame, ``R^T (p - t)``."""
    points = np.asarray(points, dtype=np.float64)
    extra = (1,) * (points.ndim - 2)
    rotation = seq.object_rotation.reshape(seq.n_frames, *extra, 3, 3).astype(np.float64)
    transl = seq.object_transl.reshape(seq.n_frames, *extra, 3).astype(np.float64)
    return np.einsum("t...ji,t...j->t...i", rotation, points - transl)


def signed_distances(distance: MeshDistance, seq: Sequence, points: np.ndarray) -> np.ndarray:
    """(T, ..., 3) world points -> (T, ...) signed distances (m, negative inside) to the object."""
    local = torch.as_tensor(to_object_frame(points, seq), dtype=torch.float32)
    return distance.signed_distance(local).double().numpy()


# -- contact frames ------------------------------------------------------------------------------


def touching(sd: np.ndarray, reach: float = CONTACT_REACH) -> np.ndarray:
    """(T, 2, V) signed distances -> (T, 2) bool: some vertex inside or within ``reach`` of the object."""
    return np.asarray(sd).min(axis=-1) <= reach


def contact_mask(labels: np.ndarray | None, reference_sd: np.ndarray) -> tuple[np.ndarray, str]:
    """(T, 2) contact frames and where they come from: the (T, 2) contact labels, else ``touching(reference_sd)``."""
    if labels is not None:
        return np.asarray(labels, dtype=bool), "labels"
    return touching(reference_sd), "distance"
