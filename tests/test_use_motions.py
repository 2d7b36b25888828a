"""Use motions (grip.synth.use): the object poses of a pour and an inspection, checked geometrically."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from grip.synth.config import SynthConfig, SynthConfigError, plan, validate
from grip.synth.use import TWO_HAND_SHARE, about, axis_rotation, inspect_poses, pour_poses, shape_axis


def _pose(yaw: float, at) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = axis_rotation(np.array([0.0, 0.0, 1.0]), yaw)
    pose[:3, 3] = at
    return pose


def _box(size=(0.2, 0.06, 0.1)) -> np.ndarray:
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    return corners * np.asarray(size) / 2


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(a.T @ b) - 1) / 2, -1, 1)))


@settings(max_examples=30, deadline=None)
@given(st.floats(-3, 3), st.floats(0.1, 2.0))
def test_turning_about_a_pivot_keeps_the_pivot_and_turns_by_the_angle(yaw, angle):
    pose = _pose(yaw, [0.1, -0.3, 0.9])
    pivot = np.array([0.15, -0.25, 0.95])
    axis = np.array([0.3, -0.2, 0.5])
    turned = about(pose, axis_rotation(axis, angle), pivot)
    local = np.linalg.solve(pose, np.r_[pivot, 1.0])  # the pivot in the object's frame stays where it is
    assert np.allclose(turned @ local, np.r_[pivot, 1.0])
    assert _angle(pose[:3, :3], turned[:3, :3]) == pytest.approx(angle, abs=1e-9)


@settings(max_examples=30, deadline=None)
@given(st.floats(-3, 3))
def test_the_tilt_axis_is_one_of_the_objects_own_horizontal_axes(yaw):
    pose = _pose(yaw, [0.0, -0.3, 0.8])
    wanted = np.array([0.0, 1.0, 0.0])
    axis = shape_axis(_box(), pose, wanted)
    own = pose[:3, :2].T  # the box's x and y axes in the world
    assert np.isclose(np.abs(own @ axis).max(), 1.0) and axis @ wanted >= np.cos(np.radians(45)) - 1e-9
    assert abs(axis[2]) < 1e-9


@pytest.mark.parametrize("sides", [["right"], ["left"], ["left", "right"]])
def test_a_pour_tips_the_objects_top_towards_the_midline_about_the_wrist(sides):
    place = _pose(0.4, [0.2 if sides == ["left"] else -0.2, -0.33, 0.82])
    wrist = np.eye(4)
    wrist[:3, 3] = [0.0, 0.05, 0.03]
    lifted, tilted = pour_poses(place, wrist, _box(), sides, 0.15, 1.2)
    assert lifted[2, 3] == pytest.approx(place[2, 3] + 0.15) and abs(lifted[0, 3]) < abs(place[0, 3]) + 1e-12
    assert np.allclose(lifted @ wrist[:, 3], tilted @ wrist[:, 3])  # the grasp's wrist is the pivot
    assert _angle(lifted[:3, :3], tilted[:3, :3]) == pytest.approx(1.2)
    up = tilted[:3, :3] @ np.linalg.solve(lifted[:3, :3], [0.0, 0.0, 1.0])  # the object's former up
    towards = {"left": [-1.0, 0.0, 0.0], "right": [1.0, 0.0, 0.0]}.get(sides[0]) if len(sides) == 1 else [0, -1, 0]
    assert up @ np.asarray(towards) > 0.5 and up[2] == pytest.approx(np.cos(1.2))


@pytest.mark.parametrize("sides", [["right"], ["left", "right"]])
def test_an_inspection_brings_the_centre_up_in_front_and_turns_it(sides):
    place = _pose(-0.3, [-0.15, -0.35, 0.8])
    wrist = np.eye(4)
    wrist[:3, 3] = [0.0, 0.06, 0.0]
    box = _box() + np.array([0.01, 0.0, 0.05])
    centre = box.mean(0)
    distal = np.array([0.0, 1.0, 0.0])
    lifted, tilted = inspect_poses(place, wrist, distal, box, sides, 0.75, 0.4, 0.2, 0.9)
    world = box @ lifted[:3, :3].T + lifted[:3, 3]
    assert np.allclose(world.mean(0)[[0, 2]], [-0.1, 1.15]) and world[:, 1].max() == pytest.approx(-0.2)
    assert np.allclose(lifted[:3, :3], place[:3, :3])
    turn = 0.9 if len(sides) == 1 else TWO_HAND_SHARE * 0.9
    assert _angle(lifted[:3, :3], tilted[:3, :3]) == pytest.approx(turn)
    fixed = wrist[:3, 3] if len(sides) == 1 else centre  # one hand: about the wrist; two: about the centre
    assert np.allclose(lifted[:3, :3] @ fixed + lifted[:3, 3], tilted[:3, :3] @ fixed + tilted[:3, 3])
    if len(sides) == 2:  # tipped about the across-body axis: that axis does not move
        assert np.allclose(tilted[:3, :3] @ np.linalg.solve(lifted[:3, :3], [1.0, 0.0, 0.0]), [1.0, 0.0, 0.0])


def test_jobs_draw_their_use_on_their_own_and_configs_are_checked():
    base = SynthConfig(sequences=40, subjects=2, objects=("random_001", "box_large"), test_objects=())
    used = dataclasses.replace(base, use_motions=(("pour", 0.3), ("inspect", 0.3)))
    a, b = plan(base), plan(used)
    assert [(j.sequence_id, j.sides, j.grasp_type) for j in a] == [(j.sequence_id, j.sides, j.grasp_type) for j in b]
    assert {j.use_motion for j in a} == {""} and {j.use_motion for j in b} == {"pour", "inspect", ""}
    assert base.digest() != used.digest()
    with pytest.raises(SynthConfigError, match="use_motions: unknown kind 'juggle'"):
        validate(dataclasses.replace(base, use_motions=(("juggle", 0.1),)))
    with pytest.raises(SynthConfigError, match="use_motions: the shares"):
        validate(dataclasses.replace(base, use_motions=(("pour", 0.6), ("inspect", 0.6))))
