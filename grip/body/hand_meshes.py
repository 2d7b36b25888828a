"""Hand surfaces split by bone: vertex groups of the closed hand surface and the per-bone static meshes.

The closed surface of a hand is its body-model vertices plus the wrist cap's centre (V + 1 vertices, faces
``np.vstack(spec.surface_faces)``). Each face belongs to the bone that moves it most: the palm (everything
not skinned mostly to a finger joint, the cap centre too) or one of the 15 finger segments. Physics gives
every bone its own static body (``static_meshes``); the grasp optimiser (``grip.synth.hand.GraspHand``)
adds the pad and palm vertex groups (``HandGroups``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from grip.body.base import HANDS, BodyModel, HandSpec


@dataclass
class HandGroups:
    """Vertex indices into the closed surface: pads (5 arrays, canonical finger order), palm;
    ``parts``: the faces split by the bone that moves them (palm, then 15 finger segments)."""

    pads: list[np.ndarray]
    palm: np.ndarray
    parts: list[np.ndarray]


def dominant_joints(body: BodyModel, shape: torch.Tensor, spec: HandSpec) -> np.ndarray:
    """(V,) per hand-surface vertex of ``spec``, the joint with the largest skinning weight."""
    skin = body.skinned_points(shape, np.asarray(spec.surface_vertices))
    return skin.joint_index.gather(1, skin.weight.argmax(1, keepdim=True))[:, 0].numpy()


def bone_parts(dominant: np.ndarray, finger_joints: np.ndarray, faces: np.ndarray) -> list[np.ndarray]:
    """Face indices per bone (palm, then the finger segments that have faces) of the closed surface.

    ``dominant`` (V,) from ``dominant_joints``, ``finger_joints`` (5, 3), ``faces`` (F, 3) into V + 1 vertices."""
    n = len(dominant)
    segment = np.full(n + 1, 0)  # 0 = palm (the cap centre too), k + 1 = finger joint k
    for k, joint in enumerate(finger_joints.reshape(-1)):
        segment[:n][dominant == joint] = k + 1
    face_segment = segment[faces].max(1)
    parts = [np.flatnonzero(face_segment == k) for k in range(16)]
    return [p for p in parts if len(p)]


def static_meshes(
    vertices: np.ndarray, faces: np.ndarray, parts: list[np.ndarray], near: np.ndarray | None = None
) -> list[tuple[np.ndarray, np.ndarray]]:
    """(V + 1, 3) closed surface -> one static mesh per part, for physics.

    Bullet keeps at most four contact points per pair of bodies, so a hand given as one
    mesh touches an object at four points at most: a grasp of five fingers never holds.
    One body per bone gives every finger segment its own contacts. ``near``: optional
    (V + 1,) bool, vertices near the object; parts without one are left out (they cannot touch).
    """
    if near is not None:
        parts = [part for part in parts if near[faces[part]].any()]
    return [(vertices, faces[part]) for part in parts]


class HandBones:
    """The ``side`` hand of one body shape split by bone: ``faces`` (F, 3) of the closed surface, ``parts``;
    per bone, ``vertex_ids`` (n,) of the surface vertices its faces use and those faces renumbered into
    them, ``bone_faces`` (f, 3)."""

    def __init__(self, body: BodyModel, shape: torch.Tensor | np.ndarray, side: str) -> None:
        spec = body.hands[HANDS.index(side)]
        self.faces = np.vstack(spec.surface_faces).astype(np.int64)
        shape = torch.as_tensor(shape, dtype=body.dtype)
        finger_joints = np.asarray(spec.finger_joints).reshape(5, 3)
        self.parts = bone_parts(dominant_joints(body, shape, spec), finger_joints, self.faces)
        compact = [np.unique(self.faces[part], return_inverse=True) for part in self.parts]
        self.vertex_ids = [ids for ids, _ in compact]
        self.bone_faces = [inverse.reshape(-1, 3).astype(np.int64) for _, inverse in compact]

    def static_meshes(
        self, vertices: np.ndarray, near: np.ndarray | None = None
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """(V + 1, 3) closed surface -> one static mesh per bone: (n, 3) its own vertices, (f, 3) its faces.

        The same triangles as ``static_meshes`` without the other bones' vertices (pybullet reads the same
        world from them, and converting and copying the whole surface once per bone was most of building a
        world). ``near``: (V + 1,) bool; bones without a near vertex are left out.
        """
        return [
            (vertices[ids], faces)
            for ids, faces in zip(self.vertex_ids, self.bone_faces, strict=True)
            if near is None or near[ids].any()
        ]
