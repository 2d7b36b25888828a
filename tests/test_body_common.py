"""FK truths that hold for every backend (Anny, and the SMPL-X code path on its format fixture)."""

import numpy as np
import pytest
import torch
import trimesh

from grip.body import HANDS
from tests.conftest import random_rotations


def _zero(batch):
    return torch.zeros(batch, 3, dtype=torch.float64)


def test_fast_path_matches_the_models_own_full_forward(body):
    rot = random_rotations(body, 4, seed=1)
    transl = torch.randn(4, 3, dtype=torch.float64)
    shape = body.default_shape() + 0.1 * torch.randn(
        body.shape_dim, dtype=torch.float64, generator=torch.Generator().manual_seed(3)
    )
    full = body.forward(shape, rot, transl)
    poser = body.hand_poser(shape)
    pose = poser.pose(rot, transl)
    tol = 1e-9 if body.name == "anny" else 1e-6  # smplx's own Rodrigues adds 1e-8 to angles
    samples = np.stack([h.sample_vertices for h in body.hands])
    assert torch.allclose(pose.samples, full.vertices[:, samples], atol=tol)
    joints = np.stack([[h.wrist, *h.finger_joints] for h in body.hands])
    assert torch.allclose(pose.joints, full.joints[:, joints], atol=tol)
    for hand, verts in zip(body.hands, poser.surfaces(rot, transl), strict=True):
        assert torch.allclose(verts[:, :-1], full.vertices[:, hand.surface_vertices], atol=tol)


def test_bone_lengths_are_preserved_under_random_poses(body):
    shape = body.default_shape()
    rest = body.forward(shape, body.identity_rotations(1), _zero(1)).joints[0]
    posed = body.forward(
        shape, random_rotations(body, 3, scale=0.8, seed=2), torch.randn(3, 3, dtype=torch.float64)
    ).joints
    parents = torch.tensor([max(p, 0) for p in body.parents])
    rest_len = (rest - rest[parents]).norm(dim=-1)
    posed_len = (posed - posed[:, parents]).norm(dim=-1)
    assert torch.allclose(posed_len, rest_len.expand_as(posed_len), atol=1e-6)


def test_hand_points_move_rigidly_with_the_wrist_when_fingers_are_fixed(body):
    rot = random_rotations(body, 2, scale=0.6, seed=4)
    for hand in body.hands:  # everything below the wrist (fingers, metacarpals) is the same in both frames
        below = body._descendants(hand.wrist)[1:]
        rot[1, below] = rot[0, below]
    pose = body.hand_poser().pose(rot, torch.randn(2, 3, dtype=torch.float64))
    for h in range(2):
        frame_inv = torch.linalg.inv(pose.wrist_frames[:, h])
        pts = torch.cat([pose.joints[:, h], pose.samples[:, h]], dim=1)
        local = (frame_inv[:, None, :3, :3] @ pts[..., None])[..., 0] + frame_inv[:, None, :3, 3]
        hand = body.hands[h]
        # samples skinned only by the hand's own bones must not move in the wrist frame
        weights = body.skinned_points(body.default_shape(), hand.sample_vertices)
        wrist_and_below = set(body._descendants(hand.wrist))
        pure = torch.tensor(
            [
                all(int(j) in wrist_and_below for j, w in zip(ji, wi, strict=True) if w > 0)
                for ji, wi in zip(weights.joint_index, weights.weight, strict=True)
            ]
        )
        keep = torch.cat([torch.ones(16, dtype=torch.bool), pure])
        assert int(pure.sum()) > 80
        assert torch.allclose(local[0, keep], local[1, keep], atol=1e-9)


def test_flexion_curls_fingers_towards_the_palm_on_both_hands(body):
    from grip.body.hands import palm_frame

    poser = body.hand_poser()
    angles = torch.zeros(2, 2, 15, 3, dtype=torch.float64)
    angles[1, :, :, 0] = 0.4
    rot = body.set_fingers(body.identity_rotations(2), body.fingers_from_angles(angles))
    pose = poser.pose(rot, _zero(2))
    for h, side in enumerate(HANDS):
        j = pose.joints[0, h].numpy()
        _, _, volar = palm_frame(j, side, 0, 7, 4, 13)
        moved = (pose.joints[1, h, 3::3] - pose.joints[0, h, 3::3]).numpy()  # distal joints move
        tips_moved = moved[1:] @ volar
        assert (tips_moved > 0.003).all(), tips_moved


def test_left_and_right_hands_are_mirror_images(body):
    """Same anatomical finger angles on both hands: the left hand is the right one mirrored in x=0."""
    gen = torch.Generator().manual_seed(5)
    angles = body.clamp_finger_angles(
        0.6 * torch.rand(1, 1, 15, 3, generator=gen, dtype=torch.float64).expand(1, 2, 15, 3)
    )
    rot = body.set_fingers(body.identity_rotations(1), body.fingers_from_angles(angles))
    poser = body.hand_poser()
    joints = poser.pose(rot, _zero(1)).joints[0].numpy()
    flip = np.array([-1.0, 1.0, 1.0])
    assert np.abs(joints[0] - joints[1] * flip).max() < 1e-3
    if body.pose_feature(rot) is None:  # the fixture's random pose correctives are not symmetric
        surfaces = poser.surfaces(rot, _zero(1))
        left, right = surfaces[0][0].numpy(), surfaces[1][0].numpy() * flip
        dist = np.linalg.norm(left[:, None] - right[None], axis=-1).min(1)
        assert dist.max() < 2e-3, dist.max()


@pytest.mark.parametrize("curl", [0.0, 0.8])
def test_closed_hand_surfaces_are_watertight_with_plausible_volume(body, curl, record_property):
    angles = torch.zeros(1, 2, 15, 3, dtype=torch.float64)
    angles[..., 0] = curl
    rot = body.set_fingers(body.identity_rotations(1), body.fingers_from_angles(angles))
    for hand, verts in zip(body.hands, body.hand_poser().surfaces(rot, _zero(1)), strict=True):
        mesh = trimesh.Trimesh(verts[0].numpy(), hand.surface_faces, process=False)
        assert mesh.is_watertight and mesh.is_winding_consistent
        volume_cm3 = mesh.volume * 1e6
        record_property(f"{body.name}_{hand.side}_curl{curl}_volume_cm3", round(volume_cm3, 1))
        assert 150 < volume_cm3 < 450, volume_cm3  # an adult hand is about 250-450 cm^3


def test_sampler_covers_palm_and_all_five_fingers(body):
    import numpy as np

    weights = body._dense_weights.numpy() if body.name == "anny" else body.weights.numpy()
    dominant = weights.argmax(1)
    for hand in body.hands:
        owner = dominant[hand.sample_vertices]
        assert len(set(hand.sample_vertices.tolist())) == 99
        for f in range(5):
            on_finger = np.isin(owner, hand.finger_joints[3 * f : 3 * f + 3]).sum()
            assert on_finger >= 5, (hand.side, f, on_finger)
            assert np.isin(owner, hand.finger_joints[3 * f + 2]).sum() >= 1  # the pad's segment
        palm = (~np.isin(owner, hand.finger_joints)).sum()
        assert palm >= 15


def test_finger_limits_and_clamp(body):
    limits = body.finger_limits
    assert limits.shape == (2, 15, 3, 2) and bool((limits[..., 0] < limits[..., 1]).all())
    wild = 5 * torch.randn(7, 2, 15, 3, dtype=torch.float64)
    clamped = body.clamp_finger_angles(wild)
    assert bool(
        (clamped >= limits[..., 0].to(clamped.dtype)).all() and (clamped <= limits[..., 1].to(clamped.dtype)).all()
    )
    inside = 0.5 * (limits[..., 0] + limits[..., 1]).to(torch.float64)
    assert torch.equal(body.clamp_finger_angles(inside), inside)
    assert torch.allclose(
        body.fingers_from_angles(torch.zeros(2, 15, 3, dtype=torch.float64)), body.flat_hand().to(torch.float64)
    )


def test_mean_hand_is_a_relaxed_pose_distinct_from_flat(body):
    mean, flat = body.mean_hand(), body.flat_hand()
    assert mean.shape == flat.shape == (2, 15, 3, 3)
    from grip.geometry.rotations import geodesic_angle

    angle = geodesic_angle(mean.double(), flat.double())
    assert 0.01 < float(angle.mean()) < 0.6


def test_arm_chains_run_from_shoulder_to_the_hands_wrist(body):
    for hand in body.hands:
        arm = body.arm_joints(hand.side)
        assert arm.chain[0] == arm.shoulder and arm.chain[-1] == arm.wrist == hand.wrist
        assert arm.elbow in arm.chain and set(arm.denoise) <= set(arm.chain)
        for child, parent in zip(arm.chain[1:], arm.chain[:-1], strict=True):
            assert body.parents[child] == parent  # a connected chain, trunk outwards


def test_body_joints_leave_out_root_and_hands(body):
    joints = set(body.body_joints().tolist())
    fingers = set(body.finger_joint_index().reshape(-1).tolist())
    assert 0 not in joints and not joints & fingers
    for hand in body.hands:
        assert set(body.arm_joints(hand.side).chain) <= joints
