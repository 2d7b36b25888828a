"""6D / matrix / axis-angle conversions: round trips (hypothesis) and geometric truths."""

import math

import numpy as np
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from grip.geometry import rotations as R  # noqa: N812

finite = st.floats(-1.0, 1.0, allow_nan=False, width=64)
rotvecs = arrays(np.float64, (3,), elements=st.floats(-3.0, 3.0, allow_nan=False, width=64))


def _is_rotation(m: torch.Tensor) -> bool:
    eye = torch.eye(3, dtype=m.dtype)
    return bool(torch.allclose(m.transpose(-1, -2) @ m, eye, atol=1e-9)) and abs(float(torch.det(m)) - 1) < 1e-9


@settings(max_examples=200, deadline=None)
@given(rotvecs)
def test_axis_angle_matrix_round_trip(v):
    rotvec = torch.tensor(v)
    if float(rotvec.norm()) > math.pi - 1e-3:  # beyond pi the axis-angle is not unique
        rotvec = rotvec * ((math.pi - 1e-3) / float(rotvec.norm()))
    m = R.axis_angle_to_matrix(rotvec)
    assert _is_rotation(m)
    assert torch.allclose(R.matrix_to_axis_angle(m), rotvec, atol=1e-7)


@settings(max_examples=200, deadline=None)
@given(rotvecs)
def test_matrix_6d_round_trip(v):
    m = R.axis_angle_to_matrix(torch.tensor(v))
    r6 = R.matrix_to_6d(m)
    assert r6.shape == (6,)
    assert torch.allclose(R.sixd_to_matrix(r6), m, atol=1e-10)


@settings(max_examples=200, deadline=None)
@given(arrays(np.float64, (6,), elements=finite))
def test_any_6d_decodes_to_a_rotation_keeping_the_first_column_direction(v):
    r6 = torch.tensor(v)
    a, b = r6[:3], r6[3:]
    if float(a.norm()) < 1e-3 or float(torch.linalg.cross(a, b).norm()) < 1e-3 * float(a.norm() * b.norm() + 1e-12):
        return  # degenerate input: the two columns do not span a plane
    m = R.sixd_to_matrix(r6)
    assert _is_rotation(m)
    assert torch.allclose(m[:, 0], a / a.norm(), atol=1e-9)


def test_6d_convention_is_first_two_columns():
    m = R.axis_angle_to_matrix(torch.tensor([0.3, -0.2, 0.9], dtype=torch.float64))
    assert torch.equal(R.matrix_to_6d(m), torch.cat([m[:, 0], m[:, 1]]))


def test_quarter_turn_about_z_maps_x_to_y():
    m = R.axis_angle_to_matrix(torch.tensor([0.0, 0.0, math.pi / 2], dtype=torch.float64))
    assert torch.allclose(
        m @ torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64),
        torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64),
        atol=1e-12,
    )


def test_batched_shapes_and_geodesic_angle():
    v = torch.randn(4, 2, 15, 3, dtype=torch.float64) * 0.5
    m = R.axis_angle_to_matrix(v)
    assert m.shape == (4, 2, 15, 3, 3)
    assert R.matrix_to_6d(m).shape == (4, 2, 15, 6)
    angle = R.geodesic_angle(m, torch.eye(3, dtype=torch.float64).expand_as(m))
    assert torch.allclose(angle, v.norm(dim=-1), atol=1e-7)


def test_skew_is_the_cross_product():
    from grip.geometry.rotations import skew

    v, w = torch.randn(5, 3, dtype=torch.float64), torch.randn(5, 3, dtype=torch.float64)
    assert torch.allclose((skew(v) @ w[..., None])[..., 0], torch.linalg.cross(v, w))
    assert torch.allclose(skew(v).transpose(-1, -2), -skew(v))
