"""Arm inverse kinematics on the body model's own rig: wrist frames -> joint rotations.

Variables per key frame: both arms' chains (``BodyModel.arm_joints``) and a small
lean of two spine joints. On Anny the elbow is a hinge (flexion about the bone's x,
kept >= 0) and the twist bones turn about the bone (y); other joints (shoulder,
wrist, and all joints of models without a table entry here) have three degrees of
freedom with limits as soft penalties. The loss is the wrist's position error
(per cm) and rotation error for every targeted hand, plus a pull towards the warm
start (keys are solved in order, each from the one before: that keeps the motion
continuous and natural). Solved with L-BFGS, batched over keys.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import roma
import torch

from grip.body.base import HANDS, BodyModel

# Anny: joint-name prefix -> (free rotation-vector components mask, name of a hinge axis or None)
ANNY_DOF = {
    "upperarm01": (1.0, 1.0, 1.0),
    "upperarm02": (0.0, 1.0, 0.0),
    "lowerarm01": (1.0, 0.0, 0.0),
    "lowerarm02": (0.0, 1.0, 0.0),
    "wrist": (1.0, 1.0, 1.0),
    "spine02": (1.0, 0.0, 1.0),
    "spine03": (1.0, 0.0, 1.0),
}
WRIST_LIMIT = 1.1  # rad, any axis
SPINE_LIMIT = 0.35


@dataclass
class IKResult:
    """rotations (K, J, 3, 3); position error (K, 2) m and rotation error (K, 2) rad (NaN if untargeted)."""

    rotations: torch.Tensor
    position_error: np.ndarray
    rotation_error: np.ndarray


class ArmIK:
    """IK for one body shape; keys are batched."""

    def __init__(self, body: BodyModel, shape: torch.Tensor) -> None:
        self.body = body
        rig = body.rig(torch.as_tensor(shape, dtype=body.dtype))
        arms = [body.arm_joints(side) for side in HANDS]
        self.wrists = [a.wrist for a in arms]
        self.rig, self.kept = rig.subset(self.wrists)
        self._kept = torch.tensor(self.kept)
        self._wrist_pos = torch.tensor([self.kept.index(w) for w in self.wrists])
        spine = [j for j, n in enumerate(body.joint_names) if n in ("spine02", "spine03")]
        self.variables = [j for a in arms for j in a.chain] + spine
        self.elbows = [a.elbow for a in arms]
        self.mask = torch.tensor([self._dof(j) for j in self.variables], dtype=torch.float64)  # (N, 3)

    def _dof(self, joint: int) -> tuple[float, float, float]:
        if self.body.name != "anny":
            return (1.0, 1.0, 1.0)
        name = self.body.joint_names[joint].split(".")[0]
        return ANNY_DOF.get(name, (1.0, 1.0, 1.0))

    def wrist_frames(self, rotations: torch.Tensor, transl: torch.Tensor) -> torch.Tensor:
        """(K, J, 3, 3), (K, 3) -> (K, 2, 4, 4) world wrist frames."""
        frames = self.rig.forward(rotations[:, self._kept], transl)
        return frames[:, self._wrist_pos]

    def _assemble(self, base: torch.Tensor, params: torch.Tensor) -> torch.Tensor:
        rot = base.clone()
        rot[:, self.variables] = roma.rotvec_to_rotmat(params * self.mask)
        return rot

    def solve(
        self,
        targets: torch.Tensor,
        active: torch.Tensor,
        base: torch.Tensor,
        transl: torch.Tensor,
        iterations: int = 60,
        rotation_weight: float = 0.3,
        spine: bool = True,
    ) -> IKResult:
        """Wrist ``targets`` (K, 2, 4, 4) for hands ``active`` (K, 2) bool; ``base`` (K, J, 3, 3) warm start.

        Untargeted arms and everything outside the chains keep ``base``'s rotations; with ``spine``
        False the spine does too (one arm solved while the other must not move).
        """
        base = base.double()
        transl = transl.double()
        targets = targets.double()
        start = roma.rotmat_to_rotvec(base[:, self.variables]) * self.mask
        params = start.clone().requires_grad_(True)
        if not spine:
            free = torch.ones(len(self.variables), 1, dtype=torch.float64)
            free[-2:] = 0.0  # the spine columns (the last two variables)
            params.register_hook(lambda grad: grad * free)
        weight = active.double()
        elbow_cols = [self.variables.index(e) for e in self.elbows]
        wrist_cols = [self.variables.index(w) for w in self.wrists]
        spine_cols = list(range(len(self.variables) - 2, len(self.variables)))
        optimiser = torch.optim.LBFGS([params], lr=1.0, max_iter=iterations, line_search_fn="strong_wolfe")

        def closure() -> torch.Tensor:
            optimiser.zero_grad()
            frames = self.wrist_frames(self._assemble(base, params), transl)
            pos = (frames[..., :3, 3] - targets[..., :3, 3]).pow(2).sum(-1) * 1e4  # cm^2
            rot = (frames[..., :3, :3] - targets[..., :3, :3]).pow(2).sum((-1, -2))
            loss = ((pos + rotation_weight * 100 * rot) * weight).sum()
            loss = loss + 0.01 * (params - start).pow(2).sum()
            loss = loss + 100 * torch.relu(0.05 - params[:, elbow_cols, 0]).pow(2).sum()
            loss = loss + 100 * torch.relu(params[:, wrist_cols].abs() - WRIST_LIMIT).pow(2).sum()
            loss = loss + 100 * torch.relu(params[:, spine_cols].abs() - SPINE_LIMIT).pow(2).sum()
            loss = loss + 0.5 * params[:, spine_cols].pow(2).sum()
            loss.backward()
            return loss

        optimiser.step(closure)
        with torch.no_grad():
            rotations = self._assemble(base, params)
            frames = self.wrist_frames(rotations, transl)
            pos_err = (frames[..., :3, 3] - targets[..., :3, 3]).norm(dim=-1)
            rot_err = roma.rotmat_geodesic_distance(frames[..., :3, :3], targets[..., :3, :3])
        nan = torch.full_like(pos_err, float("nan"))
        return IKResult(
            rotations=rotations,
            position_error=torch.where(active, pos_err, nan).numpy(),
            rotation_error=torch.where(active, rot_err, nan).numpy(),
        )
