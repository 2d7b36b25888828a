"""The embedded demo, and the exact box distance it measures with."""

import json

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from grip.demo import BOX_HALF, box_signed_distance, run_demo
from grip.geometry.trajectory import min_jerk


def test_box_distance_geometric_truths():
    half = np.array([0.03, 0.03, 0.06])
    assert box_signed_distance(np.array([0.03, 0.0, 0.0]), half) == 0.0  # on a face
    assert np.isclose(box_signed_distance(np.zeros(3), half), -0.03)  # centre: nearest face
    assert np.isclose(box_signed_distance(np.array([0.13, 0.0, 0.0]), half), 0.10)
    corner = np.array([0.04, 0.05, 0.07])
    assert np.isclose(box_signed_distance(corner, half), np.linalg.norm(corner - half))


@settings(max_examples=200, deadline=None)
@given(st.tuples(*[st.floats(-0.2, 0.2, allow_nan=False)] * 3))
def test_box_distance_matches_a_dense_surface_sampling(p):
    """|sd| equals the distance to the nearest point of a fine sampling of the surface (to its spacing)."""
    p = np.array(p)
    grid = np.linspace(-1, 1, 41)
    u, v = np.meshgrid(grid, grid)
    faces = []
    for axis in range(3):
        for sign in (-1, 1):
            pts = np.zeros((u.size, 3))
            others = [a for a in range(3) if a != axis]
            pts[:, axis] = sign
            pts[:, others[0]], pts[:, others[1]] = u.ravel(), v.ravel()
            faces.append(pts * BOX_HALF)
    surface = np.concatenate(faces)
    nearest = np.linalg.norm(surface - p, axis=1).min()
    assert abs(abs(box_signed_distance(p, BOX_HALF)) - nearest) < 2.5e-3
    inside = bool((np.abs(p) < BOX_HALF).all())
    assert (box_signed_distance(p, BOX_HALF) < 0) == inside or np.isclose(nearest, 0, atol=1e-9)


def test_min_jerk_profile():
    t = np.linspace(0, 1, 101)
    s = min_jerk(t)
    assert s[0] == 0 and s[-1] == 1 and np.all(np.diff(s) >= 0)
    assert np.isclose(min_jerk(np.array([0.5]))[0], 0.5)


def test_demo_runs_end_to_end(tmp_path):
    summary = run_demo(tmp_path)
    for name in ("sequence.h5", "box.ply", "demo.png", "summary.json"):
        assert (tmp_path / name).stat().st_size > 0
    assert json.loads((tmp_path / "summary.json").read_text()) == summary
    # the closing ground-truth hand comes closer to the box than the flat input hand, without penetrating
    grasp = summary["right_hand_min_distance_mm_during_grasp"]
    assert grasp["ground_truth"] < grasp["input_flat"]
    assert summary["right_hand_penetration_mm_max"]["ground_truth"] < 1.0
    assert summary["frames"] == 90
