"""A hand's surface as a function of its 15 finger rotations alone, everything above the knuckles held.

Linear blend skinning is linear in the joints' skinning transforms, so a hand-surface vertex splits into
the part its finger bones carry and the part every other bone carries. With the bones above the
knuckles held (their frames given), the second part is a constant, and the first needs three levels of
finger forward kinematics (the five fingers at once) and one product that blends the 15 finger bones'
transforms with the (V, 15) weights (``FingerBlend``). Two users:

* the grasp optimiser of the synthetic engine (``grip.synth.hand``): the hand in its wrist frame, every
  bone above the fingers at rest;
* the contact projection after RNet (``grip.inference.projection``): the posed hands of a sequence, the
  knuckles' parents where the body puts them at each frame (``FingerSurfaces``).

Models with pose-corrective blend shapes (SMPL-X) change their rest shape with the finger pose, which
this split does not carry: for them ``FingerSurfaces`` poses the full rig (``HandPoser.surfaces``), the
same surfaces at several times the cost.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from grip.body.base import BodyModel
from grip.body.kinematics import Rig, SkinnedPoints


class FingerBlend:
    """The finger bones' share of a skinned surface: finger FK from the knuckles' parent frames, then LBS.

    Built from a rig, the rig positions of the 15 finger joints (canonical order: five fingers of three
    joints, each the child of the one before) and the surface's skinning (V vertices).

    Attributes:
        parents: (5,) rig index of each finger's knuckle parent (a metacarpal or the wrist).
    """

    def __init__(self, rig: Rig, fingers: list[int], skin: SkinnedPoints, dtype: torch.dtype) -> None:
        chain = np.asarray(fingers).reshape(5, 3)
        for f in range(5):
            for k in (1, 2):
                if rig.parents[chain[f, k]] != chain[f, k - 1]:
                    raise ValueError(f"finger joint {chain[f, k]} is not the child of {chain[f, k - 1]}")
        self.chain = torch.as_tensor(chain.ravel(), dtype=torch.long)
        self.parents = torch.as_tensor([rig.parents[j] for j in chain[:, 0]], dtype=torch.long)
        local, bind = rig.local.double(), rig.bind_inverse.double()
        self.local_rot = local[chain, :3, :3].to(dtype)  # (5, 3, 3, 3): rest rotation of each joint in its parent
        self.offsets = local[chain, :3, 3].to(dtype)  # (5, 3, 3): each joint's origin in its parent's frame
        self.bind_rot, self.bind_pos = bind[chain, :3, :3].to(dtype), bind[chain, :3, 3].to(dtype)
        self.weights = skin.dense_weights(rig.n_joints).double()[:, self.chain]  # (V, 15)
        weighted_rest = self.weights[..., None] * skin.rest.double()[:, None, :]  # (V, 15, 3): w_vc x_v
        self.blend = torch.cat([weighted_rest.reshape(len(skin.rest), 45), self.weights], 1).to(dtype)  # (V, 60)

    def __call__(self, base_rot: torch.Tensor, base_pos: torch.Tensor, rotations: torch.Tensor) -> torch.Tensor:
        """Knuckle parents' frames (B, 5, 3, 3), (B, 5, 3) and finger rotations (B, 15, 3, 3) -> (B, V, 3):
        ``sum_c w_vc (W_c B_c^-1 x_v)`` over the 15 finger bones c, in the parents' (world or wrist) frame."""
        batch = rotations.shape[0]
        composed = self.local_rot @ rotations.reshape(batch, 5, 3, 3, 3)  # (B, 5, 3, 3, 3): A_c D_c
        rot = [base_rot @ composed[:, :, 0]]
        pos = [base_pos + (base_rot @ self.offsets[:, 0, :, None])[..., 0]]
        for k in (1, 2):
            pos.append(pos[-1] + (rot[-1] @ self.offsets[:, k, :, None])[..., 0])
            rot.append(rot[-1] @ composed[:, :, k])
        world_rot, world_pos = torch.stack(rot, 2), torch.stack(pos, 2)  # (B, 5, 3, 3, 3), (B, 5, 3, 3)
        skin_rot = world_rot @ self.bind_rot  # W_c B_c^-1
        skin_pos = (world_rot @ self.bind_pos[..., None])[..., 0] + world_pos
        # sum_c w_vc (R_c x_v + t_c) as one product: [w_vc x_v | w_vc] (V, 60) @ [R_c^T ; t_c] (B, 60, 3)
        stacked = torch.cat([skin_rot.transpose(-1, -2).reshape(batch, 45, 3), skin_pos.reshape(batch, 15, 3)], 1)
        moved = self.blend @ stacked.permute(1, 0, 2).reshape(60, batch * 3)  # one (V, 60) @ (60, 3B) product
        return moved.reshape(-1, batch, 3).transpose(0, 1)


class HeldFrames(NamedTuple):
    """What ``FingerSurfaces.hold`` fixes at B frames: the knuckles' parents' frames per hand (B, 2, 5, 3, 3),
    (B, 2, 5, 3), per hand every vertex's share from the bones other than the fingers (B, Vh, 3), and the
    posed frames themselves (B, J, 3, 3), (B, 3) (the full rig's path)."""

    base_rot: torch.Tensor
    base_pos: torch.Tensor
    fixed: list[torch.Tensor]
    rotations: torch.Tensor
    translation: torch.Tensor


class FingerSurfaces:
    """Both hands' surface vertices of one body shape, world frame, as a function of the fingers alone.

    ``hold(rotations, translation)`` fixes everything but the fingers at B posed frames; then
    ``vertices(held, fingers)`` gives each hand's (B, Vh, 3) surface vertices (``HandPoser.surfaces``
    without the cap centre) for any finger rotations (B, 2, 15, 3, 3), differentiably and exactly (linear
    blend skinning is linear in the bone transforms).
    """

    def __init__(self, body: BodyModel, shape: torch.Tensor, dtype: torch.dtype = torch.float32) -> None:
        self.body, self.dtype = body, dtype
        self.poser = body.hand_poser(shape)
        self.full_rig = self.poser.surface.posedirs is not None  # blend shapes: the finger split does not hold
        position = {j: k for k, j in enumerate(self.poser.surface_kept.tolist())}
        rig = self.poser.surface_rig
        split = np.cumsum([0, *self.poser.surface_split])
        self.blends = []
        for h, hand in enumerate(body.hands):
            skin = SkinnedPoints(
                self.poser.surface.rest[split[h] : split[h + 1]],
                self.poser.surface.joint_index[split[h] : split[h + 1]],
                self.poser.surface.weight[split[h] : split[h + 1]],
            )
            self.blends.append(FingerBlend(rig, [position[int(j)] for j in hand.finger_joints], skin, dtype))

    def hold(self, rotations: torch.Tensor, translation: torch.Tensor) -> HeldFrames:
        """Posed frames (B, J, 3, 3), (B, 3) -> what stays fixed when only the fingers move."""
        with torch.no_grad():
            rotations = rotations.to(self.body.dtype)
            frames = self.poser.surface_rig.forward(rotations[:, self.poser.surface_kept], translation)
            surfaces = self.poser.surfaces(rotations, translation)
            fingers = self.body.get_fingers(rotations).to(self.dtype)
            base_rot, base_pos, fixed = [], [], []
            for h, blend in enumerate(self.blends):
                parent = frames[:, blend.parents].to(self.dtype)
                base_rot.append(parent[..., :3, :3])
                base_pos.append(parent[..., :3, 3])
                own = blend(base_rot[-1], base_pos[-1], fingers[:, h])
                fixed.append(surfaces[h][:, :-1].to(self.dtype) - own)
        return HeldFrames(torch.stack(base_rot, 1), torch.stack(base_pos, 1), fixed, rotations, translation)

    def vertices(self, held: HeldFrames, fingers: torch.Tensor) -> list[torch.Tensor]:
        """``hold``'s fixed parts for B frames and finger rotations (B, 2, 15, 3, 3) -> per hand (B, Vh, 3), each
        hand posed with the other's fingers as held (``hand``; the same unless blend shapes couple the hands)."""
        return [self.hand(held, h, fingers[:, h]) for h in range(len(self.blends))]

    def hand(self, held: HeldFrames, h: int, fingers: torch.Tensor) -> torch.Tensor:
        """Hand ``h``'s (B, Vh, 3) vertices with its finger rotations (B, 15, 3, 3), the rest as ``hold`` fixed it."""
        if self.full_rig:
            both = self.body.get_fingers(held.rotations).to(fingers.dtype)
            both = torch.cat([both[:, :h], fingers[:, None], both[:, h + 1 :]], 1)
            rotations = self.body.set_fingers(held.rotations.to(fingers.dtype), both).to(self.body.dtype)
            return self.poser.surfaces(rotations, held.translation)[h][:, :-1].to(self.dtype)
        return held.fixed[h] + self.blends[h](held.base_rot[:, h], held.base_pos[:, h], fingers.to(self.dtype))
