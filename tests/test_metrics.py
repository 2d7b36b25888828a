"""Metrics against analytic truths and independent references (solid-angle winding numbers, trimesh)."""

import math

import numpy as np
import pytest
import torch
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from grip.demo import box_signed_distance
from grip.geometry.triangles import solid_angles
from grip.metrics import (
    MetricConfig,
    PenetrationVolume,
    acceleration_error,
    contact_consistency,
    contact_heatmap,
    contact_ratio,
    hand_signed_distance,
    heatmap_similarity,
    intersection_volume,
    jitter,
    lattice_winding,
    max_penetration_depth,
    mpjpe,
    mpvpe,
    solid,
    timing_error,
    velocity_error,
)
from grip.metrics.penetration import LATTICE_NUDGE

CUBE = 0.04


def _box(lo: np.ndarray, extents: np.ndarray) -> trimesh.Trimesh:
    """An axis-aligned box [lo, lo + extents]."""
    mesh = trimesh.creation.box(extents=extents)
    mesh.vertices += np.asarray(lo) + np.asarray(extents) / 2
    return mesh


def _pair(mesh: trimesh.Trimesh, T: int = 1) -> list[np.ndarray]:
    """The same mesh as both hands' (T, V, 3) vertices."""
    verts = np.repeat(mesh.vertices[None], T, axis=0)
    return [verts, verts]


def _lattice_count(lo: float, hi: float, pitch: float) -> int:
    """Number of integers k with lo < k * pitch < hi (no lattice point lies on lo or hi here)."""
    return int(np.floor(hi / pitch) - np.ceil(lo / pitch) + 1)


# -- penetration volume -------------------------------------------------------------------


@pytest.mark.parametrize("pitch", [0.005, 0.001])
def test_cube_overlap_exact_and_voxel(pitch):
    hand_lo = np.array([0.0012, 0.0021, 0.0033])
    offset = np.array([0.013, 0.022, 0.027])
    hand, obj = _box(hand_lo, [CUBE] * 3), _box(hand_lo + offset, [CUBE] * 3)
    overlap = CUBE - offset  # (0.027, 0.018, 0.013) m
    truth = np.prod(overlap) * 1e6  # 6.318 cm^3
    pen = PenetrationVolume(obj.vertices, obj.faces, [hand.faces, hand.faces], MetricConfig(voxel_pitch=pitch))
    exact = pen.exact(_pair(hand))
    assert exact == pytest.approx(np.full((1, 2), truth), rel=1e-9)
    # voxel protocol: the object's lattice points inside the hand = lattice points inside the overlap box;
    # per axis an interval of length L holds floor(L/p) or ceil(L/p) of them, which bounds the error
    lo, hi = hand_lo + offset, hand_lo + CUBE
    counts = [_lattice_count(lo[k], hi[k], pitch) for k in range(3)]
    voxel = pen.voxel(_pair(hand))[0, 0]
    assert voxel == pytest.approx(np.prod(counts) * pitch**3 * 1e6, rel=1e-12)
    low, high = np.prod(np.floor(overlap / pitch)) * pitch**3 * 1e6, np.prod(np.ceil(overlap / pitch)) * pitch**3 * 1e6
    assert low <= voxel <= high
    # measured: pitch 5 mm -> 6.000 vs 6.318 cm^3 (-0.318, -5.0 %), bracket [3.75, 9.0];
    #           pitch 1 mm -> 6.318 (error 0: the overlap is a whole number of mm), bracket [6.318, 6.318]
    expected_error = {0.005: -0.318, 0.001: 0.0}[pitch]
    assert voxel - truth == pytest.approx(expected_error, abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.tuples(*[st.floats(-0.05, 0.05, allow_nan=False) for _ in range(3)]))
def test_box_box_exact_volume_is_the_product_of_1d_overlaps(offset):
    a_ext, b_ext = np.array([0.04, 0.03, 0.02]), np.array([0.025, 0.045, 0.035])
    a, b = _box(-a_ext / 2, a_ext), _box(np.array(offset) - b_ext / 2, b_ext)
    lo, hi = np.maximum(-a_ext / 2, np.array(offset) - b_ext / 2), np.minimum(a_ext / 2, np.array(offset) + b_ext / 2)
    truth = np.prod(np.maximum(hi - lo, 0.0)) * 1e6
    got = intersection_volume(solid(a.vertices, a.faces, "a"), solid(b.vertices, b.faces, "b"))
    assert got == pytest.approx(truth, rel=1e-9, abs=1e-12)


SPHERE = trimesh.creation.icosphere(subdivisions=3, radius=0.015)


@settings(max_examples=20, deadline=None)
@given(st.tuples(*[st.floats(-0.0049, 0.0049, allow_nan=False) for _ in range(3)]))
def test_sphere_inside_cube_is_the_sphere_volume(offset):
    """A polyhedral sphere (radius 1.5 cm) anywhere inside a 4 cm cube: the intersection is the sphere."""
    cube = _box([-0.02] * 3, [CUBE] * 3)
    pen = PenetrationVolume(cube.vertices, cube.faces, [SPHERE.faces, SPHERE.faces])
    shifted = SPHERE.vertices + np.array(offset)
    far = shifted + np.array([0.1, 0.0, 0.0])  # the right hand does not reach the cube
    got = pen.exact([shifted[None], far[None]])
    assert got[0, 0] == pytest.approx(SPHERE.volume * 1e6, rel=1e-9)  # the polyhedron's own volume
    assert got[0, 1] == 0.0 and pen.voxel([shifted[None], far[None]])[0, 1] == 0.0


def test_exact_accepts_an_array_and_threads_agree():
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.02)
    cube = _box([-0.02] * 3, [CUBE] * 3)
    shifts = np.linspace(0.0, 0.05, 6)[:, None, None, None] * np.array([[1.0, 0, 0], [-1.0, 0, 0]])[None, :, None]
    verts = sphere.vertices[None, None] + shifts  # (6, 2, V, 3)
    pen = PenetrationVolume(cube.vertices, cube.faces, [sphere.faces, sphere.faces])
    serial = pen.exact(verts)
    assert np.array_equal(serial, pen.exact([verts[:, 0], verts[:, 1]], workers=2))
    assert np.allclose(serial[:, 0], serial[:, 1]) and np.all(np.diff(serial[:, 0]) <= 1e-12)


def _winding_reference(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Generalised winding number from solid angles, rounded: (N,) int."""
    tri = torch.tensor(mesh.vertices[mesh.faces])
    total = torch.cat([solid_angles(chunk, tri).sum(dim=1) for chunk in torch.tensor(points).split(256)])
    return np.round(total.numpy() / (4 * math.pi)).astype(int)


def _overlapping_boxes() -> trimesh.Trimesh:
    a, b = _box([0.0] * 3, [CUBE] * 3), _box([0.02] * 3, [CUBE] * 3)
    return trimesh.util.concatenate([a, b])  # self-intersecting: winding 2 where they overlap


@pytest.mark.parametrize(
    "mesh",
    [trimesh.creation.icosphere(3, radius=0.05), trimesh.creation.torus(0.05, 0.02), _overlapping_boxes()],
    ids=["sphere", "torus", "overlapping-boxes"],
)
def test_lattice_winding_matches_the_solid_angle_winding_number(mesh):
    pitch = 0.004
    lo = np.floor(mesh.bounds[0] / pitch).astype(int) - 1
    hi = np.ceil(mesh.bounds[1] / pitch).astype(int) + 1
    winding = lattice_winding(mesh.vertices, mesh.faces, pitch, lo, hi)
    index = np.stack(np.meshgrid(*[np.arange(a, b + 1) for a, b in zip(lo, hi, strict=True)], indexing="ij"), -1)
    index = index.reshape(-1, 3)
    pick = np.random.default_rng(4).choice(len(index), size=min(len(index), 2500), replace=False)
    reference = _winding_reference(mesh, (index[pick] + LATTICE_NUDGE) * pitch)
    assert np.array_equal(winding.reshape(-1)[pick], reference)
    assert winding.max() == (2 if mesh.body_count == 2 else 1)


def test_surface_voxel_mode_matches_the_trimesh_protocol():
    """mode "surface" = ``hand.contains(obj.voxelized(pitch).points).sum() * pitch^3`` (GraspTTA-style code)."""
    pitch = 0.005
    obj = trimesh.creation.icosphere(subdivisions=3, radius=0.04)
    hand = trimesh.creation.icosphere(subdivisions=3, radius=0.025)
    pen = PenetrationVolume(obj.vertices, obj.faces, [hand.faces, hand.faces], MetricConfig(voxel_object="surface"))
    rng = np.random.default_rng(3)
    offsets = rng.uniform(0.03, 0.06, (4, 1)) * trimesh.unitize(rng.normal(size=(4, 3)))
    verts = hand.vertices[None] + offsets[:, None]
    got = pen.voxel([verts, verts])
    points = obj.voxelized(pitch).points
    for t, v in enumerate(verts):
        reference = trimesh.Trimesh(v, hand.faces).contains(points).sum() * pitch**3 * 1e6
        assert got[t, 0] == pytest.approx(reference, abs=1e-12)
    assert got[:, 0].max() > 0


def test_invalid_meshes_raise_a_clear_error():
    box = trimesh.creation.box(extents=[CUBE] * 3)
    open_box = box.faces[1:]
    with pytest.raises(ValueError, match="object mesh is not a valid closed manifold"):
        PenetrationVolume(box.vertices, open_box, [box.faces, box.faces])
    pen = PenetrationVolume(box.vertices, box.faces, [open_box, box.faces])
    with pytest.raises(ValueError, match=r"left hand mesh \(frame 0\) is not a valid closed manifold"):
        pen.exact(_pair(box))
    with pytest.raises(ValueError, match="inside out"):
        PenetrationVolume(box.vertices, box.faces[:, ::-1], [box.faces, box.faces])
    broken = _pair(box, T=3)
    broken[1] = broken[1].copy()
    broken[1][2, 0, 0] = np.nan
    with pytest.raises(ValueError, match=r"right hand vertices are not finite in frames \[2\]"):
        PenetrationVolume(box.vertices, box.faces, [box.faces, box.faces]).voxel(broken)


# -- depth, contact ratio, heatmaps ----------------------------------------------------------


def test_max_depth_and_contact_ratio_from_signed_distances():
    mm = 0.001
    sd = np.array(
        [
            [[-3 * mm, 10 * mm], [6 * mm, 7 * mm]],  # left: 3 mm inside; right: 6 mm away (not touching)
            [[4 * mm, 20 * mm], [5 * mm, 9 * mm]],  # left: 4 mm (touching); right: exactly 5 mm (touching)
            [[6 * mm, 9 * mm], [-1 * mm, 2 * mm]],  # left: 6 mm (not touching); right: 1 mm inside
        ]
    )  # (T=3, 2, V=2)
    assert max_penetration_depth(sd) == pytest.approx(np.array([[3.0, 0.0], [0.0, 0.0], [0.0, 1.0]]))
    everywhere = np.ones((3, 2), dtype=bool)
    assert contact_ratio(sd, everywhere) == pytest.approx([2 / 3, 2 / 3])
    only_last = np.array([[False, False], [False, False], [True, False]])
    ratio = contact_ratio(sd, only_last)
    assert ratio[0] == 0.0 and np.isnan(ratio[1])


def test_depth_from_the_object_mesh():
    half = np.array([0.03, 0.04, 0.05])
    box = trimesh.creation.box(extents=2 * half)
    hands = np.array([[[[0.0, 0.0, 0.047], [0.0, 0.0, 0.09]], [[0.034, 0.0, 0.0], [0.0, 0.046, 0.0]]]])  # (1, 2, 2, 3)
    sd = hand_signed_distance(hands, box.vertices, box.faces)
    assert sd == pytest.approx(box_signed_distance(hands, half), abs=1e-12)
    assert max_penetration_depth(sd) == pytest.approx(np.array([[3.0, 0.0]]))


def test_contact_heatmap_and_similarity():
    sd = np.full((4, 2, 5), 0.01)
    sd[:, 0, 0] = -0.001  # always in contact
    sd[:2, 0, 1] = 0.001  # half the frames
    sd[:, 1, 2] = 0.0019  # just under the 2 mm threshold
    heat = contact_heatmap(sd)
    assert heat == pytest.approx(np.array([[1, 0.5, 0, 0, 0], [0, 0, 1, 0, 0]]))
    same = heatmap_similarity(heat, heat)
    assert same.pearson == pytest.approx([1.0, 1.0]) and same.iou == pytest.approx([1.0, 1.0])
    other = np.array([[1, 0, 0, 1, 0], [0.0] * 5])
    sim = heatmap_similarity(heat, other)
    assert sim.iou[0] == pytest.approx(1 / 3)  # {0, 1} vs {0, 3}
    assert sim.pearson[0] == pytest.approx(np.corrcoef(heat[0], other[0])[0, 1])
    assert np.isnan(sim.pearson[1]) and sim.iou[1] == 0.0  # a constant map has no correlation


# -- pose errors ----------------------------------------------------------------------------


def test_mpjpe_constant_offset_and_wrist_excluded():
    rng = np.random.default_rng(0)
    gt = rng.normal(size=(5, 2, 16, 3)) * 0.05
    assert mpjpe(gt + np.array([0.003, 0.004, 0.0]), gt) == pytest.approx([5.0, 5.0])
    wrist_only = gt.copy()
    wrist_only[:, :, 0] += 0.1
    assert mpjpe(wrist_only, gt) == pytest.approx([0.0, 0.0])


def test_mpvpe_and_contact_consistency():
    rng = np.random.default_rng(1)
    T, V = 4, 10
    gt = rng.normal(size=(T, 2, V, 3)) * 0.05
    pred = gt.copy()
    pred[:, :, :2, 2] += 0.01  # vertices 0 and 1 are off by 1 cm, the others exact
    sd = np.full((T, 2, V), 0.05)
    sd[:, 0, :2] = 0.0015  # left: vertices 0, 1 in contact (< 2 mm); right: no contact
    assert mpvpe(pred, gt) == pytest.approx([2.0, 2.0])
    cc = contact_consistency(pred, gt, sd)
    assert cc.error[0] == pytest.approx(10.0) and np.isnan(cc.error[1])
    assert list(cc.n_contact) == [2 * T, 0]
    loose = contact_consistency(pred, gt, sd, MetricConfig(contact_threshold=0.1))
    assert loose.error == pytest.approx([2.0, 2.0]) and list(loose.n_contact) == [T * V, T * V]


# -- smoothness -----------------------------------------------------------------------------


def test_smoothness_of_constant_velocity():
    fps = 30.0
    t = np.arange(20) / fps
    start = np.random.default_rng(2).normal(size=(1, 2, 7, 3)) * 0.05
    velocity = np.array([0.1, -0.2, 0.05])
    gt = start + t[:, None, None, None] * velocity
    assert acceleration_error(gt.copy(), gt, fps) == pytest.approx([0.0, 0.0], abs=1e-6)
    assert jitter(gt, fps) == pytest.approx([0.0, 0.0], abs=1e-3)
    faster = start + t[:, None, None, None] * (velocity + np.array([0.003, 0.0, 0.004]))
    assert velocity_error(faster, gt, fps) == pytest.approx([5.0, 5.0], rel=1e-9)  # 5 mm/s
    assert acceleration_error(faster, gt, fps) == pytest.approx([0.0, 0.0], abs=1e-6)


def test_jitter_and_acceleration_of_circular_motion():
    """x = A (cos wt, sin wt, 0): |x''| = A w^2, |x'''| = A w^3; the n-th forward difference over h has the
    norm A (2 sin(wh/2) / h)^n at every frame, within n (wh)^2 / 24 (relative) of the analytic value."""
    fps, A, w = 60.0, 0.02, 2 * math.pi * 1.5
    h = 1 / fps
    t = np.arange(120) * h
    circle = A * np.stack([np.cos(w * t), np.sin(w * t), np.zeros_like(t)], axis=-1)
    pred = np.broadcast_to(circle[:, None, None], (120, 2, 1, 3))
    discrete = 2 * math.sin(w * h / 2) / h
    got = jitter(pred, fps)
    assert got == pytest.approx(np.full(2, 1000 * A * discrete**3), rel=1e-9)
    assert abs(got[0] / (1000 * A * w**3) - 1) <= 3 * (w * h) ** 2 / 24
    still = np.zeros_like(pred)
    acc = acceleration_error(pred, still, fps)
    assert acc == pytest.approx(np.full(2, 1000 * A * discrete**2), rel=1e-9)
    assert abs(acc[0] / (1000 * A * w**2) - 1) <= 2 * (w * h) ** 2 / 24


# -- timing ---------------------------------------------------------------------------------


def _runs(T: int, runs: list[tuple[int, int]]) -> np.ndarray:
    out = np.zeros(T, dtype=bool)
    for a, b in runs:
        out[a:b] = True
    return out


def test_timing_error_shift_missing_and_flicker():
    T = 120
    gt = np.stack([_runs(T, [(10, 30), (50, 80)]), _runs(T, [(20, 60)])], axis=1)
    shifted = np.stack([_runs(T, [(13, 33), (53, 83)]), _runs(T, [(23, 63)])], axis=1)
    res = timing_error(shifted, gt)
    assert res.grasp_error == pytest.approx([3.0, 3.0]) and res.release_error == pytest.approx([3.0, 3.0])
    assert list(res.n_grasps) == [2, 1] and list(res.missed_grasps) == [0, 0] and list(res.extra_grasps) == [0, 0]
    # the left hand's second grasp is never predicted; a 1-frame flicker (below min_run_length=3) is ignored
    partial = np.stack([_runs(T, [(13, 33), (100, 101)]), _runs(T, [(20, 60)])], axis=1)
    res = timing_error(partial, gt)
    assert res.grasp_error == pytest.approx([3.0, 0.0]) and list(res.missed_grasps) == [1, 0]
    assert list(res.missed_releases) == [1, 0] and list(res.extra_grasps) == [0, 0]
    # a grasp predicted too far away (> timing_window) is missed and extra, not matched
    late = np.stack([_runs(T, [(13, 33), (90, 110)]), np.zeros(T, dtype=bool)], axis=1)
    res = timing_error(late, gt, MetricConfig(timing_window=30))
    assert list(res.missed_grasps) == [1, 1] and list(res.extra_grasps) == [1, 0]
    assert res.grasp_error[0] == pytest.approx(3.0) and np.isnan(res.grasp_error[1])
