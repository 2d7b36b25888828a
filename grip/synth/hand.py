"""One hand as the grasp optimiser sees it: a closed surface in the wrist's own frame.

``GraspHand`` poses only one side's fingers (anatomical angles, (B, 15, 3)) and gives
the closed hand surface (B, Vh + 1, 3) in the wrist frame, differentiably. It also
names the vertex groups the grasp loss and gates use: the pads of the five fingers
(palm-side vertices skinned mostly to each finger's distal joints) and the palm.

The surface is the optimiser's inner loop (150 steps, forward and backward, per batch of
candidates), so it poses only what moves: every bone above the fingers keeps its rest
rotation, so its skinning transform, and every vertex skinned to such bones alone, is a
constant of the shape (``FingerChain``); each call then runs the fingers' share alone
(``grip.body.fingers.FingerBlend``: three levels of finger forward kinematics, one product
with the (V, 15) weights).
Models with pose-corrective blend shapes (SMPL-X) take the full rig (``_rig_surface``).
"""

from __future__ import annotations

import numpy as np
import torch
import trimesh

from grip.body.base import FINGERS, HANDS, BodyModel
from grip.body.fingers import FingerBlend
from grip.body.hand_meshes import HandGroups, bone_parts, dominant_joints, static_meshes
from grip.body.kinematics import Rig, SkinnedPoints
from grip.geometry.rotations import axis_angle_to_matrix
from grip.sensors.hemisphere import palm_axes_in_wrist_frame


class FingerChain:
    """One hand's surface in its wrist frame as a function of its 15 finger rotations alone.

    Built from a rig (whose joints above the fingers stay at rest), the rig positions of the 15 finger
    joints (canonical order: five fingers of three joints, each the child of the one before), the surface's
    skinning and the wrist frame's inverse (4, 4). The knuckles' parents at rest and every vertex's share
    from the bones above the fingers are computed once in float64 and kept in ``dtype``; the fingers'
    share is ``grip.body.fingers.FingerBlend``.
    """

    def __init__(self, rig: Rig, fingers: list[int], skin: SkinnedPoints, wrist_inv: torch.Tensor, dtype) -> None:
        self.finger_blend = FingerBlend(rig, fingers, skin, dtype)
        eye = torch.eye(3, dtype=torch.float64).expand(1, rig.n_joints, 3, 3)
        rest = wrist_inv.double() @ rig.forward(eye, torch.zeros(1, 3, dtype=torch.float64))[0]  # (J, 4, 4)
        parents = self.finger_blend.parents
        self.base_rot = rest[parents, :3, :3].to(dtype)  # (5, 3, 3): the knuckles' parents at rest
        self.base_pos = rest[parents, :3, 3].to(dtype)  # (5, 3)
        moving = torch.zeros(rig.n_joints, dtype=torch.bool)
        moving[self.finger_blend.chain] = True
        fixed = (rest @ rig.bind_inverse.double())[~moving, :3, :]  # (J - 15, 3, 4) constant skinning transforms
        weights = skin.dense_weights(rig.n_joints).double()  # (V, J)
        points = torch.cat([skin.rest.double(), torch.ones(len(skin.rest), 1, dtype=torch.float64)], 1)
        blended = (weights[:, ~moving] @ fixed.reshape(-1, 12)).reshape(-1, 3, 4)
        self.fixed_part = (blended @ points[..., None])[..., 0].to(dtype)  # (V, 3)

    def vertices(self, rotations: torch.Tensor) -> torch.Tensor:
        """(B, 15, 3, 3) finger rotation parameters -> (B, V, 3) surface vertices in the wrist frame."""
        batch = rotations.shape[0]
        base_rot, base_pos = self.base_rot.expand(batch, 5, 3, 3), self.base_pos.expand(batch, 5, 3)
        return self.fixed_part + self.finger_blend(base_rot, base_pos, rotations)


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
        position = {j: k for k, j in enumerate(kept)}
        self._chain = (
            FingerChain(
                self._rig, [position[int(j)] for j in self.spec.finger_joints], self._skin, self._wrist_inv, self.dtype
            )
            if self._skin.posedirs is None
            else None
        )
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
        if self._chain is None:
            return self._rig_surface(angles)
        rotvec = (self.body.finger_frames[self.h].to(self.dtype) @ angles.to(self.dtype)[..., None])[..., 0]
        verts = self._chain.vertices(axis_angle_to_matrix(rotvec))
        return torch.cat([verts, verts[:, self._cap].mean(1, keepdim=True)], dim=1)

    def _rig_surface(self, angles: torch.Tensor) -> torch.Tensor:
        """``surface`` through the whole rig of this hand's chain (pose-corrective blend shapes included)."""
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
