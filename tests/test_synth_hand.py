"""The grasp optimiser's hand and distance: the fast finger chain against the full body model, its gradients,
and the grid distance that reads one grid per point against reading both."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh
from torch.nn import functional

from grip.body.base import HANDS
from grip.geometry.distance import MeshDistance
from grip.geometry.grid_sdf import GridSDF
from grip.synth.hand import FingerChain, GraspHand


def _angles(batch: int, seed: int) -> torch.Tensor:
    """(B, 15, 3) finger angles across the hand's range: flexion -0.2..1.2 rad, small spread and twist."""
    g = torch.Generator().manual_seed(seed)
    angles = (torch.rand(batch, 15, 3, generator=g) - 0.5) * 0.4
    angles[..., 0] = torch.rand(batch, 15, generator=g) * 1.4 - 0.2
    return angles


@pytest.mark.parametrize("side", HANDS)
def test_the_hand_surface_is_the_full_body_models_hand_in_the_wrist_frame(body, side):
    """The optimiser's surface (fast chain for Anny, the rig for SMPL-X) against the body model's own
    full-body forward: the same vertices, in the wrist frame, to a micrometre."""
    shape = body.default_shape()
    hand = GraspHand(body, shape, side)
    angles = _angles(4, seed=1)
    both = torch.zeros(4, 2, 15, 3, dtype=body.dtype)
    both[:, HANDS.index(side)] = angles.to(body.dtype)
    rotations = body.set_fingers(body.identity_rotations(4), body.fingers_from_angles(both))
    world = body.forward(shape, rotations, torch.zeros(4, 3, dtype=body.dtype)).vertices
    wrist = hand.poser.pose(rotations, torch.zeros(4, 3, dtype=body.dtype)).wrist_frames[:, HANDS.index(side)]
    ids = torch.as_tensor(np.asarray(hand.spec.surface_vertices), dtype=torch.long)
    expected = ((world[:, ids] - wrist[:, None, :3, 3]) @ wrist[:, :3, :3]).float()  # W^T (x - t)
    got = hand.surface(angles)
    assert got.shape == (4, len(ids) + 1, 3)
    assert (got[:, :-1] - expected).abs().max() < 1e-6
    cap = expected[:, torch.as_tensor(np.asarray(hand.spec.cap_loop), dtype=torch.long)].mean(1)
    assert (got[:, -1] - cap).abs().max() < 1e-6
    assert (hand._chain is None) == (hand._skin.posedirs is not None)  # SMPL-X's blend shapes take the rig


def test_the_fast_chain_is_the_rig_and_its_gradient_is_exact(anny):
    hand = GraspHand(anny, anny.default_shape(), "right")
    angles = _angles(3, seed=2).requires_grad_(True)
    fast, rig = hand.surface(angles), hand._rig_surface(angles)
    assert (fast - rig).abs().max() < 1e-6
    grad_fast, grad_rig = (torch.autograd.grad(s.square().sum(), angles)[0] for s in (fast, rig))
    assert (grad_fast - grad_rig).abs().max() < 1e-4 * grad_rig.abs().max()  # float32 sums in another order
    position = {j: k for k, j in enumerate(hand._kept.tolist())}
    chain = FingerChain(
        hand._rig, [position[int(j)] for j in hand.spec.finger_joints], hand._skin, hand._wrist_inv, torch.float64
    )
    rotations = anny.fingers_from_angles(torch.zeros(1, 2, 15, 3, dtype=torch.float64) + 0.3)[:, 1].clone()
    picked = torch.tensor([0, 500, 1200])  # a palm, a finger and a thumb vertex

    def points(r: torch.Tensor) -> torch.Tensor:
        return chain.vertices(r)[:, picked]

    assert torch.autograd.gradcheck(points, (rotations.requires_grad_(True),), eps=1e-6, atol=1e-7)


def test_a_rig_whose_fingers_are_not_chains_is_refused(anny):
    hand = GraspHand(anny, anny.default_shape(), "left")
    position = {j: k for k, j in enumerate(hand._kept.tolist())}
    fingers = [position[int(j)] for j in hand.spec.finger_joints]
    fingers[1], fingers[2] = fingers[2], fingers[1]
    with pytest.raises(ValueError, match="is not the child of"):
        FingerChain(hand._rig, fingers, hand._skin, hand._wrist_inv, torch.float32)


def _both_grids(sdf: GridSDF, points: torch.Tensor) -> torch.Tensor:
    """The reference: read both grids at every point and keep the fine one inside it."""
    out = []
    for volume, origin, extent in sdf.grids:
        unit = (points - origin) / extent * 2 - 1
        values = functional.grid_sample(
            volume, unit.flip(-1).reshape(1, -1, 1, 1, 3), mode="bilinear", padding_mode="border", align_corners=True
        )
        out.append((values.reshape(-1), (unit.abs() <= 1).all(-1)))
    (fine, inside), (coarse, _) = out
    return torch.where(inside, fine, coarse)


def test_the_grid_distance_reads_one_grid_per_point_as_reading_both_would():
    box = trimesh.creation.box(extents=(0.06, 0.04, 0.1))
    sdf = GridSDF(MeshDistance.build(box.vertices, box.faces))
    g = torch.Generator().manual_seed(3)
    near = (torch.rand(3000, 3, generator=g) - 0.5) * 0.14  # inside the fine grid and out of it
    far = (torch.rand(200, 3, generator=g) - 0.5) * 2.0  # beyond the coarse grid too (its border)
    points = torch.cat([near, far])[torch.randperm(3200, generator=g)].requires_grad_(True)
    got, expected = sdf(points), _both_grids(sdf, points)
    fine = ((points - sdf.grids[0][1]) / sdf.grids[0][2] * 2 - 1).abs().le(1).all(-1)
    assert 0 < int(fine.sum()) < len(points)  # both grids are read
    assert torch.equal(got, expected)
    grad_got, grad_expected = (torch.autograd.grad(v.sum(), points)[0] for v in (got, expected))
    assert torch.equal(grad_got, grad_expected)
    inside_only = near[near.abs().max(-1).values < 0.01]
    assert torch.equal(sdf(inside_only), _both_grids(sdf, inside_only))
    assert sdf(points.reshape(32, 100, 3)).shape == (32, 100)
    assert torch.equal(sdf(far), _both_grids(sdf, far))  # no point in the fine grid
