"""Batched forward kinematics and linear blend skinning on subsets of a rig.

Both body backends reduce to the same two operations:

* FK on a tree whose joint ``c`` with parent ``p`` is posed as
  ``W_c = W_p @ L_c @ [D_c | 0]``: ``L_c`` (a constant rigid transform per shape)
  places the joint in its parent's frame, ``D_c`` is the joint's rotation
  parameter. The root is ``W_0 = [D_0 | t]`` composed with ``L_0``.
* LBS of selected vertices: ``v' = sum_k w_k T_{i_k} v`` with skinning transforms
  ``T_c = W_c @ B_c^-1`` (``B_c``: the joint's bind pose).

Working on a subset (the bones above and in the hands, a few hundred vertices) is
what makes the sensor fast path cheap compared with skinning a whole body.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch


def depth_levels(parents: list[int]) -> list[torch.Tensor]:
    """Joint indices grouped by depth: level 0 is the root, level k its depth-k descendants."""
    if parents[0] >= 0 or any(p < 0 or p >= i for i, p in enumerate(parents) if i > 0):
        raise ValueError("joints must be topologically ordered with a single root at index 0")
    depth = [0] * len(parents)
    for i in range(1, len(parents)):
        depth[i] = depth[parents[i]] + 1
    return [
        torch.tensor([i for i, d in enumerate(depth) if d == level], dtype=torch.long)
        for level in range(max(depth) + 1)
    ]


def ancestors_closure(parents: list[int], joints: list[int]) -> list[int]:
    """Sorted joint indices of ``joints`` and all their ancestors (root included)."""
    keep: set[int] = set()
    for j in joints:
        while j >= 0 and j not in keep:
            keep.add(j)
            j = parents[j]
    return sorted(keep)


@dataclass
class Rig:
    """A posable tree for one body shape.

    Attributes:
        parents: parent index per joint, ``-1`` for the root; topologically ordered.
        local: (J, 4, 4) ``L_c``: the joint frame in its parent's frame at zero rotation.
        bind_inverse: (J, 4, 4) ``B_c^-1``: inverse bind pose, for skinning.
    """

    parents: list[int]
    local: torch.Tensor
    bind_inverse: torch.Tensor

    def __post_init__(self) -> None:
        self.levels = depth_levels(self.parents)
        self._parent_index = torch.tensor([max(p, 0) for p in self.parents], dtype=torch.long)

    @property
    def n_joints(self) -> int:
        return len(self.parents)

    def subset(self, joints: list[int]) -> tuple[Rig, list[int]]:
        """The rig restricted to ``joints`` and their ancestors; also the kept indices."""
        keep = ancestors_closure(self.parents, joints)
        position = {j: k for k, j in enumerate(keep)}
        parents = [-1 if self.parents[j] < 0 else position[self.parents[j]] for j in keep]
        index = torch.tensor(keep, dtype=torch.long)
        return Rig(parents, self.local[index], self.bind_inverse[index]), keep

    def forward(self, rotations: torch.Tensor, translation: torch.Tensor) -> torch.Tensor:
        """World joint frames.

        Args:
            rotations: (B, J, 3, 3) per-joint rotation parameters ``D_c`` (root at 0).
            translation: (B, 3) root translation ``t``.
        Returns:
            (B, J, 4, 4) world frames ``W_c``.
        """
        batch = rotations.shape[0]
        local_rot = self.local[:, :3, :3].to(rotations.dtype)
        local_off = self.local[:, :3, 3].to(rotations.dtype)
        # A_c D_c for every joint at once; the chain then needs one product per level.
        composed = local_rot @ rotations  # (B, J, 3, 3)
        world_rot = torch.empty_like(composed)
        world_pos = torch.empty(batch, self.n_joints, 3, dtype=rotations.dtype, device=rotations.device)
        root = self.levels[0]
        world_rot[:, root] = composed[:, root]
        world_pos[:, root] = local_off[root] + translation[:, None, :]
        for level in self.levels[1:]:
            parent = self._parent_index[level]
            parent_rot = world_rot[:, parent]
            world_rot[:, level] = parent_rot @ composed[:, level]
            world_pos[:, level] = world_pos[:, parent] + (parent_rot @ local_off[level, :, None])[..., 0]
        frames = torch.zeros(batch, self.n_joints, 4, 4, dtype=rotations.dtype, device=rotations.device)
        frames[..., :3, :3] = world_rot
        frames[..., :3, 3] = world_pos
        frames[..., 3, 3] = 1.0
        return frames

    def skinning_transforms(self, frames: torch.Tensor) -> torch.Tensor:
        """(B, J, 4, 4) world frames -> (B, J, 3, 4) skinning transforms ``W_c B_c^-1``."""
        return (frames @ self.bind_inverse.to(frames.dtype))[..., :3, :]


@dataclass
class SkinnedPoints:
    """Rest positions and sparse skinning weights of a vertex subset.

    Attributes:
        rest: (V, 3) rest-pose positions (for one shape).
        joint_index: (V, K) joint indices into the rig the transforms come from.
        weight: (V, K) weights summing to 1 per vertex.
        posedirs: optional (V, 3, P) pose-corrective blend shapes (SMPL family),
            applied to the rest positions as ``posedirs @ feature`` before skinning.
    """

    rest: torch.Tensor
    joint_index: torch.Tensor
    weight: torch.Tensor
    posedirs: torch.Tensor | None = None
    _dense: torch.Tensor | None = field(default=None, repr=False)

    @staticmethod
    def from_dense(rest: torch.Tensor, weights: torch.Tensor, tol: float = 0.0) -> SkinnedPoints:
        """Pack (V, J) dense weights into the fewest columns that keep every non-zero weight."""
        k = max(1, int((weights > tol).sum(-1).max()))
        weight, joint_index = torch.topk(weights, k, dim=-1)
        weight = weight / weight.sum(-1, keepdim=True)
        return SkinnedPoints(rest, joint_index, weight)

    def remap(self, mapping: dict[int, int]) -> SkinnedPoints:
        """Re-index joints (e.g. after ``Rig.subset``); every used joint must be in ``mapping``."""
        lut = torch.full((int(self.joint_index.max()) + 1,), -1, dtype=torch.long)
        for old, new in mapping.items():
            if old < lut.numel():
                lut[old] = new
        index = lut[self.joint_index]
        used = self.weight > 0
        if bool((index[used] < 0).any()):
            raise ValueError("a skinned vertex depends on a joint outside the mapping")
        return SkinnedPoints(self.rest, index.clamp(min=0), self.weight, self.posedirs)

    def dense_weights(self, n_joints: int) -> torch.Tensor:
        """(V, n_joints) weight matrix (zeros where a vertex does not follow a joint)."""
        dense = torch.zeros(self.weight.shape[0], n_joints, dtype=self.weight.dtype)
        return dense.scatter_add_(1, self.joint_index, self.weight)

    def pose(self, transforms: torch.Tensor, pose_feature: torch.Tensor | None = None) -> torch.Tensor:
        """(B, J, 3, 4) skinning transforms [, (B, P) pose feature] -> (B, V, 3) posed positions.

        The blend is one matrix product of the (V, J) weights with the flattened
        transforms, which beats gathering (B, V, K, 3, 4) per-vertex transforms.
        """
        batch, n_joints = transforms.shape[:2]
        if self._dense is None or self._dense.shape[1] != n_joints:
            self._dense = self.dense_weights(n_joints)
        weights = self._dense.to(transforms.dtype)
        blended = (weights @ transforms.reshape(batch, n_joints, 12)).reshape(batch, -1, 3, 4)
        rest = self.rest.to(transforms.dtype)[None]
        if self.posedirs is not None and pose_feature is not None:
            rest = rest + (self.posedirs.to(transforms.dtype) @ pose_feature[:, None, :, None])[..., 0]
        return (blended[..., :3] @ rest[..., None])[..., 0] + blended[..., 3]
