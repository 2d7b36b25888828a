"""The optimisation baseline (TOCH-like test-time fitting) and the ablation / future-frames tables."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import given
from hypothesis import strategies as st

from grip.data.posing import HandPosing, ground_truth_fingers, signed_distances
from grip.demo import BOX_HALF, make_demo_sequence
from grip.evaluate.optimisation import GraspFitter, contact_windows
from grip.evaluate.tables import ablation_rows, future_rows
from grip.geometry.distance import MeshDistance


@given(st.lists(st.booleans(), max_size=60), st.integers(1, 6))
def test_contact_windows_are_the_long_runs_of_true(flags, min_window):
    near = np.array(flags, dtype=bool)
    expected, start = [], None
    for t, flag in enumerate([*flags, False]):  # the slow way: walk the frames
        if flag and start is None:
            start = t
        elif not flag and start is not None:
            if t - start >= min_window:
                expected.append((start, t))
            start = None
    assert contact_windows(near, min_window) == expected


@pytest.mark.slow  # 28 s of grasp fitting on an idle machine
def test_fitting_touches_the_box_without_sinking_into_it_and_leaves_the_far_hand_alone(anny):
    seq, _, _ = make_demo_sequence(anny, n_frames=60)  # the right hand grasps a box; the left one never comes near
    box = trimesh.creation.box(extents=2 * BOX_HALF)
    distance = MeshDistance.build(box.vertices, box.faces)
    fitter = GraspFitter(anny)
    fingers = fitter(seq, distance)
    mean = np.broadcast_to(anny.mean_hand().double().numpy(), fingers.shape)
    assert fitter.windows_fitted == 1
    np.testing.assert_array_equal(fingers[:, 0], mean[:, 0])  # left hand: no contact window, the mean hand
    changed = np.abs(fingers[:, 1] - mean[:, 1]).max(axis=(1, 2, 3)) > 1e-6
    posing = HandPosing(anny, seq.shape)
    fitted_sd = signed_distances(distance, seq, posing(seq, fingers).surfaces)[:, 1]  # (T, V + 1), right hand
    gt_sd = signed_distances(distance, seq, posing(seq, ground_truth_fingers(seq)).surfaces)[:, 1]
    assert changed[gt_sd.min(axis=1) < 0.005].all()  # fitted wherever the ground-truth hand is at the box
    mean_sd = signed_distances(distance, seq, posing(seq, mean).surfaces)[:, 1]
    assert -fitted_sd[changed].min() < 0.005  # never deeper than the synth gate's 5 mm
    assert np.median(fitted_sd[changed].min(axis=1)) < 0.002  # touching in most fitted frames ...
    assert np.median(mean_sd[changed].min(axis=1)) > 0.004  # ... where the mean input hand does not


def _row(mpvpe: float) -> dict:
    hand = {"mpvpe_mm": mpvpe, "mpjpe_mm": mpvpe / 2, "cc_mm": mpvpe * 2}
    return {"hands": {"right": hand, "left": hand}}


def test_ablation_and_future_tables_pick_their_rows_from_the_configs():
    full = {"n_future": 10, "consistency": "latent", "ambient": "distance"}
    models = {
        "CNet": full,
        "no_ltc": full | {"consistency": "none"},
        "f3": full | {"n_future": 3},
        "f0": full | {"n_future": 0},
    }
    rows = {"CNet": _row(6.0), "CNet+RNet": _row(5.0), "no_ltc": _row(7.0), "f3": _row(6.5), "f0": _row(8.0)}
    assert [label for label, _ in ablation_rows(rows, models)] == [
        "full (CNet+RNet)",
        "without RNet (CNet)",
        "no_ltc (consistency: none)",
    ]
    assert [label for label, _ in future_rows(rows, models)] == ["0 (f0)", "3 (f3)", "10 (CNet)"]
    assert future_rows(rows, {"CNet": full, "no_ltc": models["no_ltc"]}) == []  # no n_future variant: no table
