"""Finger adjustments while held (grip.synth.adjust) and the gate frames that find them in a file."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from grip.synth.adjust import (
    ADJUSTMENTS,
    JOINT_SCALE,
    FingerAdjustment,
    apply_adjustment,
    draw_adjustment,
    profile,
    spare_fingers,
)
from grip.synth.config import SynthConfig, SynthConfigError, draw_share, plan, validate
from grip.synth.gates import FINGER_CHANGE, finger_change_frames
from grip.synth.grasp import GraspCandidate

ALL = np.ones(5, bool)


def test_spare_fingers_are_those_the_type_can_do_without():
    # power: thumb + 2 others; with four others touching, any of them may lift, the thumb never
    assert spare_fingers("power", ALL, True, 2) == [1, 2, 3, 4]
    assert spare_fingers("power", [True, True, True, False, False], True, 2) == []
    # flat: palm + 3 others, thumb free: the thumb and any one of four
    assert spare_fingers("flat", ALL, True, 2) == [0, 1, 2, 3, 4]
    assert spare_fingers("flat", [False, True, True, True, False], True, 2) == []
    # precision: thumb + index, middle optional
    assert spare_fingers("precision", [True, True, True, False, False], False, 2) == [2]


def _adjustment(cycles: int, start: int = 10, length: int = 40) -> FingerAdjustment:
    return FingerAdjustment("lift", "right", (3,), 0.5, start, length, cycles)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 3), st.integers(0, 20), st.integers(0, 40))
def test_a_profile_leaves_and_returns_to_the_grasp_once_per_cycle(cycles, start, extra):
    length = 12 * cycles + extra  # at least 12 frames a cycle
    share = profile(_adjustment(cycles, start, length), start + length + 10)
    assert np.all(share[:start] == 0) and np.all(share[start + length :] == 0)
    assert share.min() >= 0 and share.max() == pytest.approx(1.0)
    away = share > 0.5
    assert int(np.sum(np.diff(away.astype(int)) == 1)) == cycles  # one excursion per cycle
    assert np.abs(np.diff(share)).max() < 6.0 / (length / cycles)  # smooth: min-jerk ramps, no jump


def test_only_the_chosen_fingers_open_by_the_amount_and_never_past_their_limit():
    rng = np.random.default_rng(0)
    angles = rng.uniform(0.2, 1.0, (60, 2, 15, 3))
    adj = _adjustment(1)
    limits = np.stack([np.full((2, 15, 3), -0.1), np.full((2, 15, 3), 2.0)], -1)
    limits[1, 11, 0, 0] = 0.5  # the ring's distal joint (index 3 * 3 + 2) cannot open far
    out = apply_adjustment(angles, adj, limits)
    changed = np.argwhere(np.abs(out - angles) > 0)
    assert set(map(tuple, changed[:, 1:])) <= {(1, 9, 0), (1, 10, 0), (1, 11, 0)}
    peak = int(np.argmax(profile(adj, 60)))
    for k, scale in enumerate(JOINT_SCALE[:2]):
        assert out[peak, 1, 9 + k, 0] == pytest.approx(max(angles[peak, 1, 9 + k, 0] - 0.5 * scale, -0.1))
    assert np.all(out[:, 1, 11, 0] >= np.minimum(angles[:, 1, 11, 0], 0.5))
    # a slide spreads the knuckle only, either way, within its limits
    slide = FingerAdjustment("slide", "left", (2,), -0.2, 10, 40, 1, axis=2)
    limits[0, 6, 2, 0] = angles[:, 0, 6, 2].min() - 0.05
    out = apply_adjustment(angles, slide, limits)
    changed = np.argwhere(np.abs(out - angles) > 0)
    assert set(map(tuple, changed[:, 1:])) == {(0, 6, 2)}
    expected = np.maximum(
        angles[:, 0, 6, 2] - 0.2 * profile(slide, 60), np.minimum(angles[:, 0, 6, 2], limits[0, 6, 2, 0])
    )
    np.testing.assert_allclose(out[:, 0, 6, 2], expected)


def _grasp(side: str, pads, kind: str = "power") -> GraspCandidate:
    return GraspCandidate(side, np.eye(4), np.zeros((15, 3)), fingers_in_contact=np.asarray(pads), kind=kind)


def test_a_drawn_adjustment_stays_inside_its_window_on_a_spare_finger():
    grasps = {"right": _grasp("right", ALL), "left": _grasp("left", [True, True, True, False, False])}
    for seed in range(20):
        for name in ADJUSTMENTS:
            adj = draw_adjustment(name, grasps, (30, 80), 30.0, 2, np.random.default_rng(seed))
            assert adj.side == "right" and adj.start >= 30 and adj.start + adj.length - 1 <= 80
            low, high = ADJUSTMENTS[name][0]
            assert low <= abs(adj.amount) <= high and adj.cycles == ADJUSTMENTS[name][1]
            if name == "loosen":  # as many spare fingers as can leave together, little finger first
                assert adj.fingers == (3, 4)
            elif name == "slide":  # a knuckle's spread, either way
                assert adj.axis == 2 and set(adj.fingers) <= {1, 2, 3, 4} and low <= abs(adj.amount) <= high
            else:
                assert set(adj.fingers) <= {1, 2, 3, 4} and len(adj.fingers) == 1
    assert draw_adjustment("lift", grasps, (30, 40), 30.0, 2, np.random.default_rng(0)) is None  # 0.37 s
    assert draw_adjustment("lift", {"left": grasps["left"]}, (30, 80), 30.0, 2, np.random.default_rng(0)) is None


def test_the_gates_find_one_frame_per_change_and_none_in_a_static_hold():
    T = 90
    hands = np.zeros((T, 2, 15, 3))
    held = np.arange(20, 80)
    seq = SimpleNamespace(hands_gt=hands)
    assert len(finger_change_frames(seq, held, [0, 1])) == 0
    adj = FingerAdjustment("tap", "right", (2,), 0.3, 30, 40, 2)
    hands[:, 1, 6:9, 0] = -0.3 * profile(adj, T)[:, None]
    frames = finger_change_frames(seq, held, [1])
    assert len(frames) == 2 and all(30 <= f < 70 for f in frames)
    assert np.allclose(np.abs(hands[frames, 1, 6, 0]), 0.3)  # the peaks
    assert len(finger_change_frames(seq, held, [0])) == 0  # the other hand did not move
    hands[:, 1, 6:9, 0] *= FINGER_CHANGE / 0.31  # under the threshold: no change
    assert len(finger_change_frames(seq, held, [1])) == 0


def test_jobs_draw_their_adjustment_on_their_own_and_configs_are_checked():
    base = SynthConfig(sequences=40, subjects=2, objects=("random_001", "box_large"), test_objects=())
    typed = dataclasses.replace(base, finger_adjustments=(("lift", 0.5), ("loosen", 0.25)))
    a, b = plan(base), plan(typed)
    assert [j.finger_adjustment for j in a] == [""] * 40
    assert [(j.sequence_id, j.sides, j.grasp_type) for j in a] == [(j.sequence_id, j.sides, j.grasp_type) for j in b]
    kinds = [j.finger_adjustment for j in b]
    assert {"lift", "loosen", ""} == set(kinds) and kinds.count("lift") > kinds.count("loosen")
    assert base.digest() != typed.digest()
    assert draw_share({}, np.random.default_rng(0)) == ""
    for bad, match in (
        ((("squeeze", 0.2),), "unknown kind 'squeeze'"),
        ((("lift", 0.7), ("tap", 0.5)), "add up to <= 1"),
        ((("lift", -0.1),), r"finger_adjustments\.lift"),
    ):
        with pytest.raises(SynthConfigError, match=match):
            validate(dataclasses.replace(base, finger_adjustments=bad))
