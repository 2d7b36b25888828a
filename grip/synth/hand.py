"""One hand as the grasp optimiser sees it: a closed surface in the wrist's own frame.

``GraspHand`` poses only one side's fingers (anatomical angles, (B, 15, 3)) and gives
the closed hand surface (B, Vh + 1, 3) in the wrist frame, differentiably. It also
names the vertex groups the grasp loss and gates use: the pads of the five fingers
(palm-side vertices skinned mostly to each finger's distal joints) and the palm.
"""

from __future__ import annotations

import numpy as np
import torch
import trimesh

from grip.body.base import FINGERS, HANDS, BodyModel
from grip.body.hand_meshes import HandGroups, bone_parts, dominant_joints, static_meshes
from grip.sensors.hemisphere import palm_axes_in_wrist_frame


class GraspHand:
    """The ``side`` hand of one body shape, posed in its wrist frame.

    Attributes:
        faces: (F, 3) faces of the closed surface.
        volar, distal, radial: (3,) palm axes in the wrist frame.
        palm_centre: (3,) midpoint of wrist and middle-finger base, wrist frame.
        groups: pad and palm vertex groups.
    """

    def __init__(self, body: BodyModel, shape: torch.Tensor, side: str) -> None:
        self.body, self.side = body, side
        self.h = HANDS.index(side)
        self.dtype = torch.float32
        self.shape = torch.as_tensor(shape, dtype=body.dtype)
        self.poser = body.hand_poser(self.shape)
        self.spec = body.hands[self.h]
        self.faces = np.vstack(self.spec.surface_faces).astype(np.int64)
        rot = body.identity_rotations(1)
        with torch.no_grad():
            pose = self.poser.pose(rot, torch.zeros(1, 3, dtype=rot.dtype))
        self._wrist_inv = torch.linalg.inv(pose.wrist_frames[0, self.h].double()).to(self.dtype)
        # This side's chain and surface only (the optimiser's inner loop poses nothing else).
        rig = body.rig(self.shape)
        self._rig, kept = rig.subset([int(j) for j in self.spec.finger_joints])
        self._kept = torch.tensor(kept)
        ids = np.asarray(self.spec.surface_vertices)
        self._skin = body.skinned_points(self.shape, ids).remap({j: k for k, j in enumerate(kept)})
        self._cap = torch.as_tensor(np.asarray(self.spec.cap_loop), dtype=torch.long)
        axes = palm_axes_in_wrist_frame(body, self.shape)[self.h].double().numpy()
        self.distal, self.radial, self.volar = axes[:, 0], axes[:, 1], axes[:, 2]
        joints = (self._wrist_inv.double().numpy() @ np.c_[pose.joints[0, self.h].double().numpy(), np.ones(16)].T).T
        self.joints_rest = joints[:, :3]  # (16, 3) wrist frame, flat hand
        self.palm_centre = 0.5 * (joints[0, :3] + joints[7, :3])
        self.groups = self._groups()

    # -- posing --------------------------------------------------------------------------
    def _rotations(self, angles: torch.Tensor) -> torch.Tensor:
        """(B, 15, 3) angles of this hand -> (B, J, 3, 3) body rotations (other hand flat)."""
        batch = angles.shape[0]
        both = torch.zeros(batch, 2, 15, 3, dtype=angles.dtype)
        both = both.index_copy(1, torch.tensor([self.h]), angles[:, None])
        fingers = self.body.fingers_from_angles(both)
        rot = self.body.identity_rotations(batch).to(angles.dtype)
        return self.body.set_fingers(rot, fingers)

    def surface(self, angles: torch.Tensor) -> torch.Tensor:
        """(B, 15, 3) anatomical angles -> (B, Vh + 1, 3) closed surface in the wrist frame."""
        rot = self._rotations(angles.to(self.body.dtype))[:, self._kept]
        frames = self._rig.forward(rot, torch.zeros(angles.shape[0], 3, dtype=rot.dtype))
        feature = (
            self.body.pose_feature(self._rotations(angles.to(self.body.dtype)))
            if self._skin.posedirs is not None
            else None
        )
        verts = self._skin.pose(self._rig.skinning_transforms(frames), feature)
        verts = torch.cat([verts, verts[:, self._cap].mean(1, keepdim=True)], dim=1).to(self.dtype)
        return verts @ self._wrist_inv[:3, :3].T + self._wrist_inv[:3, 3]

    def finger_joints(self, angles: torch.Tensor) -> torch.Tensor:
        """(B, 15, 3) angles -> (B, 16, 3) wrist and finger joints in the wrist frame."""
        rot = self._rotations(angles.to(self.body.dtype))
        pose = self.poser.pose(rot, torch.zeros(angles.shape[0], 3, dtype=rot.dtype))
        joints = pose.joints[:, self.h].to(self.dtype)
        return joints @ self._wrist_inv[:3, :3].T + self._wrist_inv[:3, 3]

    def rotations_of(self, angles: np.ndarray) -> np.ndarray:
        """(..., 15, 3) angles of this hand -> (..., 15, 3, 3) finger rotation parameters."""
        both = torch.zeros(*angles.shape[:-2], 2, 15, 3, dtype=self.body.dtype)
        both[..., self.h, :, :] = torch.as_tensor(angles, dtype=self.body.dtype)
        return self.body.fingers_from_angles(both)[..., self.h, :, :, :].double().numpy()

    # -- vertex groups -------------------------------------------------------------------
    def _groups(self) -> HandGroups:
        with torch.no_grad():
            verts = self.surface(torch.zeros(1, 15, 3))[0].double().numpy()
        normals = trimesh.Trimesh(verts, self.faces, process=False).vertex_normals
        facing = normals @ self.volar
        ids = np.asarray(self.spec.surface_vertices)
        dominant = dominant_joints(self.body, self.shape, self.spec)
        finger_joints = np.asarray(self.spec.finger_joints).reshape(5, 3)
        pads = []
        for f in range(len(FINGERS)):
            on_finger = np.isin(dominant, finger_joints[f, 1:])
            pad = np.flatnonzero(on_finger & (facing[: len(ids)] > 0.3))
            pads.append(pad if len(pad) else np.flatnonzero(on_finger))
        palm_joints = [self.spec.wrist] + [j for j in self.body._descendants(self.spec.wrist) if j not in finger_joints]
        on_palm = np.isin(dominant, palm_joints)
        palm = np.flatnonzero(on_palm & (facing[: len(ids)] > 0.6))
        parts = bone_parts(dominant, finger_joints, self.faces)
        return HandGroups(pads=pads, palm=palm, parts=parts)

    def static_meshes(
        self, vertices: np.ndarray, near: np.ndarray | None = None
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """(V + 1, 3) closed surface -> one static mesh per bone, for physics (``grip.body.hand_meshes``)."""
        return static_meshes(vertices, self.faces, self.groups.parts, near)
