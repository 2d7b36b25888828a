"""Distance queries: analytic truths, the exact reference against trimesh, the fast grid against the reference."""

import numpy as np
import pytest
import torch
import trimesh

from grip.demo import box_signed_distance
from grip.geometry.distance import DistanceGridConfig, MeshDistance, exact_signed_distance

RNG = np.random.default_rng(0)


def _near_points(mesh: trimesh.Trimesh, count: int, band: float, seed: int = 1) -> np.ndarray:
    surface, face = trimesh.sample.sample_surface(mesh, count, seed=seed)
    offset = np.random.default_rng(seed).uniform(-band, band, (count, 1))
    return surface + mesh.face_normals[face] * offset


@pytest.fixture(scope="module")
def box():
    half = np.array([0.03, 0.04, 0.06])
    mesh = trimesh.creation.box(extents=2 * half)
    return half, mesh, MeshDistance.build(mesh.vertices, mesh.faces)


@pytest.fixture(scope="module")
def sphere():
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=0.05)
    return mesh, MeshDistance.build(mesh.vertices, mesh.faces, DistanceGridConfig(fine_spacing=0.002))


def test_box_matches_the_analytic_distance_everywhere(box):
    half, _, dist = box
    near = RNG.uniform(-0.09, 0.09, (5000, 3))
    near = near[box_signed_distance(near, half) < 0.02]  # within 2 cm of the surface, or inside
    fast_near = dist.signed_distance(torch.tensor(near, dtype=torch.float32)).double().numpy()
    assert np.abs(fast_near - box_signed_distance(near, half)).max() < 1e-5  # exact near the surface
    # inside the coarse grid: trilinear on exact nodes; beyond it: an upper bound within 5 %
    margin = dist.config.coarse_margin
    far = RNG.uniform(-0.6, 0.6, (5000, 3))
    fast_far = dist.signed_distance(torch.tensor(far, dtype=torch.float32)).double().numpy()
    truth = box_signed_distance(far, half)
    covered = (np.abs(far) <= half + margin).all(axis=1)
    assert np.abs(fast_far - truth)[covered].max() < 1e-3
    assert (fast_far[~covered] >= truth[~covered] - 1e-6).all()
    assert (fast_far[~covered] <= 1.05 * truth[~covered]).all()


def test_point_on_the_surface_is_at_distance_zero(box):
    _, mesh, dist = box
    surface, _ = trimesh.sample.sample_surface(mesh, 2000, seed=3)
    assert np.abs(dist.signed_distance(torch.tensor(surface, dtype=torch.float32)).numpy()).max() < 1e-6


def test_plane_distance_is_the_height():
    plane = trimesh.Trimesh([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 1, 2], [0, 2, 3]])
    dist = MeshDistance.build(plane.vertices, plane.faces, DistanceGridConfig(fine_spacing=0.02), watertight=False)
    p = np.column_stack([RNG.uniform(-0.5, 0.5, (500, 2)), RNG.uniform(0.001, 0.02, 500)])
    assert np.abs(dist.signed_distance(torch.tensor(p, dtype=torch.float32)).numpy() - p[:, 2]).max() < 1e-6


def test_sphere_against_the_analytic_distance(sphere):
    mesh, dist = sphere
    p = _near_points(mesh, 3000, 0.02)
    analytic = np.linalg.norm(p, axis=1) - 0.05
    fast = dist.signed_distance(torch.tensor(p, dtype=torch.float32)).double().numpy()
    assert np.abs(fast - analytic).max() < 0.5e-3  # the icosphere departs from the sphere by < 0.5 mm
    assert ((fast < 0) == (analytic < 0))[np.abs(analytic) > 0.5e-3].all()


def test_exact_reference_agrees_with_trimesh(sphere):
    mesh, _ = sphere
    p = _near_points(mesh, 300, 0.03)
    ours = exact_signed_distance(torch.tensor(p), torch.tensor(mesh.vertices), torch.tensor(mesh.faces)).numpy()
    theirs = -trimesh.proximity.signed_distance(mesh, p)  # trimesh: positive inside
    assert np.abs(ours - theirs).max() < 1e-5  # trimesh rounds its closest points at the micrometre level


def test_fast_query_is_within_a_tenth_of_a_millimetre_of_the_reference_near_the_surface(sphere, record_property):
    mesh, dist = sphere
    p = _near_points(mesh, 1500, 0.02, seed=5)
    exact = exact_signed_distance(torch.tensor(p), torch.tensor(mesh.vertices), torch.tensor(mesh.faces)).numpy()
    fast = dist.signed_distance(torch.tensor(p, dtype=torch.float32)).double().numpy()
    err = np.abs(fast - exact)
    record_property("sphere_max_error_mm", float(err.max() * 1e3))
    assert err.max() < 1e-4
    assert ((fast < 0) == (exact < 0))[np.abs(exact) > 1e-5].all()


def test_far_distances_grow_monotonically_along_outward_normals(sphere):
    mesh, dist = sphere
    surface, face = trimesh.sample.sample_surface(mesh, 200, seed=7)
    offsets = np.linspace(0.035, 0.4, 40)
    p = surface[:, None, :] + mesh.face_normals[face][:, None, :] * offsets[None, :, None]
    fast = dist.signed_distance(torch.tensor(p, dtype=torch.float32)).double().numpy()  # (200, 40)
    assert (np.diff(fast, axis=1) > 0).all()
    assert np.abs(fast - (np.linalg.norm(p, axis=-1) - 0.05)).max() < 2e-3


def test_save_load_round_trip(tmp_path, box):
    _, _, dist = box
    back = MeshDistance.load(dist.save(tmp_path / "box.npz"))
    p = torch.tensor(RNG.uniform(-0.3, 0.3, (1000, 3)), dtype=torch.float32)
    assert torch.equal(back.signed_distance(p), dist.signed_distance(p))
    assert back.config == dist.config and back.watertight


def test_empty_mesh_is_an_error():
    with pytest.raises(ValueError, match="empty mesh"):
        MeshDistance.build(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64))


@pytest.mark.slow  # 20 s; the sharp-corner test below checks a real mesh against independent references by default
def test_real_mesh_against_the_exact_reference(tmp_path, record_property):
    """pybullet_data's duck (cleaned, 16 cm, 4,212 faces): <= 0.1 mm within 2 cm, right sign inside."""
    import pybullet_data

    from grip.mesh.clean import CleanConfig, clean_mesh
    from grip.mesh.cleaned import load_clean_mesh

    clean_mesh(f"{pybullet_data.getDataPath()}/duck.obj", tmp_path / "duck.ply", config=CleanConfig(scale=0.1))
    mesh = load_clean_mesh(tmp_path / "duck.ply")
    assert mesh.is_watertight
    dist = MeshDistance.build(mesh.vertices, mesh.faces)
    p = _near_points(mesh, 500, 0.02, seed=9)
    exact = exact_signed_distance(torch.tensor(p), torch.tensor(mesh.vertices), torch.tensor(mesh.faces)).numpy()
    fast = dist.signed_distance(torch.tensor(p, dtype=torch.float32)).double().numpy()
    near = np.abs(exact) < 0.02
    err = np.abs(fast - exact)[near]
    record_property("duck_max_error_mm", float(err.max() * 1e3))
    assert near.sum() > 400 and err.max() < 1e-4
    assert ((fast < 0) == (exact < 0))[np.abs(exact) > 1e-5].all()
    assert (exact < 0).sum() > 100  # inside points were checked


def test_far_points_are_signed_as_the_winding_number_says_around_sharp_corners(tmp_path):
    """The demo's random_004 (a sharp-cornered object): far grid points whose closest point is an edge or a
    corner once read 10-25 cm inside (signed by one face's normal); every sample must agree with trimesh."""
    from pathlib import Path

    from grip.mesh.clean import clean_mesh

    raw = Path(__file__).resolve().parents[1] / "data" / "demo" / "meshes" / "random_004.ply"
    clean_mesh(raw, tmp_path / "random_004.ply")
    mesh = trimesh.load(tmp_path / "random_004.ply", process=False)
    distance = MeshDistance.build(mesh.vertices, mesh.faces, watertight=True)
    axis = np.linspace(-0.3, 0.3, 31)
    points = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
    signed = distance.signed_distance(torch.as_tensor(points, dtype=torch.float32)).numpy()
    clear = np.abs(signed) > 1e-3  # off the surface: the sign is defined
    assert ((signed < 0) == mesh.contains(points))[clear].all()
    far = torch.tensor([[0.00090953, -0.16516886, 0.06339841]])  # a point that read -98.8 mm
    exact = exact_signed_distance(far.double(), torch.as_tensor(mesh.vertices), torch.as_tensor(mesh.faces))
    assert distance.signed_distance(far)[0] == pytest.approx(float(exact[0]), abs=0.01)
