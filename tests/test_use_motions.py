"""Use motions (grip.synth.use): the object poses of a pour and an inspection, checked geometrically."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from grip.body import HANDS, load_body_model
from grip.data.sequence import PHASES, read_sequence
from grip.synth.config import SynthConfig, SynthConfigError, plan, validate
from grip.synth.engine import generate
from grip.synth.gates import check_sequence
from grip.synth.use import (
    TWO_HAND_SHARE,
    about,
    axis_rotation,
    inspect_poses,
    pass_pose,
    placed_pose,
    pour_poses,
    shape_axis,
    turn_wrists,
)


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


@settings(max_examples=20, deadline=None)
@given(st.floats(-0.4, 0.4).filter(lambda a: abs(a) > 0.01), st.integers(1, 3))
def test_each_turn_step_turns_the_object_about_its_vertical_through_its_centre(step, steps):
    box = _box() + np.array([0.01, 0.02, 0.05])
    wrist = _pose(0.7, [0.0, 0.09, 0.04])
    wrists = turn_wrists(box, wrist, step, steps)
    assert len(wrists) == steps + 1 and np.allclose(wrists[0], wrist)
    centre = box.mean(0)
    for k, turned in enumerate(wrists):
        move = wrist @ np.linalg.inv(turned)  # the object's motion in its own frame, the hand held still
        assert np.allclose(move[:3, :3] @ centre + move[:3, 3], centre)  # about the centre
        assert np.allclose(move[:3, :3] @ [0.0, 0.0, 1.0], [0.0, 0.0, 1.0])  # about the vertical
        assert _angle(np.eye(3), move[:3, :3]) == pytest.approx(abs(k * step), abs=1e-9)


def _right_hand_run(out, use: str, sequences: int, adjustment: str = "") -> dict:
    """``grip synth`` of toy_cube, right hand, every job asking for the use motion ``use`` (and the finger
    ``adjustment`` if given); returns the card."""
    config = SynthConfig(
        name=use,
        seed=7,
        sequences=sequences,
        subjects=1,
        objects=("toy_cube",),
        test_objects=(),
        validation_objects=(),
        left_share=0.0,
        bimanual_small_share=0.0,
        use_motions=((use, 1.0),),
        finger_adjustments=((adjustment, 1.0),) if adjustment else (),
        workers=1,
        card_examples=0,
    )
    return generate(config, out, progress=False)


@pytest.mark.slow  # refits the fingers at every step of three turns (about 30 s)
def test_an_in_hand_turn_turns_the_object_in_the_hand_and_sets_it_down_flat(tmp_path):
    card = _right_hand_run(tmp_path, "turn", 3)
    assert card["use_motions"]["turn"]["written"] >= 1, card["failed_sequences"]
    body = load_body_model("anny", dtype=torch.float64)
    for path in sorted((tmp_path / "sequences").rglob("*.h5")):
        seq = read_sequence(path)
        done, _, rest = seq.provenance["in_hand_turn"].partition(" x ")
        step = float(rest.split(" rad")[0])
        poser = body.hand_poser(torch.as_tensor(seq.shape, dtype=torch.float64))
        with torch.no_grad():
            pose = poser.pose(seq.joint_rotations(torch.float64), torch.as_tensor(seq.root_transl))
        wrist = pose.wrist_frames[:, HANDS.index("right")].numpy()  # (T, 4, 4)
        held = np.flatnonzero(seq.phase == PHASES.index("manipulation"))
        relative = [wrist[t, :3, :3].T @ seq.object_rotation[t] for t in (held[0], held[-1])]
        assert _angle(*relative) == pytest.approx(abs(int(done) * step), abs=0.02)  # turned in the hand
        assert np.allclose(seq.object_rotation[-1][:, 2], [0.0, 0.0, 1.0], atol=0.02)  # set down upright
        lifted = seq.provenance.get("finger_adjustment", "").startswith("lift")
        reading = check_sequence(seq, path.parent / seq.object_mesh)
        assert reading.ok and reading.adjusted_checked >= 1 + lifted, reading.failures  # the second grasp, the lift


@settings(max_examples=25, deadline=None)
@given(st.floats(0.1, 0.35), st.floats(-np.pi, 0.0), st.floats(-0.8, 0.8))
def test_a_placement_moves_the_centre_across_the_table_and_turns_it_upright(distance, heading, turn):
    box = _box() + np.array([0.02, 0.0, 0.05])
    place = _pose(0.3, [-0.2, -0.35, 0.8])
    moved = placed_pose(place, box, distance, heading, turn)
    centre = lambda pose: pose[:3, :3] @ box.mean(0) + pose[:3, 3]  # noqa: E731
    expected = distance * np.array([np.cos(heading), np.sin(heading), 0.0])
    np.testing.assert_allclose(centre(moved) - centre(place), expected, atol=1e-12)
    np.testing.assert_allclose(moved[:3, 2], place[:3, 2], atol=1e-12)  # still upright: it rests as before
    assert _angle(place[:3, :3], moved[:3, :3]) == pytest.approx(abs(turn), abs=1e-6)


def test_a_pass_holds_the_centre_out_in_front_of_the_chest():
    box = _box() + np.array([0.0, 0.01, 0.05])
    place = _pose(-0.5, [0.2, -0.33, 0.78])
    held = pass_pose(place, box, 0.75, 0.3, 0.5)
    centre = held[:3, :3] @ box.mean(0) + held[:3, 3]
    before = place[:3, :3] @ box.mean(0) + place[:3, 3]
    np.testing.assert_allclose(centre, [0.25 * before[0], -0.5, 1.05], atol=1e-12)
    np.testing.assert_allclose(held[:3, :3], place[:3, :3])


@pytest.mark.slow  # two grasps per sequence (about 35 s)
def test_a_regrasp_puts_the_object_down_and_takes_it_up_again_with_another_grasp(tmp_path):
    card = _right_hand_run(tmp_path, "regrasp", 2, adjustment="lift")
    written = card["use_motions"]["regrasp"]["written"]
    assert written >= 1, card["failed_sequences"]
    assert card["moved_without_contact_frames"] == 0
    assert card["finger_adjustments"]["lift"]["with_adjustment"] >= 1  # laid on the first carry (where one fits)
    assert sum(card["grasp_types"]["power"]["measured_hands"].values()) == 2 * written  # both grasps read
    for path in sorted((tmp_path / "sequences").rglob("*.h5")):
        seq = read_sequence(path)
        held = seq.phase == PHASES.index("manipulation")
        runs = np.flatnonzero(np.diff(held.astype(int)) == 1)
        assert len(runs) == 2  # two holds
        junction = int(seq.provenance["second_grasp_frame"])
        between = slice(np.flatnonzero(held[:junction])[-1] + 1, runs[1] + 1)
        still = seq.object_transl[between]
        np.testing.assert_allclose(still, np.broadcast_to(still[0], still.shape), atol=1e-9)  # resting, untouched
        first, second = seq.hands_gt[runs[0] + 1], seq.hands_gt[runs[1] + 1]
        assert np.abs(first - second).max() > 0.02  # another grasp
        lifted = seq.provenance.get("finger_adjustment", "").startswith("lift")
        reading = check_sequence(seq, path.parent / seq.object_mesh)
        assert reading.ok and reading.adjusted_checked >= 1 + lifted, reading.failures  # the second grasp, the lift
