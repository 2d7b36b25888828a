"""Retargeting an SMPL-X sequence onto Anny and the fingers back (``grip.retarget``), on the SMPL-X FORMAT FIXTURE.

References independent of the code under test: wrists and fingertips from each model's full forward pass
(vertices and joints of ``body.forward``, not the fit's rig subsets), a round trip of the anatomical finger
map, the models' own joint limits.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from grip.cli import main
from grip.data.input_hands import with_fingers
from grip.data.sequence import read_sequence, write_sequence
from grip.demo import BOX_HALF, make_demo_sequence
from grip.geometry.rotations import geodesic_angle
from grip.mesh.clean import clean_mesh
from grip.retarget.body import (
    RetargetError,
    hand_frames,
    map_finger_rotvecs,
    retarget_body,
    smplx_like,
)
from grip.retarget.hands import finger_angles, map_hands

FRAMES = 24


def forward(body, seq):
    """(T, V, 3) vertices and (T, J, 3) joints of ``seq`` from the model's full forward pass."""
    rot = seq.joint_rotations(torch.float64)
    shape = torch.as_tensor(seq.shape, dtype=torch.float64)
    out = body.forward(shape, rot, torch.as_tensor(seq.root_transl, dtype=torch.float64))
    return out.vertices.double().numpy(), out.joints.double().numpy()


@pytest.fixture(scope="module")
def smplx_sequence(smplx_body, anny):
    """The demo's reach and grasp on SMPL-X (posed by a fit to Anny's joints: the setup, not under test)."""
    seq, _, _ = make_demo_sequence(anny, n_frames=FRAMES)
    return smplx_like(seq, anny, smplx_body)


@pytest.fixture(scope="module")
def fitted(smplx_sequence, smplx_body, anny):
    return retarget_body(smplx_sequence, smplx_body, anny)


def test_anny_fitted_to_an_smplx_body_has_its_wrists_where_and_as_the_smplx_wrists_are(
    fitted, smplx_sequence, smplx_body, anny
):
    _, theirs = forward(smplx_body, smplx_sequence)
    _, ours = forward(anny, fitted.sequence)
    source, target = hand_frames(smplx_body, theirs), hand_frames(anny, ours)
    position = np.linalg.norm(source[..., :3, 3] - target[..., :3, 3], axis=-1) * 1000
    angle = np.degrees(
        geodesic_angle(torch.as_tensor(source[..., :3, :3]), torch.as_tensor(target[..., :3, :3])).numpy()
    )
    assert position.max() < 5.0 and angle.max() < 5.0, (position.max(), angle.max())  # the goal
    assert np.allclose(fitted.wrist_position_mm, position.mean(0), atol=0.05)  # what the report says is true
    assert fitted.sequence.body_model == "anny" and fitted.sequence.n_frames == FRAMES
    assert np.array_equal(fitted.sequence.object_transl, smplx_sequence.object_transl)
    summary = json.loads(fitted.sequence.provenance["retarget_body"])
    assert set(summary["joint_error_mm"]) >= {"left_wrist", "right_elbow", "pelvis"}


def test_only_smplx_bodies_are_retargeted(anny, fitted):
    with pytest.raises(RetargetError, match="SMPL-X"):
        retarget_body(fitted.sequence, anny, anny)


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_the_anatomical_finger_map_round_trips(anny, smplx_body, seed):
    rotvec = np.random.default_rng(seed).normal(0, 0.6, (3, 2, 15, 3))
    there = map_finger_rotvecs(anny, smplx_body, rotvec)
    assert np.allclose(map_finger_rotvecs(smplx_body, anny, there), rotvec, atol=1e-9)
    assert np.allclose(np.linalg.norm(there, axis=-1), np.linalg.norm(rotvec, axis=-1), atol=1e-9)  # angles kept


def test_fingers_generated_on_anny_land_on_the_smplx_hand_within_its_limits(fitted, smplx_sequence, smplx_body, anny):
    """Bent fingers on the fitted Anny body: the mapped SMPL-X fingertips, from SMPL-X's full forward pass, lie
    where Anny's tips do in the hand's frame (the fixture's hands have Anny's proportions, so no scaling)."""
    rng = np.random.default_rng(3)
    limits = anny.finger_limits.double().numpy()
    angles = limits[..., 0] + (limits[..., 1] - limits[..., 0]) * rng.uniform(0.2, 0.7, (FRAMES, 2, 15, 3))
    rotvec = np.einsum("hkij,thkj->thki", anny.finger_frames.double().numpy(), angles)
    generated = with_fingers(fitted.sequence, anny, rotvec, {})
    mapped = map_hands(generated, anny, smplx_sequence, smplx_body)

    anny_vertices, anny_joints = forward(anny, generated)
    vertices, joints = forward(smplx_body, mapped.sequence)
    frames_anny, frames_smplx = hand_frames(anny, anny_joints), hand_frames(smplx_body, joints)
    for side in range(2):
        tips_anny = anny_vertices[:, anny.hands[side].fingertip_vertices]
        tips = vertices[:, smplx_body.hands[side].fingertip_vertices]
        local_anny = np.einsum(
            "tji,tkj->tki", frames_anny[:, side, :3, :3], tips_anny - frames_anny[:, side, None, :3, 3]
        )
        local = np.einsum("tji,tkj->tki", frames_smplx[:, side, :3, :3], tips - frames_smplx[:, side, None, :3, 3])
        error = np.linalg.norm(local - local_anny, axis=-1) * 1000
        assert error.mean() < 3.0, (side, error.mean(), error.max())
    assert mapped.fingertip_error_mm.max() < 3.0
    fingers = mapped.sequence.pose[:, smplx_body.finger_joint_index().numpy() - 1].astype(np.float64)
    got = finger_angles(smplx_body, fingers)
    bounds = smplx_body.finger_limits.double().numpy()
    assert (got >= bounds[..., 0] - 1e-4).all() and (got <= bounds[..., 1] + 1e-4).all()
    body_joints = [
        j for j in range(1, smplx_body.n_joints) if j not in set(smplx_body.finger_joint_index().flatten().tolist())
    ]
    assert np.array_equal(
        mapped.sequence.pose[:, np.array(body_joints) - 1], smplx_sequence.pose[:, np.array(body_joints) - 1]
    )


def test_the_cli_retargets_a_file_and_maps_the_hands_back_with_a_report(smplx_sequence, smplx_dir, tmp_path, anny):
    trimesh.creation.box(extents=2 * BOX_HALF).export(tmp_path / "box.ply")
    clean_mesh(tmp_path / "box.ply", tmp_path / "meshes" / "box.ply")
    seq = dataclasses.replace(smplx_sequence, sequence_id="s1/a", object_mesh="../../meshes/box.ply")
    source = write_sequence(seq, tmp_path / "input" / "s1" / "a.h5")
    anny_file = tmp_path / "anny" / "s1" / "a.h5"
    assert main(["retarget-body", str(source), "--out", str(anny_file), "--smplx-dir", str(smplx_dir)]) == 0
    moved = read_sequence(anny_file)
    assert moved.body_model == "anny" and (anny_file.parent / moved.object_mesh).resolve().is_file()
    out, report = tmp_path / "hands" / "s1" / "a.h5", tmp_path / "retarget" / "s1" / "a.json"
    argv = ["retarget-hands", str(anny_file), "--source", str(source), "--mesh", str(tmp_path / "meshes" / "box.ply")]
    argv += ["--out", str(out), "--report", str(report), "--smplx-dir", str(smplx_dir)]
    assert main(argv) == 0
    back = read_sequence(out)
    assert back.body_model == "smplx" and back.sequence_id == seq.sequence_id
    summary = json.loads(report.read_text())
    assert set(summary) == {"sequence", "body_fit", "hand_map", "before", "after"}
    assert set(summary["after"]["right"]) >= {"penetration_exact_cm3_mean", "contact_ratio"}
    assert summary["body_fit"]["wrist_position_max_mm"] < 5.0


def test_the_contact_aware_solve_keeps_touching_fingertips_on_the_surface(
    fitted, smplx_sequence, smplx_body, anny, tmp_path
):
    """The demo's grasp (its ground-truth fingers on the fitted Anny body): with the box's distance, the tips that
    touch on Anny end nearer their distance to the surface than the position-only mapping left them."""
    from grip.data.input_hands import with_input_hands
    from grip.mesh.cleaned import distance_for_mesh

    trimesh.creation.box(extents=2 * BOX_HALF).export(tmp_path / "box.ply")
    clean_mesh(tmp_path / "box.ply", tmp_path / "clean.ply")
    generated = with_input_hands(
        dataclasses.replace(fitted.sequence, hands_gt=smplx_hands_on_anny(fitted, anny)), anny, "gt"
    )
    plain = map_hands(generated, anny, smplx_sequence, smplx_body)
    held = map_hands(generated, anny, smplx_sequence, smplx_body, distance=distance_for_mesh(tmp_path / "clean.ply"))
    correction = held.contact_correction
    assert plain.contact_correction is None and correction["active_tips_share"] > 0
    assert correction["tip_distance_error_mm_after"] <= correction["tip_distance_error_mm_before"]
    assert correction["tip_moved_mm_max"] < 20.0  # a short correction, not a new grasp


def smplx_hands_on_anny(fitted, anny):
    """The demo's ground-truth fingers (Anny's own: the SMPL-X sequence carries them mapped)."""
    seq, _, _ = make_demo_sequence(anny, n_frames=FRAMES)
    return seq.hands_gt


def test_every_sequence_of_a_subject_gets_the_same_anny_body(fitted, smplx_sequence, smplx_body, anny):
    """The phenotype comes from the subject's betas (fixed calibration poses), not from the sequence's motion:
    another motion of the same subject gets the same Anny body, another subject another one."""
    half = FRAMES // 2
    fields = ("root_orient", "pose", "root_transl", "object_transl", "object_rotation")
    later = dataclasses.replace(smplx_sequence, **{k: getattr(smplx_sequence, k)[half:][::-1].copy() for k in fields})
    later = dataclasses.replace(later, contact=None, hands_gt=None, phase=None)
    again = retarget_body(later, smplx_body, anny)
    assert np.array_equal(again.sequence.shape, fitted.sequence.shape)
    assert max(again.wrist_position_mm) < 5.0
    taller = dataclasses.replace(smplx_sequence, shape=smplx_sequence.shape + np.float32(0.8))
    assert not np.allclose(retarget_body(taller, smplx_body, anny).sequence.shape, fitted.sequence.shape)
