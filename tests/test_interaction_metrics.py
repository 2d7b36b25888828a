"""Quality without ground truth: agreement with contact labels, the object moving unheld, contact slip."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from grip.metrics import DEFAULT_CONFIG, contact_slip, label_agreement, unheld_motion


def test_label_agreement_counts_touching_frames_inside_and_outside_the_labels():
    labels = np.zeros((10, 2), bool)
    labels[2:6, 0] = True  # left labelled on 4 frames, right never
    touching = np.zeros((10, 2), bool)
    touching[3:8, 0] = True  # left touches 3 of its 4 labelled frames and 2 of its 6 others
    touching[0, 1] = True
    agreement = label_agreement(touching, labels)
    assert agreement.labelled_touching[0] == pytest.approx(3 / 4)
    assert agreement.unlabelled_touching[0] == pytest.approx(2 / 6)
    assert np.isnan(agreement.labelled_touching[1]) and agreement.unlabelled_touching[1] == pytest.approx(1 / 10)


def test_an_object_sliding_by_itself_is_counted_and_a_carried_one_is_not():
    hull = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]])
    shift = np.zeros((12, 3))
    shift[4:9, 0] = 0.01 * np.arange(1, 6)  # moves 1 cm per frame on frames 4..8, then stops
    shift[9:] = shift[8]
    points = hull[None] + shift[:, None]
    alone = unheld_motion(points, np.zeros(12, bool))
    assert alone.frames == 5 and alone.travel_cm == pytest.approx(5.0)
    touched = np.zeros(12, bool)
    touched[3:10] = True
    assert unheld_motion(points, touched) == (0, 0.0)
    assert unheld_motion(points[:1], np.zeros(1, bool)) == (0, 0.0)


def test_a_rotating_object_travels_as_far_as_its_farthest_point():
    hull = np.array([[0.1, 0.0, 0.0], [-0.1, 0.0, 0.0]])
    angles = np.radians([0.0, 10.0])
    rot = np.stack([[[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]] for a in angles])
    points = np.einsum("tij,pj->tpi", rot, hull)
    chord = 2 * 0.1 * np.sin(np.radians(5.0)) * 100
    assert unheld_motion(points, np.zeros(2, bool)).travel_cm == pytest.approx(chord)


@settings(max_examples=50, deadline=None)
@given(st.floats(0.0, 0.004), st.integers(3, 12))
def test_contact_points_sliding_over_a_plane_slip_by_their_step(step, frames):
    """Vertices on the plane z = 0 (signed distance = z) moved by ``step`` m per frame along x."""
    rng = np.random.default_rng(0)
    base = np.c_[rng.uniform(-0.02, 0.02, (30, 2)), np.zeros(30)]
    base[20:, 2] = 0.01  # ten vertices 1 cm off the surface: never contact points
    t = np.arange(frames)[:, None, None]
    local = np.stack([base[None] + t * [step, 0.0, 0.0]] * 2, axis=1)  # (T, 2, V, 3)
    sd = local[..., 2]
    slip = contact_slip(local, sd, config=DEFAULT_CONFIG)
    assert slip == pytest.approx([step * 1000] * 2, abs=1e-9)
    grasp = np.zeros((frames, 2), bool)
    grasp[:, 1] = True  # only the right hand grasps: the left one's contact points do not count
    masked = contact_slip(local, sd, grasp)
    assert np.isnan(masked[0]) and masked[1] == pytest.approx(step * 1000, abs=1e-9)


def test_a_hand_never_in_contact_has_no_slip():
    local = np.zeros((4, 2, 5, 3))
    local[..., 2] = 0.05
    assert np.isnan(contact_slip(local, local[..., 2])).all()
