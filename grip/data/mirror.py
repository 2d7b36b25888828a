"""A whole sequence reflected in the body's sagittal plane: left and right hands swapped, the object mirrored.

``mirror_sequence(seq, body)`` reflects the body (``grip.body.mirror``: each joint's rotation onto its
partner), the ground-truth hands, the contact labels (swapped) and the object's pose (``S R S``, ``S t``, with
``S = diag(-1, 1, 1)``); the object itself becomes its mirror image, whose vertices are ``v S`` with the faces'
winding reversed (``mirror_mesh_arrays``): the returned sequence names ``mesh_name`` as its mesh, which the
caller writes. Mirroring twice gives the sequence back (to float rounding).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from grip.body.base import BodyModel
from grip.body.mirror import REFLECTION, body_mirror
from grip.data.sequence import Sequence
from grip.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle

__all__ = ["mirror_mesh_arrays", "mirror_sequence"]


def mirror_sequence(seq: Sequence, body: BodyModel, mesh_name: str | None = None) -> Sequence:
    """The mirror image of ``seq`` (module docstring); ``mesh_name``: its object mesh (default: ``seq``'s)."""
    seq.check_body_model(body)
    mirror = body_mirror(body)
    rotations = seq.joint_rotations(torch.float64)
    rotvec = matrix_to_axis_angle(mirror.rotations(rotations)).numpy()
    hands = None
    if seq.hands_gt is not None:
        joints = torch.as_tensor(np.stack([h.finger_joints for h in body.hands]))
        full = rotations.clone()
        full[:, joints] = axis_angle_to_matrix(torch.as_tensor(seq.hands_gt, dtype=torch.float64))
        hands = matrix_to_axis_angle(mirror.rotations(full)[:, joints]).numpy().astype(seq.hands_gt.dtype)
    s = REFLECTION
    return dataclasses.replace(
        seq,
        root_orient=rotvec[:, 0].astype(seq.root_orient.dtype),
        pose=rotvec[:, 1:].astype(seq.pose.dtype),
        root_transl=mirror.translation(torch.as_tensor(seq.root_transl, dtype=torch.float64))
        .numpy()
        .astype(seq.root_transl.dtype),
        object_rotation=(s @ seq.object_rotation @ s).astype(seq.object_rotation.dtype),
        object_transl=(seq.object_transl @ s).astype(seq.object_transl.dtype),
        object_mesh=mesh_name or seq.object_mesh,
        hands_gt=hands,
        contact=None if seq.contact is None else seq.contact[:, ::-1].copy(),
        provenance={**seq.provenance, "mirrored": "true"},
    )


def mirror_mesh_arrays(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) vertices, (F, 3) faces -> the mirror-image mesh's: x negated, each face's winding reversed
    (so its normals still point outwards)."""
    return np.asarray(vertices) @ REFLECTION, np.asarray(faces)[:, ::-1].copy()
