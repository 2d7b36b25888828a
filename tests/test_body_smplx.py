"""SMPL-X backend on its FORMAT FIXTURE (a structurally valid file the tests build; not SMPL-X data)."""

import numpy as np
import pytest
import torch

from grip.body.smplx_backend import SmplxBody, SmplxModelError, canonical_finger_joints
from tests.fixtures.smplx_format_fixture import fixture_with_array


def test_zero_pose_reproduces_the_rest_joints(smplx_body):
    betas = torch.linspace(-1, 1, smplx_body.shape_dim, dtype=torch.float64)
    transl = torch.tensor([[0.1, -0.2, 0.3]], dtype=torch.float64)
    out = smplx_body.forward(betas, smplx_body.identity_rotations(1), transl)
    v_shaped = smplx_body.v_template + smplx_body.shapedirs @ betas
    assert torch.allclose(out.joints[0], smplx_body.J_regressor @ v_shaped + transl, atol=1e-6)
    assert torch.allclose(out.vertices[0], v_shaped + transl, atol=1e-6)


def test_pose_correctives_are_applied_by_the_fast_path(smplx_body):
    from tests.conftest import random_rotations

    rot = random_rotations(smplx_body, 2, seed=9)
    assert float(smplx_body.posedirs.abs().max()) > 0
    pose = smplx_body.hand_poser().pose(rot, torch.zeros(2, 3, dtype=torch.float64))
    full = smplx_body.forward(smplx_body.default_shape(), rot, torch.zeros(2, 3, dtype=torch.float64))
    ids = np.stack([h.sample_vertices for h in smplx_body.hands])
    assert torch.allclose(pose.samples, full.vertices[:, ids], atol=1e-6)


def test_canonical_finger_order_maps_smplx_joint_order():
    # SMPL-X: 25 index1 .. 36 ring3, 37-39 thumb; canonical: thumb, index, middle, ring, pinky
    assert canonical_finger_joints("left").tolist() == [37, 38, 39, 25, 26, 27, 28, 29, 30, 34, 35, 36, 31, 32, 33]
    assert canonical_finger_joints("right").tolist()[:3] == [52, 53, 54]


def test_mean_hand_comes_from_the_file(smplx_body, smplx_dir):
    from grip.geometry.rotations import axis_angle_to_matrix

    with np.load(smplx_dir / "SMPLX_NEUTRAL.npz", allow_pickle=False) as data:
        mean_left = torch.tensor(data["hands_meanl"]).reshape(15, 3)
    order = torch.tensor(canonical_finger_joints("left") - 25)
    assert torch.allclose(smplx_body.mean_hand()[0], axis_angle_to_matrix(mean_left[order]), atol=1e-12)


def test_missing_folder_says_what_to_download(tmp_path):
    with pytest.raises(SmplxModelError, match=r"smpl-x\.is\.tue\.mpg\.de") as err:
        SmplxBody(tmp_path / "nowhere")
    assert "nowhere" in str(err.value) and "smplx_dir" in str(err.value)


def test_no_folder_configured(monkeypatch):
    monkeypatch.delenv("GRIP_SMPLX_DIR", raising=False)
    with pytest.raises(SmplxModelError, match="No SMPL-X model folder configured"):
        SmplxBody(None)


def test_missing_gender_file(smplx_dir):
    with pytest.raises(SmplxModelError, match=r"SMPLX_FEMALE\.npz not found"):
        SmplxBody(smplx_dir, gender="female")


def test_pkl_model_is_refused_with_the_npz_hint(tmp_path):
    (tmp_path / "SMPLX_NEUTRAL.pkl").write_bytes(b"\x80\x04not really")
    with pytest.raises(SmplxModelError, match=r"\.pkl.*npz version"):
        SmplxBody(tmp_path)


def test_pickled_payload_is_never_executed(tmp_path, smplx_dir):
    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            import pathlib

            return (pathlib.Path.touch, (marker,))

    bad = fixture_with_array(
        smplx_dir / "SMPLX_NEUTRAL.npz",
        tmp_path / "m" / "SMPLX_NEUTRAL.npz",
        "v_template",
        np.array([Evil()], dtype=object),
    )
    with pytest.raises(SmplxModelError, match="'v_template' is a pickled object array"):
        SmplxBody(bad.parent)
    assert not marker.exists()


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("J_regressor", None, "field 'J_regressor' is missing"),
        ("weights", np.ones((13718, 54)), "field 'weights' has shape"),
        ("weights", np.full((13718, 55), 0.5), "'weights' rows do not sum to 1"),
        ("kintree_table", np.vstack([np.arange(55), np.arange(55)]), "'kintree_table' is not a tree"),
    ],
)
def test_malformed_model_fields_are_named(tmp_path, smplx_dir, key, value, message):
    bad = fixture_with_array(smplx_dir / "SMPLX_NEUTRAL.npz", tmp_path / "SMPLX_NEUTRAL.npz", key, value)
    with pytest.raises(SmplxModelError, match=message) as err:
        SmplxBody(tmp_path)
    assert str(bad) in str(err.value)


def test_corrupt_file_is_named(tmp_path):
    (tmp_path / "SMPLX_NEUTRAL.npz").write_bytes(b"garbage" * 10)
    with pytest.raises(SmplxModelError, match="not a readable npz"):
        SmplxBody(tmp_path)
