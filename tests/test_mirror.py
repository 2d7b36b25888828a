"""The mirror image: a mirrored pose's mesh is the reflected mesh, and the mirrored features are those computed
on the mirror-image scene (body, hands and an asymmetric object reflected)."""

import dataclasses

import numpy as np
import pytest
import torch
import trimesh

from grip.body.mirror import REFLECTION, MirrorError, body_mirror
from grip.data.mirror import mirror_mesh_arrays, mirror_sequence
from grip.demo import BOX_HALF, make_demo_sequence
from grip.geometry.distance import MeshDistance
from grip.geometry.rotations import matrix_to_6d, sixd_to_matrix
from grip.sensors import SensorConfig
from grip.sensors.features import sequence_features
from grip.sensors.mirror import mirror_features, mirror_hands6d
from tests.conftest import random_rotations

S = torch.as_tensor(REFLECTION)


def test_a_mirrored_pose_poses_the_reflected_hands(anny):
    mirror = body_mirror(anny)
    rot = random_rotations(anny, 4, scale=0.4, seed=3)
    translation = torch.tensor([[0.1, -0.2, 0.3]], dtype=torch.float64).expand(4, 3)
    shape = torch.full((anny.shape_dim,), 0.3, dtype=torch.float64)
    poser = anny.hand_poser(shape)
    mirrored_rot, mirrored_t = mirror.rotations(rot), mirror.translation(translation)
    surfaces = poser.surfaces(rot, translation)
    mirrored = poser.surfaces(mirrored_rot, mirrored_t)
    for h in range(2):  # the left hand of the mirror pose is the right hand reflected, vertex for vertex
        assert (mirrored[1 - h] - surfaces[h] @ S).norm(dim=-1).max() < 1e-6
    pose, pose_m = poser.pose(rot, translation), poser.pose(mirrored_rot, mirrored_t)
    assert (pose_m.samples.flip(1) - pose.samples @ S).norm(dim=-1).max() < 1e-6
    assert torch.allclose(mirror.rotations(mirrored_rot), rot, atol=1e-12)  # an involution
    assert torch.allclose(mirror.translation(mirrored_t), translation, atol=1e-12)


def test_mirroring_the_whole_body_reflects_its_mesh(anny):
    mirror = body_mirror(anny)
    rot = random_rotations(anny, 2, scale=0.3, seed=5)
    translation = torch.zeros(2, 3, dtype=torch.float64)
    shape = anny.default_shape()
    a = anny.forward(shape, rot, translation).vertices
    b = anny.forward(shape, mirror.rotations(rot), mirror.translation(translation)).vertices
    error = (b[:, mirror.vertex_partner] - a @ S).norm(dim=-1)
    # Anny's rest mesh is symmetric to 0.41 mm at the default shape; its neck's rest joints to 1.25 mm, so the
    # head (a third of the vertices) follows less exactly
    assert torch.quantile(error.flatten(), 0.6) < 1e-3


def test_a_body_that_is_not_symmetric_is_refused(anny):
    lopsided = _Lopsided(anny)
    with pytest.raises(MirrorError, match="not symmetric"):
        body_mirror(lopsided)


def test_mirrored_features_are_the_features_of_the_mirrored_scene(anny):
    seq, _, _ = make_demo_sequence(anny, n_frames=20)
    rng = np.random.default_rng(0)
    points = rng.uniform(-1, 1, (40, 3)) * BOX_HALF * np.array([1.6, 1.0, 1.3]) + [0.01, -0.004, 0.002]
    mesh = trimesh.convex.convex_hull(points)  # an asymmetric object, at the demo box's place
    config = SensorConfig(hand_input="sequence")
    features = sequence_features(anny, seq, MeshDistance.build(mesh.vertices, mesh.faces), config)
    reflected = trimesh.Trimesh(*mirror_mesh_arrays(mesh.vertices, mesh.faces))
    assert reflected.is_volume and reflected.volume == pytest.approx(mesh.volume)  # outward normals kept
    mirrored_seq = mirror_sequence(seq, anny)
    truth = sequence_features(anny, mirrored_seq, MeshDistance.build(reflected.vertices, reflected.faces), config)
    mapped = mirror_features(features, anny)
    assert set(mapped) == set(truth)
    for name in ("proximity", "proximity_sd", "proximity_gt_sd", "ambient", "ambient_sd", "future", "object_velocity"):
        assert np.abs(mapped[name] - truth[name]).max() < 1e-5, name
    assert (mapped["voxel"] != truth["voxel"]).mean() < 1e-3
    for name in ("body_rot6d", "hands_gt_rot6d"):
        a, b = sixd_to_matrix(torch.as_tensor(mapped[name])), sixd_to_matrix(torch.as_tensor(truth[name]))
        assert (a - b).abs().max() < 1e-5, name
    assert (features["proximity"][:, 1] > 0.5).any()  # the right hand touches: the test sees contact
    assert np.array_equal(mirror_features(mapped, anny)["ambient"], features["ambient"])


def test_raw_network_6d_mirrors_as_its_rotation_does(anny):
    mirror = body_mirror(anny)
    raw = torch.randn(7, 2, 15, 6, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    mapped = mirror_hands6d(raw, anny)
    k = torch.as_tensor(mirror.finger_reflection(anny))
    rotations = sixd_to_matrix(raw)
    truth = k.transpose(-1, -2) @ rotations @ k
    assert torch.allclose(sixd_to_matrix(mapped), truth.flip(1), atol=1e-10)
    assert torch.allclose(mirror_hands6d(mapped, anny), raw, atol=1e-12)  # raw values, exactly back
    assert torch.allclose(matrix_to_6d(sixd_to_matrix(mapped)), matrix_to_6d(truth.flip(1)), atol=1e-10)


def test_an_unknown_feature_is_named(anny):
    with pytest.raises(ValueError, match="'pressure'"):
        mirror_features({"pressure": np.zeros((3, 2, 4))}, anny)


def test_a_sequence_mirrored_twice_is_itself(anny):
    seq, _, _ = make_demo_sequence(anny, n_frames=12)
    once = mirror_sequence(seq, anny, "mirrored.ply")
    twice = mirror_sequence(once, anny)
    assert once.object_mesh == "mirrored.ply" and once.provenance["mirrored"] == "true"
    assert np.array_equal(once.contact, seq.contact[:, ::-1])
    assert not np.allclose(once.pose, seq.pose, atol=1e-3)
    for name in ("root_orient", "pose", "root_transl", "object_rotation", "object_transl", "hands_gt"):
        assert np.allclose(getattr(twice, name), getattr(seq, name), atol=1e-6), name


# -- helpers ---------------------------------------------------------------------------------------


class _Lopsided:
    """Anny with its rest mesh moved 5 mm to the left: not symmetric about x = 0."""

    def __init__(self, body) -> None:
        self._body = body

    def __getattr__(self, name):
        return getattr(self._body, name)

    def forward(self, shape, rotations, translation):
        out = self._body.forward(shape, rotations, translation)
        return dataclasses.replace(
            out, vertices=out.vertices + torch.tensor([0.005, 0.0, 0.0], dtype=out.vertices.dtype)
        )
