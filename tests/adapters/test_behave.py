"""BEHAVE adapter on FORMAT FIXTURE files: camera -> world, object convention, SMPL-H -> SMPL-X map, errors, fuzzing.

BEHAVE is licensed and absent, and so is SMPL-H: the ``.npz`` files here have BEHAVE's
keys and shapes with synthetic values, the SMPL-X model is the project's format fixture.
"""

from __future__ import annotations

import copy
import json
import tempfile
from pathlib import Path

import numpy as np
import pytest
import roma
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from grip.body.smplx_backend import SmplxModelError
from grip.data.adapters import AdapterError, BehaveAdapter, SmplhModelError, get_adapter
from grip.data.adapters.base import SmplxModelInfo, up_axis_rotation
from grip.data.adapters.behave import CAMERA_TO_WORLD, camera_object_to_world
from grip.data.safe_pickle import UnsafePickleError
from grip.data.sequence import SequenceFormatError, read_sequence, validate_sequence, write_sequence
from grip.geometry.rotations import axis_angle_to_matrix
from tests.adapters.formats import (
    BOX_VERTICES,
    DELETE,
    SMPLX_TO_CANONICAL,
    corrupt_file,
    get_path,
    leaf_paths,
    mutate_value,
    rotvecs,
    set_path,
    write_box_ply,
)

SEQUENCE = "Date01_Sub02_boxsmall_hand"
ALLOWED = (AdapterError, SequenceFormatError, SmplxModelError, SmplhModelError, UnsafePickleError)
OFFSET = np.array([0.3, -0.2, 0.1])  # the template is NOT centred: BEHAVE's mean(v) matters


def behave_content(n_frames: int = 6, seed: int = 0, gender: str = "neutral") -> dict:
    """The two files of a BEHAVE sequence (keys and shapes of the 30 fps release), synthetic values."""
    rng = np.random.default_rng(seed)
    times = np.array([f"t{i:04d}.000" for i in range(n_frames)])
    body = {
        "poses": rotvecs(rng, n_frames, 52, scale=0.4).reshape(n_frames, 156),
        "betas": np.tile(rng.normal(0, 1, 10), (n_frames, 1)),
        "trans": rng.normal(0, 0.5, (n_frames, 3)) + np.array([0, 0, 2.5]),
        "gender": gender,
        "frame_times": times,
    }
    obj = {
        "angles": rotvecs(rng, n_frames, scale=1.5),
        "trans": rng.normal(0, 0.5, (n_frames, 3)),
        "frame_times": times,
    }
    return {"body": body, "object": obj}


def write_behave(root: Path, content: dict, name: str = SEQUENCE) -> Path:
    """``root/sequences/<name>/{smpl,object}_fit_all.npz`` and the template ``root/objects/boxsmall/..._f1000.ply``."""
    folder = root / "sequences" / name
    folder.mkdir(parents=True, exist_ok=True)
    for key, file in (("body", "smpl_fit_all.npz"), ("object", "object_fit_all.npz")):
        part = content.get(key)
        np.savez(folder / file, **(part if isinstance(part, dict) else {"value": np.asarray(part, dtype=object)}))
    template = root / "objects" / "boxsmall" / "boxsmall_f1000.ply"
    if not template.is_file():
        write_box_ply(template)
        text = template.read_text().splitlines()
        start = text.index("end_header") + 1
        for i, v in enumerate(BOX_VERTICES + OFFSET):
            text[start + i] = " ".join(f"{c:.6f}" for c in v)
        template.write_text("\n".join(text) + "\n")
    return folder


@pytest.fixture(scope="module")
def adapter(smplx_dir) -> BehaveAdapter:
    return BehaveAdapter(smplh_as_smplx=True, smplx_dir=smplx_dir, input_hands="keep")


def test_camera_to_world_with_a_known_rotation():
    """90 degrees about the camera's y (down) is -90 degrees about the world's z (up): ``Q R Q^T``."""
    assert np.allclose(CAMERA_TO_WORLD @ [0, -1, 0], [0, 0, 1]) and np.allclose(CAMERA_TO_WORLD @ [0, 0, 1], [0, 1, 0])
    assert np.isclose(np.linalg.det(CAMERA_TO_WORLD), 1.0) and np.array_equal(CAMERA_TO_WORLD, up_axis_rotation("-y"))
    rotation, transl = camera_object_to_world(
        np.array([[0.0, np.pi / 2, 0.0]]), np.array([[0.0, -1.0, 2.0]]), np.zeros(3)
    )
    about_z = roma.rotvec_to_rotmat(torch.tensor([0.0, 0.0, -np.pi / 2], dtype=torch.float64)).numpy()
    assert np.allclose(rotation[0] @ CAMERA_TO_WORLD.T, about_z, atol=1e-12)  # R_world = Q R acts on the template
    assert np.allclose(transl[0], [0.0, 2.0, 1.0])  # 1 m above the optical axis, 2 m ahead
    assert np.allclose(rotation[0] @ [1.0, 0.0, 0.0] + transl[0], [0.0, 1.0, 1.0], atol=1e-12)


def test_object_pose_convention(adapter, tmp_path):
    content = behave_content()
    seq = adapter.read(write_behave(tmp_path, content))
    template = BOX_VERTICES + OFFSET
    r = roma.rotvec_to_rotmat(torch.as_tensor(content["object"]["angles"])).numpy()
    behave = (template - template.mean(0))[None] @ np.swapaxes(r, 1, 2) + content["object"]["trans"][:, None]
    ours = np.einsum("tij,vj->tvi", seq.object_rotation, template) + seq.object_transl[:, None]
    assert np.allclose(ours, behave @ CAMERA_TO_WORLD.T, atol=1e-9)  # (v - mean(v)) R^T + t, then to z-up
    assert seq.object_id == "boxsmall" and seq.object_mesh.endswith("boxsmall/boxsmall_f1000.ply")


def test_smplh_maps_onto_smplx_and_the_world_is_rotated(adapter, smplx_body, smplx_dir, tmp_path):
    content = behave_content()
    seq = adapter.read(write_behave(tmp_path, content))
    poses = content["body"]["poses"]
    assert seq.body_model == "smplx" and seq.n_joints == 55 and seq.fps == 30.0 and seq.n_frames == 6
    assert np.array_equal(seq.pose[:, :21], poses[:, 3:66].reshape(-1, 21, 3))  # body joints 1-21 kept
    assert not seq.pose[:, 21:24].any()  # jaw, eyes: identity
    assert np.array_equal(seq.pose[:, 24:39].reshape(-1, 45), poses[:, 66:111])  # SMPL-H 22-36 -> SMPL-X 25-39
    assert np.array_equal(seq.pose[:, 39:54].reshape(-1, 45), poses[:, 111:156])  # SMPL-H 37-51 -> SMPL-X 40-54
    assert np.allclose(seq.hands_gt[:, 1], poses[:, 111:156].reshape(-1, 15, 3)[:, SMPLX_TO_CANONICAL])
    assert not seq.shape.any() and seq.provenance["source_body_model"] == "smplh"  # betas dropped, recorded
    assert np.allclose(json.loads(seq.provenance["smplh_betas"]), content["body"]["betas"][0], atol=1e-6)

    # the converted body is the camera-frame body rotated by Q (every vertex of the SMPL-X format fixture)
    def vertices(root_orient, translation):
        rotations = axis_angle_to_matrix(
            torch.cat([torch.as_tensor(root_orient)[:, None], torch.as_tensor(seq.pose)], 1)
        )
        return smplx_body.forward(torch.zeros(10), rotations, torch.as_tensor(translation)).vertices.double().numpy()

    camera = vertices(poses[:, :3], content["body"]["trans"])
    assert np.allclose(vertices(seq.root_orient, seq.root_transl), camera @ CAMERA_TO_WORLD.T, atol=1e-6)
    assert seq.provenance["smplx_model"] == str(SmplxModelInfo.load(smplx_dir, "neutral").path)
    validate_sequence(seq)
    back = read_sequence(write_sequence(seq, tmp_path / "out" / f"{SEQUENCE}.h5"))
    assert np.allclose(back.root_transl, seq.root_transl, atol=1e-6)


def test_input_hands_flat_by_default(smplx_dir, tmp_path):
    seq = BehaveAdapter(smplh_as_smplx=True, smplx_dir=smplx_dir).read(write_behave(tmp_path, behave_content()))
    assert not seq.pose[:, 24:].any() and seq.hands_gt.any()


def test_without_smplh_the_error_says_what_to_download(tmp_path, monkeypatch):
    folder = write_behave(tmp_path, behave_content())
    monkeypatch.delenv("GRIP_SMPLH_DIR", raising=False)
    with pytest.raises(SmplhModelError, match=r"mano\.is\.tue\.mpg\.de") as err:
        BehaveAdapter().read(folder)
    assert "Extended SMPL+H model" in str(err.value) and "body_model.smplh_dir" in str(err.value)
    with pytest.raises(SmplhModelError, match="is absent"):
        BehaveAdapter(smplh_dir=tmp_path / "nowhere").read(folder)
    (tmp_path / "smplh").mkdir()
    with pytest.raises(SmplhModelError, match=r"no SMPL-H body backend.*smplh_as_smplx"):
        BehaveAdapter(smplh_dir=tmp_path / "smplh").read(folder)
    with pytest.raises(SmplxModelError, match=r"body_model\.smplx_dir"):
        BehaveAdapter(smplh_as_smplx=True, smplx_dir=tmp_path / "none").read(folder)


def test_gender_from_info_json(smplx_dir, tmp_path):
    content = behave_content()
    del content["body"]["gender"]
    folder = write_behave(tmp_path, content)
    (folder / "info.json").write_text(json.dumps({"gender": "robot", "cat": "boxsmall"}))
    with pytest.raises(AdapterError, match="not one of") as err:
        BehaveAdapter(smplh_as_smplx=True, smplx_dir=smplx_dir).read(folder)
    assert err.value.path == str(folder / "info.json") and err.value.field == "gender"


def test_listing_reads_names_only(tmp_path):
    for name in ("Date03_Sub04_yogaball_play", "Date01_Sub01_backpack_back", "bad name"):
        (tmp_path / "sequences" / name).mkdir(parents=True)
        (tmp_path / "sequences" / name / "smpl_fit_all.npz").write_bytes(b"never opened")
    entries = get_adapter("behave").list_sequences(tmp_path)
    assert [e.id for e in entries] == ["Date01_Sub01_backpack_back", "Date03_Sub04_yogaball_play"]
    assert [(e.object_id, e.subject) for e in entries] == [("backpack", "Sub01"), ("yogaball", "Sub04")]
    assert [e.id for e in get_adapter("behave").list_sequences(tmp_path / "sequences")] == [e.id for e in entries]


# -- one test per bad-input class --------------------------------------------------------------------------------------
def _expect(adapter, tmp_path: Path, content: dict, file: str, field: str, match: str) -> None:
    folder = write_behave(tmp_path, content)
    with pytest.raises(AdapterError, match=match) as err:
        adapter.read(folder)
    assert err.value.path == str(folder / file) and err.value.field == field, (err.value.path, err.value.field)


def test_missing_key(adapter, tmp_path):
    content = behave_content()
    del content["body"]["poses"]
    _expect(adapter, tmp_path, content, "smpl_fit_all.npz", "poses", "is missing")


def test_wrong_shape(adapter, tmp_path):
    content = behave_content()
    content["body"]["poses"] = content["body"]["poses"][:, :72]  # SMPL, not SMPL-H
    _expect(adapter, tmp_path, content, "smpl_fit_all.npz", "poses", r"expected \('T', 156\)")


def test_nan_and_zero_frames(adapter, tmp_path):
    content = behave_content()
    content["object"]["angles"][3, 1] = np.nan
    _expect(adapter, tmp_path, content, "object_fit_all.npz", "angles", r"index \[3, 1\]")
    content = behave_content()
    content["body"] = {k: v[:0] if isinstance(v, np.ndarray) and v.ndim else v for k, v in content["body"].items()}
    _expect(adapter, tmp_path, content, "smpl_fit_all.npz", "poses", "zero frames")


def test_mismatched_frames(adapter, tmp_path):
    content = behave_content()
    content["object"]["trans"] = content["object"]["trans"][:-1]
    _expect(adapter, tmp_path, content, "object_fit_all.npz", "trans", "has 5 frames, angles has 6")
    content = behave_content()
    content["object"] = {k: v[:-1] for k, v in content["object"].items()}
    _expect(adapter, tmp_path, content, "object_fit_all.npz", "angles", "has 5 frames, smpl_fit_all.npz has 6")
    content = behave_content()
    content["object"]["frame_times"] = np.roll(content["object"]["frame_times"], 1)
    _expect(adapter, tmp_path, content, "object_fit_all.npz", "frame_times", "differ")


def _names(*seconds: int) -> list[str]:
    return [f"t{t:04d}.000" for t in seconds]


@pytest.mark.parametrize(
    ("times", "match"),
    [
        (_names(0, 1, 1, 3, 4, 5), r"frame 2 \(t0001\.000\) repeats frame 1"),
        (_names(0, 2, 1, 3, 4, 5), r"frame 2 \(t0001\.000\) is earlier than frame 1 \(t0002\.000\)"),
        ([0.0, 0.1, 0.2, 0.2, 0.4, 0.5], r"frame 3 \(0\.2\) repeats frame 2"),
        ([*_names(0, 1), "noon", *_names(3, 4, 5)], "'noon' is not a time"),
        (_names(0, 1), r"expected \(6,\): one per frame"),
    ],
)
def test_frame_times_must_strictly_increase(adapter, tmp_path, times, match):
    content = behave_content()
    content["body"]["frame_times"] = content["object"]["frame_times"] = np.asarray(times)
    _expect(adapter, tmp_path, content, "smpl_fit_all.npz", "frame_times", match)
    del content["body"]["frame_times"]  # the object's own times are checked too
    _expect(adapter, tmp_path, content, "object_fit_all.npz", "frame_times", match)


def test_increasing_frame_times_are_read(adapter, tmp_path):
    content = behave_content()
    content["body"]["frame_times"] = content["object"]["frame_times"] = np.arange(6) / 30.0 + 2.0
    assert adapter.read(write_behave(tmp_path, content)).n_frames == 6


def test_bad_betas(adapter, tmp_path):
    content = behave_content()
    content["body"]["betas"] = np.zeros((3, 10))
    _expect(adapter, tmp_path, content, "smpl_fit_all.npz", "betas", "expected")


def test_missing_template(adapter, tmp_path):
    folder = write_behave(tmp_path, behave_content(), name="Date01_Sub01_stool_sit")
    with pytest.raises(AdapterError, match=r"objects/stool/stool_f1000\.ply' does not exist") as err:
        adapter.read(folder)
    assert err.value.field == "object_mesh"


def test_missing_file(adapter, tmp_path):
    folder = write_behave(tmp_path, behave_content())
    (folder / "object_fit_all.npz").unlink()
    with pytest.raises(AdapterError, match="does not exist") as err:
        adapter.read(folder)
    assert err.value.path == str(folder / "object_fit_all.npz")


# -- fuzzing -----------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fuzz_env(adapter):
    with tempfile.TemporaryDirectory() as tmp:
        base = behave_content(n_frames=3)
        yield Path(tmp), base, leaf_paths(base), adapter


def _fuzz_once(data, fuzz_env) -> None:
    root, base, paths, adapter = fuzz_env
    content = copy.deepcopy(base)
    for _ in range(data.draw(st.integers(0, 3), label="n_mutations")):
        path = data.draw(st.sampled_from(paths), label="path")
        try:
            value = get_path(content, path)
        except (KeyError, IndexError, TypeError):  # an earlier mutation removed or replaced its parent
            continue
        set_path(content, path, DELETE if data.draw(st.booleans(), label="delete") else mutate_value(data, value))
    folder = write_behave(root, content)
    corrupt_file(data, folder / data.draw(st.sampled_from(["smpl_fit_all.npz", "object_fit_all.npz"])))
    try:
        seq = adapter.read(folder)
    except ALLOWED as exc:
        assert str(folder) in str(exc)
    else:
        validate_sequence(seq)


# 300 here; the 10,000-example run is test_fuzz_behave_long (slow); bench reliability fuzzes every format
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_fuzz_behave(fuzz_env, data):
    _fuzz_once(data, fuzz_env)


@pytest.mark.slow
@settings(max_examples=10_000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_fuzz_behave_long(fuzz_env, data):
    _fuzz_once(data, fuzz_env)


def test_ragged_frame_times_are_one_error():
    """A ``frame_times`` list whose items are not all numbers of one shape (bench reliability: behave #129)."""
    from grip.data.adapters.behave import frame_seconds

    with pytest.raises(AdapterError, match=r"field 'frame_times': is not a regular array"):
        frame_seconds([0.0, [0.1, 0.2], 0.3], Path("object_fit_all.npz"), 3)
