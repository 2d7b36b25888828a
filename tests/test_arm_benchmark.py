"""The arm-denoising benchmark's scores against geometric truths, and its before / after bookkeeping."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from grip.demo import make_demo_sequence
from grip.evaluate.arms import arm_benchmark, arm_errors, arm_table, perturbed_arms, smoothed_arms
from grip.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle

N_FRAMES = 12


@pytest.fixture(scope="module")
def seq(anny):
    return make_demo_sequence(anny, n_frames=N_FRAMES)[0]


def _rotated(seq, joint: int, angle: float):
    """A copy whose ``joint`` (index into the body's joints) is turned by ``angle`` rad about a fixed axis."""
    pose = seq.pose.copy()
    turn = axis_angle_to_matrix(torch.tensor([0.0, 0.0, angle], dtype=torch.float64))
    rot = axis_angle_to_matrix(torch.as_tensor(pose[:, joint - 1]))
    pose[:, joint - 1] = matrix_to_axis_angle(turn @ rot).numpy()
    return dataclasses.replace(seq, pose=pose)


def test_errors_are_zero_on_the_truth_and_exact_for_a_turned_elbow(anny, seq):
    assert arm_errors(anny, seq, seq) == {"shoulder_deg": 0.0, "elbow_deg": 0.0, "wrist_mm": 0.0, "frames": N_FRAMES}
    arm, angle = anny.arm_joints("left"), 0.2
    turned = arm_errors(anny, _rotated(seq, arm.elbow, angle), seq)
    assert turned["shoulder_deg"] == pytest.approx(0.0, abs=1e-9)
    assert turned["elbow_deg"] == pytest.approx(np.degrees(angle) / 2, rel=1e-6)  # one of the two elbows
    # the turn is about the z axis of the frame the elbow's rotation acts in: the wrist moves by the chord
    # 2 sin(angle / 2) times the part of elbow -> wrist (in that frame) off the axis, on one of the two arms
    rot = seq.joint_rotations(anny.dtype)
    frames = anny.rig(torch.as_tensor(seq.shape, dtype=anny.dtype)).forward(
        rot, torch.as_tensor(seq.root_transl, dtype=anny.dtype)
    )
    local = axis_angle_to_matrix(torch.as_tensor(seq.pose[:, arm.elbow - 1]))
    parent = frames[:, arm.elbow, :3, :3] @ local.transpose(-1, -2)  # the frame the turn acts in
    forearm = parent.transpose(-1, -2) @ (frames[:, arm.wrist, :3, 3] - frames[:, arm.elbow, :3, 3])[..., None]
    chord = 2 * np.sin(angle / 2) * forearm[:, :2, 0].norm(dim=-1)
    assert turned["wrist_mm"] == pytest.approx(1000 * float(chord.mean()) / 2, rel=1e-6)


def test_the_benchmark_scores_the_input_and_every_refiner(anny, seq):
    truth, same = (lambda noisy, distance: seq), (lambda noisy, distance: noisy)
    bench = arm_benchmark(anny, [(seq, None)], {"truth": truth, "same": same}, scales=(1.0,), translations=(0.01,))
    assert list(bench) == ["arms 1x (0.01 / 0.03 rad)", "hand translation 0.01 m"]
    for row in bench.values():
        assert row["truth"]["shoulder_deg"] == row["truth"]["elbow_deg"] == row["truth"]["wrist_mm"] == 0.0
        assert row["same"] == row["input"] and row["input"]["wrist_mm"] > 1.0
    arms = bench["arms 1x (0.01 / 0.03 rad)"]["input"]
    # Gaussian axis-angle noise of std s: the mean angle is s * sqrt(8 / pi) (Maxwell), 24 samples each
    assert arms["elbow_deg"] == pytest.approx(np.degrees(0.03) * np.sqrt(8 / np.pi), rel=0.3)
    assert bench["hand translation 0.01 m"]["input"]["elbow_deg"] == pytest.approx(0.0, abs=1e-9)
    table = arm_table(bench)
    assert table.count("| arms 1x") == 3 and "| truth |" in table
    with pytest.raises(ValueError, match="'arm' or 'translation'"):
        perturbed_arms(anny, seq, "wrist", 1.0, np.random.default_rng(0))


def test_the_moving_average_keeps_constant_arms_and_lowers_white_noise(anny, seq):
    still = dataclasses.replace(seq, pose=np.broadcast_to(seq.pose[:1], seq.pose.shape).copy())
    assert arm_errors(anny, smoothed_arms(anny, still), still)["elbow_deg"] == pytest.approx(0.0, abs=1e-6)
    noisy = perturbed_arms(anny, still, "arm", 2.0, np.random.default_rng(1))
    before, after = arm_errors(anny, noisy, still), arm_errors(anny, smoothed_arms(anny, noisy), still)
    assert after["elbow_deg"] < 0.7 * before["elbow_deg"]  # about 1 / sqrt(5) of it inside, more at the edges
