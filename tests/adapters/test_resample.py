"""Resampling to 30 fps: decimation picks the right frames, interpolation hits source frames, slerp stays on SO(3)."""

from __future__ import annotations

import dataclasses

import numpy as np
import roma
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from grip.data.resample import (
    decimation_step,
    frame_positions,
    resample_sequence,
    sample_linear,
    sample_nearest,
    sample_rotmat,
    sample_rotvec,
)
from grip.data.sequence import Sequence, validate_sequence


def _rotmats(rng: np.random.Generator, *shape: int) -> np.ndarray:
    return roma.rotvec_to_rotmat(torch.as_tensor(rng.uniform(-2, 2, (*shape, 3)))).numpy()


def _sequence(n_frames: int, fps: float, seed: int = 0) -> Sequence:
    rng = np.random.default_rng(seed)
    return Sequence(
        sequence_id="s1/mug_drink_1",
        body_model="smplx",
        shape=rng.normal(size=10),
        root_orient=rng.uniform(-2, 2, (n_frames, 3)),
        root_transl=rng.normal(size=(n_frames, 3)),
        pose=rng.uniform(-1, 1, (n_frames, 54, 3)),
        fps=fps,
        object_id="mug",
        object_mesh="/tmp/mug.ply",
        object_mesh_sha256="0" * 16,
        object_rotation=_rotmats(rng, n_frames),
        object_transl=rng.normal(size=(n_frames, 3)),
        hands_gt=rng.uniform(-1, 1, (n_frames, 2, 15, 3)),
        contact=rng.uniform(size=(n_frames, 2)) > 0.5,
        phase=rng.integers(0, 6, n_frames).astype(np.int8),
    )


def _orthonormal_error(r: np.ndarray) -> float:
    return float(max(np.abs(r @ np.swapaxes(r, -1, -2) - np.eye(3)).max(), np.abs(np.linalg.det(r) - 1).max()))


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 130), st.integers(1, 8), st.integers(0, 2**16))
def test_decimation_keeps_every_nth_frame_from_zero(n_frames, step, seed):
    seq = _sequence(n_frames, 30.0 * step, seed)
    out = resample_sequence(seq)
    keep = np.arange(0, n_frames, step)
    assert decimation_step(30.0 * step) == step
    assert out.fps == 30.0 and out.n_frames == len(keep) == -(-n_frames // step)
    for name in (
        "root_orient",
        "root_transl",
        "pose",
        "object_rotation",
        "object_transl",
        "hands_gt",
        "contact",
        "phase",
    ):
        assert np.array_equal(getattr(out, name), getattr(seq, name)[keep]), name  # exactly, not approximately
    validate_sequence(out)


def test_grab_rate_keeps_frames_0_4_8():
    assert frame_positions(10, 120.0).tolist() == [0.0, 4.0, 8.0]
    assert decimation_step(120.0) == 4 and decimation_step(25.0) is None and decimation_step(15.0) is None


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 90), st.floats(5.0, 240.0), st.floats(10.0, 60.0))
def test_positions_cover_the_source_without_extrapolating(n_frames, fps_in, fps_out):
    positions = frame_positions(n_frames, fps_in, fps_out)
    assert positions[0] == 0 and (positions <= n_frames - 1).all() and (np.diff(positions) > 0).all()
    # the next target frame would lie past the last source frame
    assert len(positions) * fps_in / fps_out > n_frames - 1 - 1e-6


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 40), st.integers(0, 2**16))
def test_interpolation_at_source_frame_times_reproduces_the_source(n_frames, seed):
    rng = np.random.default_rng(seed)
    rotvec = rng.uniform(-3, 3, (n_frames, 4, 3))
    rotmat = _rotmats(rng, n_frames, 2)
    values = rng.normal(size=(n_frames, 5))
    at = np.arange(n_frames, dtype=np.float64)
    assert np.array_equal(sample_rotvec(rotvec, at), rotvec)
    assert np.array_equal(sample_rotmat(rotmat, at), rotmat)
    assert np.array_equal(sample_linear(values, at), values)
    assert np.array_equal(sample_nearest(values, at), values)


@settings(max_examples=100, deadline=None)
@given(st.integers(2, 60), st.integers(0, 2**16))
def test_non_integer_rate_hits_the_source_where_frames_coincide(n_frames, seed):
    seq = _sequence(n_frames, 25.0, seed)  # 25 -> 30 fps: output frame 6k is source frame 5k
    out = resample_sequence(seq)
    assert out.n_frames == int(np.floor((n_frames - 1) * 30 / 25 + 1e-9)) + 1
    k = np.arange(0, out.n_frames, 6)
    src = k * 5 // 6
    for name in ("root_orient", "pose", "hands_gt", "root_transl", "object_transl", "object_rotation"):
        assert np.allclose(getattr(out, name)[k], getattr(seq, name)[src], atol=1e-12), name
    validate_sequence(out)


@settings(max_examples=200, deadline=None)
@given(st.integers(2, 20), st.integers(0, 2**16), st.lists(st.floats(0, 1), min_size=1, max_size=30))
def test_slerp_stays_on_the_rotation_manifold(n_frames, seed, fractions):
    rng = np.random.default_rng(seed)
    positions = np.asarray(fractions) * (n_frames - 1)
    rotmat = _rotmats(rng, n_frames, 3)
    out = sample_rotmat(rotmat, positions)
    assert out.shape == (len(positions), 3, 3, 3) and _orthonormal_error(out) < 1e-9
    rotvec = rng.uniform(-3.1, 3.1, (n_frames, 7, 3))
    back = roma.rotvec_to_rotmat(torch.as_tensor(sample_rotvec(rotvec, positions))).numpy()
    assert _orthonormal_error(back) < 1e-9


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**16), st.floats(0, 1))
def test_slerp_is_quaternion_slerp_along_the_shortest_arc(seed, w):
    rng = np.random.default_rng(seed)
    pair = _rotmats(rng, 2)
    ours = sample_rotmat(pair, np.array([w]))[0]
    q = roma.rotmat_to_unitquat(torch.as_tensor(pair))
    ref = roma.unitquat_to_rotmat(roma.unitquat_slerp(q[:1], q[1:], torch.tensor([w], dtype=torch.float64)))[0, 0]
    assert np.allclose(ours, ref.numpy(), atol=1e-7)
    # constant angular speed along the geodesic
    total = roma.rotmat_geodesic_distance(torch.as_tensor(pair[0]), torch.as_tensor(pair[1]))
    part = roma.rotmat_geodesic_distance(torch.as_tensor(pair[0]), torch.as_tensor(ours))
    assert abs(float(part) - w * float(total)) < 1e-7


def test_linear_interpolation_between_frames():
    values = np.array([[0.0, 10.0], [1.0, 20.0], [3.0, 0.0]])
    assert np.allclose(sample_linear(values, np.array([0.5, 1.25, 2.0])), [[0.5, 15.0], [1.5, 15.0], [3.0, 0.0]])
    labels = np.array([0, 1, 2])
    assert sample_nearest(labels, np.array([0.4, 0.6, 1.5, 2.0])).tolist() == [0, 1, 2, 2]


def test_same_rate_is_an_unchanged_copy():
    seq = _sequence(7, 30.0)
    out = resample_sequence(seq)
    assert out is not seq and out.n_frames == 7 and "source_fps" not in out.provenance
    assert np.array_equal(out.pose, seq.pose)


def test_upsampling_interpolates_and_records_the_source_rate():
    seq = dataclasses.replace(_sequence(5, 15.0), contact=None, phase=None, hands_gt=None)
    out = resample_sequence(seq)
    assert out.n_frames == 9 and out.provenance["source_fps"] == "15"
    mid = out.root_transl[1]
    assert np.allclose(mid, 0.5 * (seq.root_transl[0] + seq.root_transl[1]))
    validate_sequence(out)
