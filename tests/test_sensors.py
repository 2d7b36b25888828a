"""Sensors: the hemisphere, palm side, rigid invariance, future cues, and a geometric truth on the demo box."""

import dataclasses

import numpy as np
import pytest
import torch
import trimesh

from grip.demo import BOX_HALF, box_signed_distance, make_demo_sequence
from grip.geometry.distance import MeshDistance
from grip.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle
from grip.sensors import SensorConfig, compute_sensors, features, hemisphere_points
from grip.sensors.features import SensorRig, future_cues, sensor_rig


@pytest.fixture(scope="module")
def box_distance():
    mesh = trimesh.creation.box(extents=2 * BOX_HALF)
    return MeshDistance.build(mesh.vertices, mesh.faces)


@pytest.fixture(scope="module")
def demo(anny):
    seq, _, _ = make_demo_sequence(anny, n_frames=45)
    return seq


def test_hemisphere_points_are_uniform_in_the_half_ball():
    p = hemisphere_points(20000, 0.2, seed=0)
    r = np.linalg.norm(p, axis=1)
    assert p.shape == (20000, 3) and (r <= 0.2 + 1e-12).all() and (p[:, 2] >= 0).all()
    assert abs((r < 0.1).mean() - 1 / 8) < 0.01  # volume fraction of the inner half ball
    assert abs((p[:, 0] > 0).mean() - 0.5) < 0.02
    assert np.array_equal(hemisphere_points(1024, 0.2, 3), hemisphere_points(1024, 0.2, 3))


def test_ambient_points_sit_on_the_palm_side_and_move_with_the_wrist(anny):
    from grip.body.hands import palm_frame
    from tests.conftest import random_rotations

    rig = SensorRig(anny, anny.default_shape(), SensorConfig())
    rot = random_rotations(anny, 3, scale=0.5, seed=11)
    for hand in anny.hands:  # a moving arm and wrist; the hand itself at its flat pose
        rot[:, anny._descendants(hand.wrist)[1:]] = torch.eye(3, dtype=torch.float64)
    ambient, _ = rig.hand_points(rot, torch.zeros(3, 3, dtype=torch.float64))
    pose = rig.poser.pose(rot, torch.zeros(3, 3, dtype=torch.float64))
    for b in range(3):
        for h, hand in enumerate(anny.hands):
            j = pose.joints[b, h].numpy()
            volar = palm_frame(j, hand.side, 0, 7, 4, 13)[2]
            rel = ambient[b, h].numpy() - pose.middle_base[b, h].numpy()
            assert (rel @ volar >= -1e-9).all()  # the palm side
            assert np.linalg.norm(rel, axis=1).max() <= 0.2 + 1e-9


def test_proximity_matches_the_analytic_box_distance(anny, demo, box_distance):
    config = SensorConfig(hand_input="sequence")
    features = compute_sensors(anny, demo, box_distance, config)
    rig = SensorRig(anny, torch.as_tensor(demo.shape), config)
    rot = demo.joint_rotations()
    ambient, samples = rig.hand_points(rot, torch.as_tensor(demo.root_transl))
    local = np.einsum("tji,thvj->thvi", demo.object_rotation, samples.numpy() - demo.object_transl[:, None, None])
    truth = box_signed_distance(local, BOX_HALF)
    near = truth < 0.02
    assert near.sum() > 500
    assert np.abs(features.proximity_sd - truth)[near].max() < 1e-4
    assert (np.abs(features.proximity_sd - truth) <= 0.05 * np.abs(truth) + 1e-4).all()
    assert np.abs(features.proximity - np.exp(-50 * np.maximum(truth, 0))).max() < 2e-3
    local_a = np.einsum("tji,thvj->thvi", demo.object_rotation, ambient.numpy() - demo.object_transl[:, None, None])
    truth_a = box_signed_distance(local_a, BOX_HALF)
    near = truth_a < 0.02
    assert np.abs(features.ambient_sd - truth_a)[near].max() < 1e-4
    assert np.array_equal(features.voxel, features.ambient_sd < 0.005)


def test_sensors_are_invariant_to_a_common_rigid_motion(anny, demo, box_distance):
    config = SensorConfig(hand_input="mean")
    base = compute_sensors(anny, demo, box_distance, config)
    R = axis_angle_to_matrix(torch.tensor([0.4, -0.9, 1.3], dtype=torch.float64)).numpy()
    t = np.array([1.5, -0.3, 0.2])
    root = axis_angle_to_matrix(torch.as_tensor(demo.root_orient)).numpy()
    moved = dataclasses.replace(
        demo,
        root_orient=matrix_to_axis_angle(torch.as_tensor(R @ root)).numpy(),
        root_transl=demo.root_transl @ R.T + t,  # Anny's root: V = R0 V0 + t0
        object_rotation=R @ demo.object_rotation,
        object_transl=demo.object_transl @ R.T + t,
    )
    after = compute_sensors(anny, moved, box_distance, config)
    for key, value in base.as_dict().items():
        if value.dtype == bool:
            near = np.abs(base.ambient_sd - 0.005) > 1e-5
            assert np.array_equal(value[near], after.as_dict()[key][near])
        else:
            assert np.allclose(value, after.as_dict()[key], atol=2e-5), key


def test_future_cues_match_a_plain_loop():
    rng = np.random.default_rng(0)
    mean = rng.uniform(0, 0.3, (17, 2))
    fps, n = 30.0, 10
    cues = future_cues(torch.tensor(mean), n, fps).numpy()
    T = len(mean)
    for t in range(T):
        for k in range(1, n + 1):
            a, b = min(t + k, T - 1), min(t + k - 1, T - 1)
            assert np.allclose(cues[t, :, k - 1, 0], mean[a])
            assert np.allclose(cues[t, :, k - 1, 1], (mean[a] - mean[b]) * fps)
    assert future_cues(torch.tensor(mean), 0, fps).shape == (17, 2, 0, 2)


def test_stage_two_uses_the_same_function_with_given_hands(anny, demo, box_distance):
    gt = axis_angle_to_matrix(torch.as_tensor(demo.hands_gt))
    given = compute_sensors(anny, demo, box_distance, SensorConfig(), fingers=gt)
    with_gt = dataclasses.replace(
        demo,
        pose=matrix_to_axis_angle(anny.set_fingers(demo.joint_rotations(), gt)).numpy()[:, 1:],
    )
    from_file = compute_sensors(anny, with_gt, box_distance, SensorConfig(hand_input="sequence"))
    assert np.allclose(given.proximity_sd, from_file.proximity_sd, atol=1e-6)
    flat = compute_sensors(anny, demo, box_distance, SensorConfig(hand_input="flat"))
    assert not np.allclose(given.proximity_sd, flat.proximity_sd, atol=1e-3)


def test_config_digest_and_validation():
    assert SensorConfig().digest() == SensorConfig(chunk_frames=7).digest()
    assert SensorConfig().digest() != SensorConfig(n_future=5).digest()
    with pytest.raises(ValueError, match="hand_input"):
        SensorConfig(hand_input="open")


def test_a_sensor_rig_is_built_once_per_body_shape_and_config(anny, demo, monkeypatch):
    monkeypatch.setattr(features, "_RIGS", features.ProcessCache(2))
    config, shape = SensorConfig(n_ambient=32), demo.shape
    rig = sensor_rig(anny, shape, config)
    assert sensor_rig(anny, shape.copy(), config) is rig and sensor_rig(anny, torch.as_tensor(shape), config) is rig
    fresh = SensorRig(anny, torch.as_tensor(shape, dtype=anny.dtype), config)
    rotations = demo.joint_rotations(anny.dtype)[:5]
    transl = torch.as_tensor(demo.root_transl[:5], dtype=anny.dtype)
    for cached, built in zip(rig.hand_points(rotations, transl), fresh.hand_points(rotations, transl), strict=True):
        assert torch.equal(cached, built)
    other = sensor_rig(anny, shape, SensorConfig(n_ambient=16))
    assert other is not rig and other.ambient_local.shape[1] == 16
    sensor_rig(anny, shape + 0.1, config)  # a third entry: the oldest (``rig``) goes
    assert sensor_rig(anny, shape, config) is not rig
