"""The contact projection after RNet and what it stands on: finger-only surfaces, rotation smoothing, finger steps.

References: the body model's own hand surfaces (``HandPoser.surfaces``) for the finger-only surfaces; exact
geometric facts for the smoothing (a constant sequence, a uniform turn about one axis) and the finger steps
(known angles); the exact signed distance to a box for the projection.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from grip.body.base import HANDS
from grip.body.fingers import FingerSurfaces
from grip.data.posing import HandPosing, to_object_frame
from grip.demo import BOX_HALF, make_demo_sequence
from grip.geometry.distance import MeshDistance, exact_signed_distance
from grip.geometry.rotations import axis_angle_to_matrix, geodesic_angle, matrix_to_axis_angle, smooth_rotations
from grip.inference.projection import ContactProjection, ProjectionConfig
from grip.metrics import finger_steps
from tests.conftest import random_rotations


@pytest.mark.parametrize("seed", [0, 1])
def test_finger_surfaces_equal_the_body_models_surfaces(body, seed):
    """Everything but one hand's fingers held at posed frames, any fingers: the body model's own surfaces
    (SMPL-X's blend shapes, which couple every joint, through its full rig)."""
    shape = body.default_shape()
    rotations = random_rotations(body, 6, seed=seed).to(body.dtype)
    translation = torch.randn(6, 3, generator=torch.Generator().manual_seed(seed), dtype=body.dtype)
    surfaces = FingerSurfaces(body, shape)
    held = surfaces.hold(rotations, translation)
    fingers = axis_angle_to_matrix(0.5 * torch.randn(6, 2, 15, 3, generator=torch.Generator().manual_seed(9 + seed)))
    for h, vertices in enumerate(surfaces.vertices(held, fingers)):
        one_hand = body.get_fingers(rotations).clone()
        one_hand[:, h] = fingers[:, h].to(body.dtype)
        reference = surfaces.poser.surfaces(body.set_fingers(rotations, one_hand), translation)[h][:, :-1]
        assert vertices.shape == reference.shape
        assert float((vertices.double() - reference.double()).abs().max()) < 2e-6


def test_finger_surfaces_have_gradients_of_the_reference(anny):
    """The finger-only path's gradient equals autograd through the body model's surfaces."""
    shape = anny.default_shape()
    rotations = random_rotations(anny, 2, seed=3).to(anny.dtype)
    translation = torch.zeros(2, 3, dtype=anny.dtype)
    surfaces = FingerSurfaces(anny, shape, dtype=torch.float64)
    held = surfaces.hold(rotations, translation)
    weights = torch.randn(2, len(surfaces.blends[1].weights), 3, generator=torch.Generator().manual_seed(4))
    offsets = (0.2 * torch.randn(2, 15, 3, generator=torch.Generator().manual_seed(5))).double().requires_grad_()
    fingers = anny.get_fingers(rotations)[:, 1] @ axis_angle_to_matrix(offsets)
    (surfaces.hand(held, 1, fingers) * weights).sum().backward()
    fast, offsets.grad = offsets.grad.clone(), None
    both = torch.stack(
        [anny.get_fingers(rotations)[:, 0], anny.get_fingers(rotations)[:, 1] @ axis_angle_to_matrix(offsets)], 1
    )
    full = surfaces.poser.surfaces(anny.set_fingers(rotations, both), translation)[1][:, :-1]
    (full * weights).sum().backward()
    assert torch.allclose(fast, offsets.grad, atol=1e-8, rtol=1e-6)


# -- smoothing and finger steps --------------------------------------------------------------------


def _turn(angles: np.ndarray, axis=(0.0, 0.0, 1.0)) -> torch.Tensor:
    """(T,) angles about one axis -> (T, 3, 3) rotations."""
    return axis_angle_to_matrix(torch.as_tensor(np.outer(angles, axis), dtype=torch.float64))


@given(sigma=st.floats(0.5, 4.0), start=st.floats(-1.0, 1.0), rate=st.floats(-0.2, 0.2))
@settings(max_examples=25, deadline=None)
def test_smoothing_keeps_a_uniform_turn_away_from_the_ends(sigma, start, rate):
    """Symmetric weights on a uniform turn about one axis: the chordal mean is the centre frame itself."""
    rotations = _turn(start + rate * np.arange(40))
    smoothed = smooth_rotations(rotations, sigma)
    radius = int(np.ceil(3 * sigma))
    inner = slice(radius, 40 - radius)
    assert float(geodesic_angle(smoothed[inner], rotations[inner]).max()) < 1e-6


def test_smoothing_a_constant_sequence_changes_nothing_and_sigma_zero_copies():
    rotations = _turn(np.full(12, 0.7)).reshape(12, 1, 3, 3).expand(12, 4, 3, 3).contiguous()
    assert torch.allclose(smooth_rotations(rotations, 2.0), rotations, atol=1e-12)
    noisy = axis_angle_to_matrix(torch.randn(12, 3, dtype=torch.float64))
    copy = smooth_rotations(noisy, 0.0)
    assert torch.equal(copy, noisy) and copy is not noisy
    with pytest.raises(ValueError, match="sigma"):
        smooth_rotations(noisy, -1.0)


def test_smoothing_damps_jitter():
    """Independent per-frame noise on a still pose: the smoothed frames' steps are several times smaller."""
    noise = 0.05 * torch.randn(60, 3, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    jittery = axis_angle_to_matrix(noise)
    steps = lambda r: geodesic_angle(r[1:], r[:-1])  # noqa: E731
    assert float(steps(smooth_rotations(jittery, 2.0)).mean()) < 0.3 * float(steps(jittery).mean())


def test_finger_steps_are_the_largest_joint_rotation_between_frames():
    """Joint 4 of the left hand turns by known angles, everything else still: its steps, in degrees."""
    angles = np.array([0.0, 0.1, 0.3, 0.25, 0.25])
    fingers = torch.eye(3, dtype=torch.float64).expand(5, 2, 15, 3, 3).clone()
    fingers[:, 0, 4] = _turn(angles, axis=(0.6, 0.0, 0.8))
    steps = finger_steps(fingers.numpy())
    assert steps.shape == (4, 2)
    assert np.allclose(steps[:, 0], np.degrees(np.abs(np.diff(angles))), atol=1e-5)
    assert np.allclose(steps[:, 1], 0.0, atol=1e-5)
    assert finger_steps(fingers[:1].numpy()).shape == (0, 2)


# -- the projection --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def scene(anny):
    """The demo's reach-and-grasp of a 6 x 6 x 12 cm box, its ground-truth fingers curled half as much again
    (so they reach into the box), and the box's distance structure."""
    seq, _, gt = make_demo_sequence(anny, n_frames=60)
    curled = axis_angle_to_matrix(1.5 * matrix_to_axis_angle(anny.get_fingers(torch.as_tensor(gt)))).float()
    box = trimesh.creation.box(extents=2 * BOX_HALF)
    return seq, curled, MeshDistance.build(box.vertices, box.faces), box


def _depths(anny, seq, fingers, box) -> np.ndarray:
    """(T, 2) mm: the deepest vertex of each hand inside the box (exact, brute force; 0 outside)."""
    return np.maximum(-_nearest_mm(anny, seq, fingers, box), 0.0)


def _nearest_mm(anny, seq, fingers, box) -> np.ndarray:
    """(T, 2) mm: each hand's signed distance to the box (its nearest vertex; negative inside)."""
    hands = HandPosing(anny, seq.shape)(seq, fingers.double().numpy())
    local = to_object_frame(hands.surfaces[:, :, :-1], seq)
    points = torch.as_tensor(local.reshape(-1, 3))
    sd = exact_signed_distance(points, torch.as_tensor(box.vertices), torch.as_tensor(box.faces)).numpy()
    return 1000 * sd.reshape(local.shape[:-1]).min(axis=-1)


def test_projection_moves_buried_fingers_out_of_the_object(anny, scene):
    """Penetration alone (no prior, no contact pull, no smoothness): the fingers end outside the box to within
    the margin; with the defaults' regularisers the depth is still cut to well under half."""
    seq, curled, distance, box = scene
    right = HANDS.index("right")
    before = _depths(anny, seq, curled, box)
    buried = before[:, right] > 1.0
    assert before[:, right].max() > 10.0 and buried.sum() >= 5  # the curled fingers are buried
    alone = ProjectionConfig(smooth_sigma=0.0, prior=0.0, contact=0.0, accel=0.0)
    projected, report = ContactProjection(anny, alone).project(seq, curled, distance)
    after = _depths(anny, seq, projected, box)
    assert after[:, right].max() < alone.margin_mm + 0.5  # 0.4 mm when written; the grid's interpolation
    assert abs(report.depth_after_mm[right] - after[:, right].max()) < 0.05  # the report reads exact distances
    assert report.frames[right] > 0 and report.depth_after_mm[right] < report.depth_before_mm[right]
    far = _nearest_mm(anny, seq, curled, box)[:, right] > 1000 * alone.reach  # the hand beyond reach: untouched
    assert far.any() and torch.equal(projected[far], curled[far])
    defaults = ContactProjection(anny, ProjectionConfig(smooth_sigma=0.0)).project(seq, curled, distance)[0]
    regularised = _depths(anny, seq, defaults, box)
    assert regularised[buried, right].mean() < 0.5 * before[buried, right].mean()  # 8.4 -> 3.2 mm when written


def test_projection_without_steps_or_smoothing_changes_nothing(anny, scene):
    seq, curled, distance, _ = scene
    config = ProjectionConfig(smooth_sigma=0.0, iterations=0)
    projected, report = ContactProjection(anny, config).project(seq, curled, distance)
    assert torch.equal(projected, curled) and report.mean_change_deg == [0.0, 0.0]
    with pytest.raises(ValueError, match=r"\(60, 2, 15, 3, 3\)"):
        ContactProjection(anny, config).project(seq, curled[:10], distance)


def test_projection_settings_are_checked():
    with pytest.raises(ValueError, match="margin_mm"):
        ProjectionConfig(margin_mm=float("nan"))
    with pytest.raises(ValueError, match="iterations"):
        ProjectionConfig(iterations=-1)
    assert ProjectionConfig(**ProjectionConfig().to_json()) == ProjectionConfig()
    assert dataclasses.replace(ProjectionConfig(), prior=0.5).to_json()["prior"] == 0.5


def test_the_deep_term_reaches_what_the_regularisers_leave_buried(anny, scene):
    """With the regularisers of the defaults, a strong smoothness term spreads each correction over
    neighbouring frames and leaves the deepest vertices inside; the deep term (vertices beyond ``deep_mm``
    pay ``deep`` times more) takes those out."""
    seq, curled, distance, box = scene
    right = HANDS.index("right")
    smooth = dataclasses.replace(ProjectionConfig(), smooth_sigma=0.0, accel=600.0, deep=0.0)
    deep = dataclasses.replace(smooth, deep=30.0, deep_mm=2.0)
    without = _depths(anny, seq, ContactProjection(anny, smooth).project(seq, curled, distance)[0], box)
    with_deep = _depths(anny, seq, ContactProjection(anny, deep).project(seq, curled, distance)[0], box)
    assert without[:, right].max() > 8.0  # left inside by the regularisers
    assert with_deep[:, right].max() < 0.5 * without[:, right].max()  # 10.1 -> 4.1 mm when written
