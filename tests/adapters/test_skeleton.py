"""The skeleton adapter: joint positions + a joint map -> an Anny sequence fitted to them.

The joints come from a body the tests pose (the SMPL-X FORMAT FIXTURE, SMPL-H's 52-joint order), written in
millimetres and y-up as captures often are; the reference is Anny's full forward pass at the mapped joints.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from grip.data.adapters import AdapterError, SkeletonAdapter, get_adapter
from grip.data.adapters.units import up_axis_rotation
from grip.data.fit import FitConfig
from grip.data.joint_maps import load_joint_map
from grip.demo import make_demo_sequence
from grip.retarget.body import posed_joints, smplx_like
from grip.retarget.maps import SMPLX_JOINTS
from tests.adapters.formats import generic_fields, write_box_ply, write_generic

SMPLH52 = load_joint_map("smplh52")
FRAMES = 20
FAST = FitConfig(shape_frames=4, shape_iterations=8)  # the tests that check plumbing, not accuracy


@pytest.fixture(scope="module")
def captured(smplx_body, anny):
    """(T, 52, 3) SMPL-H-order joints in metres, z-up, of a reach and grasp."""
    seq = smplx_like(make_demo_sequence(anny, n_frames=FRAMES)[0], anny, smplx_body)
    joints = posed_joints(smplx_body, seq)
    return joints[:, [SMPLX_JOINTS.index(n) for n in SMPLH52.order]]


def write_capture(path, joints, names=None, **extra):
    fields = {k: v for k, v in generic_fields(n_frames=len(joints), optional=False).items() if k in SCENE}
    fields |= {"joints": joints, **({} if names is None else {"joint_names": np.array(names)}), **extra}
    write_box_ply(path.parent / "box.ply")
    return write_generic(path, fields)


SCENE = ("object_id", "object_mesh", "object_transl", "object_rotation", "fps")


def anny_joints(anny, seq, names):
    out = anny.forward(
        torch.as_tensor(seq.shape, dtype=torch.float64),
        seq.joint_rotations(torch.float64),
        torch.as_tensor(seq.root_transl, dtype=torch.float64),
    )
    return out.joints.double().numpy()[:, [anny.joint_names.index(n) for n in names]]


@pytest.mark.parametrize("suffix", [".npz", ".h5"])
def test_millimetre_y_up_joints_become_an_anny_body_whose_wrists_are_there(captured, anny, tmp_path, suffix):
    to_y_up = up_axis_rotation("y").T  # the capture's world: y up
    stored = np.einsum("ij,tkj->tki", to_y_up, captured) * 1000.0
    path = write_capture(tmp_path / f"p1/take{suffix}", stored, list(SMPLH52.order))
    seq = get_adapter("skeleton", joint_map="smplh52").read(path, units="mm", up_axis="y")
    assert seq.body_model == "anny" and seq.sequence_id == "take" and seq.n_frames == FRAMES
    wrists = ["left_wrist", "right_wrist"]
    got = anny_joints(anny, seq, [dict(zip(SMPLH52.fit.names, SMPLH52.fit.joints, strict=True))[w] for w in wrists])
    want = captured[:, [SMPLH52.order.index(w) for w in wrists]]
    error = np.linalg.norm(got - want, axis=-1) * 1000.0
    assert error.max() < 5.0, error.max()
    reported = json.loads(seq.provenance["fit_joint_error_mm"])
    assert abs(reported["left_wrist"] - error[:, 0].mean()) < 0.1 and seq.provenance["joint_map"] == "smplh52"
    assert np.allclose(seq.pose[:, anny.finger_joint_index().numpy().reshape(-1) - 1], 0.0)  # flat input hands


def test_unnamed_joints_take_the_maps_order_and_missing_wrists_are_refused(captured, tmp_path):
    body22 = captured[:, [SMPLH52.order.index(n) for n in load_joint_map("smpl22").order]]
    seq = SkeletonAdapter(joint_map="smpl22", fit_config=FAST).read(write_capture(tmp_path / "a.npz", body22))
    assert seq.body_model == "anny" and float(seq.provenance["fit_max_error_mm"]) < 60.0
    with pytest.raises(AdapterError, match=r"joint_names.*missing, and joint map 'smplh52'"):
        SkeletonAdapter(joint_map="smplh52").read(write_capture(tmp_path / "b.npz", body22))
    names = list(load_joint_map("smpl22").order)
    no_wrist = [n if n != "right_wrist" else "right_hand" for n in names]
    with pytest.raises(AdapterError, match=r"b2\.npz.*joint_names.*right_wrist"):
        SkeletonAdapter(joint_map="smpl22", fit_config=FAST).read(write_capture(tmp_path / "b2.npz", body22, no_wrist))


def test_a_users_own_joint_map_file(captured, tmp_path):
    """A map for a lab's own marker names (a YAML file); a broken map names its file and field."""
    ours = {"Hips": "pelvis", "LHip": "left_hip", "RHip": "right_hip", "Chest": "spine3", "LWrist": "left_wrist"}
    ours |= {"RWrist": "right_wrist", "LElbow": "left_elbow", "RElbow": "right_elbow"}
    ours |= {"LShoulder": "left_shoulder", "RShoulder": "right_shoulder", "Neck": "neck"}
    anny = dict(zip(SMPLH52.fit.names, SMPLH52.fit.joints, strict=True))
    lines = ["targets:"] + [f"  {mine}: [{anny[theirs]}, 1.0]" for mine, theirs in ours.items()]
    lines += ["trunk: [Hips, LHip, RHip, Neck]"]
    (tmp_path / "lab.yaml").write_text("\n".join(lines) + "\n")
    joints = captured[:, [SMPLH52.order.index(theirs) for theirs in ours.values()]]
    seq = SkeletonAdapter(joint_map=str(tmp_path / "lab.yaml"), fit_config=FAST).read(
        write_capture(tmp_path / "c.npz", joints, list(ours))
    )
    assert set(json.loads(seq.provenance["fit_joint_error_mm"])) == set(ours)
    (tmp_path / "broken.yaml").write_text("targets:\n  Hips: [root, -1]\ntrunk: [Hips]\n")
    with pytest.raises(AdapterError, match=r"joint_map.*broken\.yaml: targets\.Hips"):
        SkeletonAdapter(joint_map=str(tmp_path / "broken.yaml")).read(
            write_capture(tmp_path / "d.npz", joints, list(ours))
        )


def test_listing_is_the_generic_listing(captured, tmp_path):
    write_capture(tmp_path / "s1/x.npz", captured, list(SMPLH52.order))
    entries = SkeletonAdapter().list_sequences(tmp_path)
    assert [(e.id, e.object_id) for e in entries] == [("s1/x", "box")]


BVH_CHAIN = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.04
0 0 0 0 0 0 0 0 0
1 2 3 90 0 0 0 0 0
"""


def test_bvh_positions_are_the_hierarchys_forward_kinematics(tmp_path):
    from grip.data.adapters.bvh import read_bvh

    (tmp_path / "chain.bvh").write_text(BVH_CHAIN)
    names, positions, fps = read_bvh(tmp_path / "chain.bvh")
    assert names == ("Hips", "Chest") and fps == pytest.approx(25.0)
    assert np.allclose(positions[0], [[0, 0, 0], [0, 10, 0]], atol=1e-5)
    assert np.allclose(positions[1], [[1, 2, 3], [1 - 10, 2, 3]], atol=1e-4)  # 90 degrees about z: y -> -x
    (tmp_path / "bad.bvh").write_text("HIERARCHY\nROOT Hips\n{\n")
    with pytest.raises(AdapterError, match=r"bad\.bvh: field 'MOTION'"):  # bvhio alone would loop forever here
        read_bvh(tmp_path / "bad.bvh")


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.integers(1, len(BVH_CHAIN.rstrip()) - 1))
def test_a_truncated_bvh_is_refused_not_read_forever(tmp_path, cut):
    from grip.data.adapters.bvh import read_bvh

    path = tmp_path / f"cut{cut}.bvh"
    path.write_text(BVH_CHAIN[:cut])
    with pytest.raises(AdapterError, match=rf"cut{cut}\.bvh"):
        read_bvh(path)


def _bvh_of(names, rest, translation, parents):
    """A BVH in centimetres, y up: every joint at its rest offset (no rotation), the root moving."""
    lines = ["HIERARCHY"]

    def joint(k, depth):
        pad = "  " * depth
        kind = "ROOT" if parents[k] < 0 else "JOINT"
        offset = rest[k] - (rest[parents[k]] if parents[k] >= 0 else 0)
        lines.append(f"{pad}{kind} {names[k]}")
        lines.append(pad + "{")
        lines.append(f"{pad}  OFFSET {offset[0]:.6f} {offset[1]:.6f} {offset[2]:.6f}")
        channels = (
            "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
            if kind == "ROOT"
            else "3 Zrotation Xrotation Yrotation"
        )
        lines.append(f"{pad}  CHANNELS {channels}")
        for child in [c for c, p in enumerate(parents) if p == k]:
            joint(child, depth + 1)
        lines.append(pad + "}")

    joint(0, 0)
    lines += ["MOTION", f"Frames: {len(translation)}", "Frame Time: 0.0166667"]
    for t in translation:
        lines.append(" ".join(f"{v:.6f}" for v in t) + " 0 0 0" + " 0 0 0" * (len(names) - 1))
    return "\n".join(lines) + "\n"


def test_a_bvh_capture_with_its_object_file_becomes_an_anny_sequence(captured, tmp_path):
    """A standing body (the captured first frame as the rest offsets, y up, centimetres) walking: the BVH gives
    the joints, names and 60 fps; the npz next to it the object."""
    from grip.retarget.maps import SMPLX_JOINTS as ORDER

    parents_smplx = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19]
    names = list(ORDER[:22])
    rest = np.einsum("ij,kj->ki", up_axis_rotation("y").T, captured[0, :22]) * 100.0  # cm, y up
    walk = np.stack([np.linspace(0, 30, FRAMES), np.zeros(FRAMES), np.zeros(FRAMES)], axis=1) + rest[0]
    (tmp_path / "walk.bvh").write_text(_bvh_of(names, rest, walk, parents_smplx))
    scene = {k: v for k, v in generic_fields(n_frames=FRAMES, optional=False).items() if k in SCENE and k != "fps"}
    write_box_ply(tmp_path / "box.ply")
    write_generic(tmp_path / "walk.npz", scene)
    seq = SkeletonAdapter(joint_map="smpl22", fit_config=FAST).read(tmp_path / "walk.npz", units="cm", up_axis="y")
    assert seq.provenance["source_fps"] == "60" and seq.n_frames == FRAMES // 2  # 0.0166667 s: 60 fps, decimated
    assert float(seq.provenance["fit_mean_error_mm"]) < 30.0


@pytest.mark.parametrize("name", ["smpl22", "smplh52", "mogaze", "mixamo"])
def test_every_shipped_map_names_real_anny_joints(anny, name):
    named = load_joint_map(name, anny_joints=anny.joint_names)
    assert {"wrist.L", "wrist.R"} <= set(named.fit.joints) and len(named.fit.trunk) >= 3


def test_mixamo_names_with_their_prefix(captured, tmp_path):
    """A Mixamo-named export ("mixamorig:LeftHand" ...): the prefix is dropped, each joint found by its Anny joint."""
    mixamo = load_joint_map("mixamo")
    by_anny = {joint: name for name, joint in zip(SMPLH52.fit.names, SMPLH52.fit.joints, strict=True)}
    ours = [name for name, joint in zip(mixamo.fit.names, mixamo.fit.joints, strict=True) if joint in by_anny]
    joints = captured[
        :, [SMPLH52.order.index(by_anny[j]) for j in (mixamo.fit.joints[mixamo.fit.names.index(n)] for n in ours)]
    ]
    path = write_capture(tmp_path / "mx.npz", joints, [f"mixamorig:{n}" for n in ours])
    seq = SkeletonAdapter(joint_map="mixamo", fit_config=FAST).read(path)
    errors = json.loads(seq.provenance["fit_joint_error_mm"])
    assert set(errors) == set(ours) and errors["LeftHand"] < 10.0 and errors["RightHand"] < 10.0, errors
