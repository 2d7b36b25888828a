"""The forearms as static meshes for physics: the body vertices skinned mostly to a lower-arm joint.

A held object can rest on a forearm (a large box carried with both arms), so the physics scene holds the
forearms beside the hands. Each forearm is the set of body vertices whose largest skinning weight is on a
joint of the arm chain from the elbow up to (not including) the wrist, with the body-mesh faces among them
(an open surface: Bullet's static triangle meshes need not be closed). On Anny: 241 vertices and 436 faces
per forearm. Posed like the hand surfaces (``grip.body.base.HandPoser``): FK on the bones above them, then
linear blend skinning of those vertices only.
"""

from __future__ import annotations

import numpy as np
import torch

from grip.body.base import HANDS, BodyModel


def forearm_vertices(body: BodyModel, shape: torch.Tensor, side: str) -> np.ndarray:
    """(V,) body-vertex indices of the ``side`` forearm for one shape (S,)."""
    arm = body.arm_joints(side)
    lower = list(arm.chain[arm.chain.index(arm.elbow) : arm.chain.index(arm.wrist)])
    every = np.arange(int(body.faces.max()) + 1)
    skin = body.skinned_points(shape, every)
    dominant = skin.joint_index.gather(1, skin.weight.argmax(1, keepdim=True))[:, 0].numpy()
    return np.flatnonzero(np.isin(dominant, lower))


def local_faces(faces: np.ndarray, vertex_ids: np.ndarray) -> np.ndarray:
    """(F', 3) the faces (F, 3) whose three vertices are all in ``vertex_ids``, renumbered into it."""
    inside = np.isin(faces, vertex_ids).all(axis=1)
    lookup = np.full(int(faces.max()) + 1, -1, dtype=np.int64)
    lookup[vertex_ids] = np.arange(len(vertex_ids))
    return lookup[faces[inside]]


class ForearmPoser:
    """Both forearms of one body shape: ``faces`` per side (F, 3) into that side's posed vertices."""

    def __init__(self, body: BodyModel, shape: torch.Tensor | np.ndarray) -> None:
        shape = torch.as_tensor(np.asarray(shape), dtype=body.dtype)
        self.body = body
        ids = [forearm_vertices(body, shape, side) for side in HANDS]
        self.faces = [local_faces(np.asarray(body.faces), v) for v in ids]
        self._split = [len(v) for v in ids]
        points = body.skinned_points(shape, np.concatenate(ids))
        used = sorted(set(points.joint_index[points.weight > 0].tolist()))
        self.rig, kept = body.rig(shape).subset(used)
        self._kept = torch.tensor(kept, dtype=torch.long)
        self.points = points.remap({j: k for k, j in enumerate(kept)})

    def vertices(self, rotations: torch.Tensor, translation: torch.Tensor) -> list[np.ndarray]:
        """(B, J, 3, 3) joint rotations, (B, 3) root translation -> per side (B, V, 3) world vertices (float64)."""
        with torch.no_grad():
            frames = self.rig.forward(rotations[:, self._kept], translation)
            feature = self.body.pose_feature(rotations) if self.points.posedirs is not None else None
            posed = self.points.pose(self.rig.skinning_transforms(frames), feature)
        return [part.double().numpy() for part in torch.split(posed, self._split, dim=1)]
