"""Units and up axis in the adapters' common path: a known metres / z-up sequence written as millimetres (or
centimetres) and y-up is warned about with the fix, and ``--units`` / ``--up-axis`` give it back."""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
import pytest
import roma
import torch

from grip.body.smplx_backend import SmplxModelError
from grip.cli import main
from grip.data.adapters import GenericAdapter
from grip.data.adapters.base import SmplxModelInfo
from grip.data.adapters.units import frame_warnings, to_metres_z_up
from grip.data.sequence import Sequence, read_sequence
from grip.demo import make_demo_sequence
from tests.adapters.formats import write_box_ply, write_generic

Q_Y = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # y-up -> z-up: +90 degrees about x (written out here)
STAND = 0.85  # m: lifts the demo's root (at the origin) so that its feet are near the floor z = 0


def rotmat(rotvec: np.ndarray) -> np.ndarray:
    return roma.rotvec_to_rotmat(torch.as_tensor(rotvec, dtype=torch.float64)).numpy()


def rotvec(matrix: np.ndarray) -> np.ndarray:
    return roma.rotmat_to_rotvec(torch.as_tensor(matrix, dtype=torch.float64)).numpy()


@pytest.fixture(scope="module")
def known(anny) -> Sequence:
    """The demo reach-and-grasp (Anny, metres, z-up), standing on the floor z = 0."""
    seq, _, _ = make_demo_sequence(anny, n_frames=30)
    lift = np.array([0.0, 0.0, STAND])
    return dataclasses.replace(seq, root_transl=seq.root_transl + lift, object_transl=seq.object_transl + lift)


def as_source(seq: Sequence, scale: float, pivot: np.ndarray) -> dict:
    """Generic-format fields of ``seq`` in a y-up world, translations in units of ``1 / scale`` metres."""
    q_t = Q_Y.T
    return {
        "body_model": seq.body_model,
        "gender": seq.gender,
        "shape": seq.shape,
        "fps": seq.fps,
        "root_orient": rotvec(q_t @ rotmat(seq.root_orient)),
        "root_transl": ((seq.root_transl + pivot) @ q_t.T - pivot) / scale,
        "pose": seq.pose,
        "object_id": seq.object_id,
        "object_mesh": "box.ply",
        "object_rotation": q_t @ seq.object_rotation,
        "object_transl": seq.object_transl @ q_t.T / scale,
    }


def assert_same_motion(got: Sequence, want: Sequence) -> None:
    assert np.allclose(got.root_transl, want.root_transl, atol=1e-9)
    assert np.allclose(rotmat(got.root_orient), rotmat(want.root_orient), atol=1e-9)
    assert np.allclose(got.object_transl, want.object_transl, atol=1e-9)
    assert np.allclose(got.object_rotation, want.object_rotation, atol=1e-9)
    assert np.array_equal(got.pose, want.pose)


def test_plausible_data_gives_no_warning(known):
    assert frame_warnings(known) == []
    floating = dataclasses.replace(known, root_transl=known.root_transl - np.array([0, 0, STAND]))  # root at 0
    assert frame_warnings(floating) == []


def test_millimetres_and_y_up_are_warned_and_converted_back(known, tmp_path, caplog):
    write_box_ply(tmp_path / "data" / "box.ply")
    path = write_generic(tmp_path / "data" / "seq.npz", as_source(known, 0.001, np.zeros(3)))
    with caplog.at_level(logging.WARNING):
        GenericAdapter().read(path)
    text = caplog.text
    assert str(path) in text
    assert "millimetres" in text and "--units mm (source.units: mm)" in text
    assert "y-up" in text and "--up-axis y (source.up_axis: y)" in text
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        converted = GenericAdapter().read(path, units="mm", up_axis="y")
    assert caplog.text == ""
    assert_same_motion(converted, known)
    assert converted.provenance["source_units"] == "mm" and converted.provenance["source_up_axis"] == "y"


def test_centimetres_alone_are_warned(known):
    in_cm = dataclasses.replace(known, root_transl=known.root_transl * 100, object_transl=known.object_transl * 100)
    (warning,) = frame_warnings(in_cm)
    assert "centimetres" in warning and "--units cm" in warning
    assert_same_motion(to_metres_z_up(in_cm, units="cm"), known)


def test_ingest_flags_convert_every_sequence(known, tmp_path, caplog):
    write_box_ply(tmp_path / "data" / "box.ply")
    write_generic(tmp_path / "data" / "seq.npz", as_source(known, 0.001, np.zeros(3)))
    argv = ["ingest", "--adapter", "generic", "--root", str(tmp_path / "data"), "--out", str(tmp_path / "out")]
    with caplog.at_level(logging.WARNING):
        assert main([*argv, "--units", "mm", "--up-axis", "y"]) == 0
    assert "likely fix" not in caplog.text
    written = read_sequence(tmp_path / "out" / "seq.h5")  # float32 on disk
    assert np.allclose(written.root_transl, known.root_transl, atol=1e-6)
    assert np.allclose(written.object_transl, known.object_transl, atol=1e-6)
    assert np.allclose(rotmat(written.root_orient.astype(np.float64)), rotmat(known.root_orient), atol=1e-6)
    with pytest.raises(SystemExit):
        main([*argv, "--units", "km"])


def test_a_y_up_smplx_body_turns_about_its_rest_pelvis(smplx_dir, smplx_body, tmp_path, monkeypatch, caplog):
    """SMPL-X rotates about the pelvis: the converted joints (the body model's own forward kinematics) are the
    original ones, which a plain rotation of the translation would miss by (Q - I) pelvis."""
    rng = np.random.default_rng(3)
    n = 12
    yaw = np.stack([np.zeros(n), np.zeros(n), rng.uniform(-np.pi, np.pi, n)], axis=1)
    standing = rotvec(rotmat(yaw) @ Q_Y)  # SMPL-X's rest up is +y: Q_Y stands it along +z
    seq = Sequence(
        sequence_id="smplx_seq",
        body_model="smplx",
        shape=rng.normal(0, 1, 10),
        root_orient=standing,
        root_transl=np.column_stack([rng.normal(0, 0.3, (n, 2)), np.full(n, 0.9)]),
        pose=rng.uniform(-0.3, 0.3, (n, 54, 3)),
        fps=30.0,
        object_id="box",
        object_mesh="box.ply",
        object_mesh_sha256="",
        object_rotation=rotmat(rng.uniform(-1, 1, (n, 3))),
        object_transl=rng.normal(0, 0.3, (n, 3)) + np.array([0.4, 0.0, 0.8]),
    )
    pelvis = SmplxModelInfo.load(smplx_dir, "neutral").pelvis(seq.shape)
    assert np.linalg.norm((Q_Y - np.eye(3)) @ pelvis) > 0.05  # the pivot matters for this model

    def joints(s: Sequence) -> np.ndarray:
        rotations = s.joint_rotations(torch.float64)
        translation = torch.as_tensor(np.asarray(s.root_transl, dtype=np.float64))
        return smplx_body.forward(torch.as_tensor(s.shape), rotations, translation).joints.numpy()

    source = as_source(seq, 0.01, pelvis)
    in_metres = dataclasses.replace(seq, root_orient=source["root_orient"], root_transl=source["root_transl"] * 0.01)
    assert np.allclose(joints(in_metres), joints(seq) @ Q_Y, atol=1e-6)  # the source: the same body, world y-up
    write_box_ply(tmp_path / "box.ply")
    path = write_generic(tmp_path / "seq.npz", source)
    with caplog.at_level(logging.WARNING):
        GenericAdapter().read(path)
    assert "centimetres" in caplog.text and "--up-axis y" in caplog.text

    converted = GenericAdapter().read(path, units="cm", up_axis="y", smplx_dir=smplx_dir)
    assert np.allclose(joints(converted), joints(seq), atol=1e-6)  # the model file stores float32
    assert_same_motion(converted, seq)
    monkeypatch.delenv("GRIP_SMPLX_DIR", raising=False)
    with pytest.raises(SmplxModelError, match="No SMPL-X model folder"):
        GenericAdapter().read(path, units="cm", up_axis="y")
