"""A differentiable canonical hand for the losses: finger rotations -> the 99 samples and 16 joints.

The canonical hand is the body model's hand at the default body shape with every non-finger
joint at identity and zero root translation, expressed in each hand's WRIST frame. The losses
compare predicted and ground-truth hands there, so a vertex difference is caused by the finger
rotations alone: the networks predict only fingers (wrist and arm are inputs), and a rigid
wrist motion does not change the Euclidean vertex error. Using one shape for every subject
(instead of each sequence's own) scales errors by the hand-size ratio (a few per cent) and
lets one precomputed chain serve every batch, with no per-sample body FK.

It is the project's fast path (``body.hand_poser()``: its rig subset, sample skinning and
indices), specialised: frames of the non-finger joints are constants computed once, so a call
is FK over the levels of finger joints (three) plus the skinning of 2 x 99 vertices.
"""

from __future__ import annotations

import torch
from torch import nn

from grip.body.base import BodyModel


class CanonicalHand(nn.Module):
    """``hand(fingers (B, 2, 15, 3, 3)) -> (samples (B, 2, 99, 3), joints (B, 2, 16, 3))`` in wrist frames.

    ``joints`` are the wrist (the origin) then the 15 finger joints in canonical order. No
    parameters; the constants are non-persistent buffers, so ``.to(device)`` moves them.
    """

    def __init__(self, body: BodyModel, dtype: torch.dtype = torch.float32) -> None:
        super().__init__()
        self.body = body
        poser = body.hand_poser()
        rig, kept = poser.rig, poser.kept
        position = {j: k for k, j in enumerate(kept)}
        fingers = [position[int(j)] for h in body.hands for j in h.finger_joints]  # (30,) in the rig subset
        wrists = [position[int(h.wrist)] for h in body.hands]
        rest_rot = body.identity_rotations(1)[:, kept].to(torch.float64)
        frames = rig.forward(rest_rot, torch.zeros(1, 3, dtype=torch.float64))[0]  # (K, 4, 4) canonical, world
        to_wrist = torch.linalg.inv(frames[wrists])  # (2, 4, 4): world -> each hand's wrist frame
        slot = {k: i for i, k in enumerate(fingers)}
        parents = [rig.parents[k] for k in fingers]
        depth: list[int] = []
        for p in parents:  # a finger's parent precedes it in the canonical order
            depth.append(depth[slot[p]] + 1 if p in slot else 0)
        self.levels = [torch.tensor([i for i, d in enumerate(depth) if d == level]) for level in range(max(depth) + 1)]
        self.parent_slots = [torch.tensor([slot.get(parents[i], -1) for i in lv.tolist()]) for lv in self.levels]
        finger_hand = torch.arange(2).repeat_interleave(len(fingers) // 2)  # hands are ordered (left, right)
        local, base = rig.local[fingers], self.levels[0]
        base_parents = torch.stack([to_wrist[finger_hand[i]] @ frames[parents[i]] for i in base.tolist()])
        weights = poser.samples.dense_weights(len(kept)).to(torch.float64)  # (V = 2 * 99, K)
        sample_hand = torch.arange(2).repeat_interleave(weights.shape[0] // 2)
        # The non-finger joints' share of each sample's blended transform, in its wrist frame: (V, 3, 4).
        constant = [k for k in range(len(kept)) if k not in slot]
        skin = to_wrist[:, None] @ (frames[constant] @ rig.bind_inverse[constant])  # (2, Kc, 4, 4)
        const_blend = torch.einsum("vk,vkij->vij", weights[:, constant], skin[sample_hand])[:, :3]
        rest = poser.samples.rest.to(torch.float64)
        rest_h = torch.cat([rest, torch.ones_like(rest[:, :1])], dim=1)  # (V, 4) homogeneous
        buffers = {
            "local": local,  # (30, 4, 4): L_c
            "base_rotations": base_parents[:, :3, :3],  # constant parents of the base finger joints (wrist frame)
            "base_positions": base_parents[:, :3, 3] + (base_parents[:, :3, :3] @ local[base, :3, 3:])[..., 0],
            "bind_inverse": rig.bind_inverse[fingers],  # (30, 4, 4)
            "finger_weights": weights[:, fingers],  # (V, 30)
            "const_points": torch.einsum("vij,vj->vi", const_blend, rest_h),  # (V, 3)
            "const_linear": const_blend[..., :3],  # (V, 3, 3), for pose-corrective offsets
            "rest_h": rest_h,
        }
        for name, value in buffers.items():
            self.register_buffer(name, value.to(dtype), persistent=False)
        posedirs = poser.samples.posedirs  # (V, 3, P) pose correctives, SMPL-X only
        self.register_buffer("posedirs", None if posedirs is None else posedirs.to(dtype), persistent=False)
        self.n_samples = weights.shape[0] // 2

    def forward(self, fingers: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        batch, dtype = fingers.shape[0], self.local.dtype
        rot = fingers.reshape(batch, -1, 3, 3).to(dtype)  # (B, 30, 3, 3)
        composed = torch.einsum("jik,bjkl->bjil", self.local[:, :3, :3], rot)  # L_c D_c
        offset = self.local[:, :3, 3]
        world_rot = torch.empty_like(composed)  # frames in the wrist frames, "world" of the canonical hand
        world_pos = torch.empty(batch, rot.shape[1], 3, dtype=dtype, device=rot.device)
        base = self.levels[0]
        world_rot[:, base] = torch.einsum("jik,bjkl->bjil", self.base_rotations, composed[:, base])
        world_pos[:, base] = self.base_positions  # constant: the base joints' parents do not move
        for level, parent in zip(self.levels[1:], self.parent_slots[1:], strict=True):
            parent_rot = world_rot[:, parent]
            world_rot[:, level] = parent_rot @ composed[:, level]
            world_pos[:, level] = world_pos[:, parent] + torch.einsum("bjik,jk->bji", parent_rot, offset[level])
        skin_rot = torch.einsum("bjik,jkl->bjil", world_rot, self.bind_inverse[:, :3, :3])
        skin_pos = torch.einsum("bjik,jk->bji", world_rot, self.bind_inverse[:, :3, 3]) + world_pos
        skin = torch.cat([skin_rot, skin_pos[..., None]], dim=-1)  # (B, 30, 3, 4)
        # the finger joints' share: one GEMM over the batch, (V, 30) @ (30, B * 12), vertex-major (V, B, 3, 4)
        flat = skin.permute(1, 0, 2, 3).reshape(rot.shape[1], batch * 12)
        blended = (self.finger_weights @ flat).reshape(-1, batch, 3, 4)
        samples = torch.einsum("vbij,vj->vbi", blended, self.rest_h) + self.const_points[:, None]
        if self.posedirs is not None:  # pose correctives (SMPL-X) of the canonical full-body pose, built on CPU
            identity = self.body.identity_rotations(batch).to(dtype)
            full = self.body.set_fingers(identity, rot.reshape(fingers.shape).cpu())
            feature = self.body.pose_feature(full).to(device=rot.device, dtype=dtype)
            offsets = torch.einsum("vip,bp->vbi", self.posedirs, feature)  # (V, B, 3)
            samples = samples + torch.einsum("vbij,vbj->vbi", blended[..., :3], offsets)
            samples = samples + torch.einsum("vij,vbj->vbi", self.const_linear, offsets)
        samples = samples.transpose(0, 1).reshape(batch, 2, self.n_samples, 3)
        finger_pos = world_pos.reshape(batch, 2, -1, 3)
        joints = torch.cat([finger_pos.new_zeros(batch, 2, 1, 3), finger_pos], dim=2)  # the wrist is the origin
        return samples, joints
