"""InterCap adapter on FORMAT FIXTURE files: round trip, conventions, world frame, listing, bad input, fuzzing."""

from __future__ import annotations

import copy
import logging
import os
import pickle
import tempfile
from pathlib import Path

import numpy as np
import pytest
import roma
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from grip.body.smplx_backend import SmplxModelError
from grip.data.adapters import AdapterError, InterCapAdapter
from grip.data.adapters.base import SmplxModelInfo, rotate_smplx_world, up_axis_rotation
from grip.data.safe_pickle import UnsafePickleError
from grip.data.sequence import SequenceFormatError, read_sequence, validate_sequence, write_sequence
from grip.geometry.rotations import axis_angle_to_matrix
from tests.adapters.formats import (
    BOX_VERTICES,
    DELETE,
    SMPLX_TO_CANONICAL,
    corrupt_file,
    get_path,
    hand_basis,
    intercap_frames,
    leaf_paths,
    mutate_value,
    random_pca_model_dir,
    set_path,
    write_box_ply,
    write_intercap_segment,
)

ALLOWED = (AdapterError, SequenceFormatError, SmplxModelError, UnsafePickleError)


@pytest.fixture(scope="session")
def pca_smplx_dir(smplx_dir, tmp_path_factory) -> Path:
    return random_pca_model_dir(smplx_dir, tmp_path_factory)


def _rotmat(rotvec: np.ndarray) -> np.ndarray:
    return roma.rotvec_to_rotmat(torch.as_tensor(rotvec)).numpy()


def _stack(frames: list[dict], key: str) -> np.ndarray:
    return np.concatenate([f[key] for f in frames])


def test_round_trip_exact_motion_and_hands(pca_smplx_dir, tmp_path):
    frames, objects = intercap_frames(n_frames=9)
    write_intercap_segment(tmp_path / "InterCap", frames, objects, subject="01", number="01", segment=2)
    adapter = InterCapAdapter(smplx_dir=pca_smplx_dir, up_axis="z")
    (entry,) = adapter.list_sequences(tmp_path / "InterCap")
    assert (entry.id, entry.object_id, entry.subject) == ("01/01/Seg_2", "suitcase1", "01")
    seq = adapter.read(entry)

    assert seq.fps == 30.0 and seq.n_frames == 9 and seq.gender == "male" and seq.n_joints == 55
    assert np.array_equal(seq.shape, frames[0]["betas"][0])
    assert np.array_equal(seq.root_transl, _stack(frames, "transl"))
    assert np.allclose(seq.root_orient, _stack(frames, "global_orient"), atol=1e-12)
    assert np.array_equal(seq.pose[:, :21], _stack(frames, "body_pose").reshape(-1, 21, 3))
    assert np.array_equal(seq.pose[:, 21], _stack(frames, "jaw_pose")) and not seq.pose[:, 24:].any()
    components, means = hand_basis(pca_smplx_dir)
    for h, side in enumerate(("left", "right")):
        full = _stack(frames, f"{side}_hand_pose") @ components[side][:12] + means[side]
        assert np.allclose(seq.hands_gt[:, h], full.reshape(-1, 15, 3)[:, SMPLX_TO_CANONICAL], atol=1e-12), side

    # InterCap: rows v R^T + t with R = rotvec_to_matrix(ob_pose)  <=>  columns R v + t: canonical R is R itself
    rotation = _rotmat(objects["ob_pose"])
    rows = BOX_VERTICES[None] @ np.swapaxes(rotation, 1, 2) + objects["ob_trans"][:, None]
    columns = np.einsum("tij,vj->tvi", seq.object_rotation, BOX_VERTICES) + seq.object_transl[:, None]
    assert np.allclose(rows, columns, atol=1e-12) and np.allclose(seq.object_rotation, rotation, atol=1e-12)

    back = read_sequence(write_sequence(seq, tmp_path / "out" / "01" / "01" / "Seg_2.h5"))
    for name in ("shape", "root_orient", "root_transl", "pose", "object_rotation", "object_transl", "hands_gt"):
        assert np.allclose(getattr(back, name), getattr(seq, name), atol=1e-6), name


def test_dict_layout_and_object_pose_in_the_body_file(pca_smplx_dir, tmp_path):
    frames, objects = intercap_frames(n_frames=5)
    columns = {k: np.concatenate([f[k] for f in frames]) for k in frames[0]}
    columns["body_pose"] = columns["body_pose"].reshape(-1, 21, 3)  # (T, 21, 3) accepted too
    a = write_intercap_segment(tmp_path / "a", columns, objects)
    merged = [{**f, "ob_pose": objects["ob_pose"][i], "ob_trans": objects["ob_trans"][i]} for i, f in enumerate(frames)]
    b = write_intercap_segment(tmp_path / "b", merged, None)  # res_tuned layout: no res_2.pkl
    adapter = InterCapAdapter(smplx_dir=pca_smplx_dir, up_axis="z")
    seq_a, seq_b = adapter.read(a), adapter.read(b / "res_1.pkl")
    for name in ("root_orient", "root_transl", "pose", "object_rotation", "object_transl", "hands_gt"):
        assert np.allclose(getattr(seq_a, name), getattr(seq_b, name), atol=1e-12), name


def test_world_rotation_matches_the_body_model(smplx_body, smplx_dir):
    """Rotating the world by Q (y-down to z-up) with ``rotate_smplx_world`` rotates every vertex by Q."""
    rng = np.random.default_rng(3)
    betas = rng.normal(0, 1, smplx_body.shape_dim)
    root, transl = rng.uniform(-1, 1, (2, 3)), rng.normal(0, 0.5, (2, 3))
    pose = torch.as_tensor(rng.uniform(-0.3, 0.3, (2, 54, 3)))
    q = up_axis_rotation("-y")
    pelvis = SmplxModelInfo.load(smplx_dir, "neutral").pelvis(betas)
    new_root, new_transl = rotate_smplx_world(q, root, transl, pelvis)

    def vertices(root_orient, translation):
        rotations = axis_angle_to_matrix(torch.cat([torch.as_tensor(root_orient)[:, None], pose], dim=1))
        out = smplx_body.forward(torch.as_tensor(betas), rotations, torch.as_tensor(translation))
        return out.vertices.double().numpy()

    assert np.allclose(vertices(new_root, new_transl), vertices(root, transl) @ q.T, atol=1e-6)
    assert np.allclose(q @ np.array([0.0, -1.0, 0.0]), [0, 0, 1]) and np.isclose(np.linalg.det(q), 1)


def test_up_axis_is_applied_to_body_and_object(pca_smplx_dir, tmp_path):
    frames, objects = intercap_frames(n_frames=4)
    segment = write_intercap_segment(tmp_path / "ic", frames, objects)
    z_up = InterCapAdapter(smplx_dir=pca_smplx_dir, up_axis="z").read(segment)
    y_down = InterCapAdapter(smplx_dir=pca_smplx_dir).read(segment)  # default: -y is up
    q = up_axis_rotation("-y")
    assert y_down.provenance["up_axis"] == "-y"
    assert np.allclose(y_down.object_rotation, q @ z_up.object_rotation, atol=1e-12)
    assert np.allclose(y_down.object_transl, z_up.object_transl @ q.T, atol=1e-12)
    assert np.allclose(_rotmat(y_down.root_orient), q @ _rotmat(z_up.root_orient), atol=1e-9)
    assert np.array_equal(y_down.pose, z_up.pose) and np.array_equal(y_down.hands_gt, z_up.hands_gt)


def test_unknown_subject_gender_falls_back_to_neutral(smplx_dir, tmp_path, caplog):
    frames, objects = intercap_frames(n_frames=3)
    segment = write_intercap_segment(tmp_path / "ic", frames, objects, subject="09", number="09")
    with caplog.at_level(logging.WARNING):
        seq = InterCapAdapter(smplx_dir=smplx_dir).read(segment)
    assert seq.gender == "neutral" and seq.object_id == "cup" and "gender of InterCap subject '09'" in caplog.text
    seq = InterCapAdapter(smplx_dir=smplx_dir, genders={"09": "neutral"}).read(segment)
    assert seq.gender == "neutral"


def test_missing_smplx_model_says_what_to_download(tmp_path):
    frames, objects = intercap_frames(n_frames=3)
    segment = write_intercap_segment(tmp_path / "ic", frames, objects)
    with pytest.raises(SmplxModelError, match=r"body_model\.smplx_dir"):
        InterCapAdapter(smplx_dir=tmp_path / "none").read(segment)


def test_listing_reads_names_only(tmp_path):
    res = tmp_path / "InterCap" / "Res"
    for subject, number, segment in (("02", "05", 1), ("01", "10", 0), ("01", "01", 3)):
        folder = res / subject / number / f"Seg_{segment}"
        folder.mkdir(parents=True)
        (folder / "res_1.pkl").write_bytes(b"never opened")
    (res / "01" / "01" / "Seg_x").mkdir()
    (res / "01" / "01" / "Seg_x" / "res_1.pkl").write_bytes(b"")
    entries = InterCapAdapter().list_sequences(tmp_path / "InterCap")
    assert [e.id for e in entries] == ["01/01/Seg_3", "01/10/Seg_0", "02/05/Seg_1"]
    assert [e.object_id for e in entries] == ["suitcase1", "chair2", "tennis_racket"]
    assert [e.id for e in InterCapAdapter().list_sequences(res)] == [e.id for e in entries]


# -- one test per bad-input class --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ic_env(tmp_path_factory, pca_smplx_dir):
    return tmp_path_factory.mktemp("intercap_bad") / "InterCap", InterCapAdapter(smplx_dir=pca_smplx_dir)


def _expect(ic_env, frames, objects, file: str, field: str, match: str) -> None:
    root, adapter = ic_env
    segment = write_intercap_segment(root, frames, objects)
    with pytest.raises(AdapterError, match=match) as err:
        adapter.read(segment)
    assert err.value.path == str(segment / file) and err.value.field == field, (err.value.path, err.value.field)


def test_truncated_file(ic_env):
    root, adapter = ic_env
    segment = write_intercap_segment(root, *intercap_frames(n_frames=4))
    data = (segment / "res_1.pkl").read_bytes()
    (segment / "res_1.pkl").write_bytes(data[: len(data) // 2])
    with pytest.raises(AdapterError, match="not a readable pickle") as err:
        adapter.read(segment)
    assert err.value.path == str(segment / "res_1.pkl")


def test_missing_key(ic_env):
    frames, objects = intercap_frames(n_frames=4)
    for frame in frames:
        del frame["global_orient"]
    _expect(ic_env, frames, objects, "res_1.pkl", "global_orient", "is missing")
    frames, objects = intercap_frames(n_frames=4)
    del frames[2]["transl"]
    _expect(ic_env, frames, objects, "res_1.pkl", "transl", "missing in frame 2")
    del objects["ob_trans"]
    _expect(ic_env, intercap_frames(n_frames=4)[0], objects, "res_2.pkl", "ob_trans", "is missing")


def test_wrong_shape(ic_env):
    frames, objects = intercap_frames(n_frames=4)
    for frame in frames:
        frame["body_pose"] = frame["body_pose"][:, :60]
    _expect(ic_env, frames, objects, "res_1.pkl", "body_pose", r"expected \('T', 63\)")


def test_wrong_dtype(ic_env):
    frames, objects = intercap_frames(n_frames=4)
    objects["ob_pose"] = objects["ob_pose"].astype(str)
    _expect(ic_env, frames, objects, "res_2.pkl", "ob_pose", "dtype <U")


def test_nan(ic_env):
    frames, objects = intercap_frames(n_frames=4)
    frames[1]["left_hand_pose"][0, 3] = np.nan
    _expect(ic_env, frames, objects, "res_1.pkl", "left_hand_pose", r"index \[1, 3\]")


def test_inf(ic_env):
    frames, objects = intercap_frames(n_frames=4)
    objects["ob_trans"][2, 2] = np.inf
    _expect(ic_env, frames, objects, "res_2.pkl", "ob_trans", "non-finite")


def test_zero_frames(ic_env):
    _, objects = intercap_frames(n_frames=4)
    _expect(ic_env, [], objects, "res_1.pkl", "<frames>", "zero frames")


def test_missing_object_mesh(ic_env):
    root, adapter = ic_env
    segment = write_intercap_segment(root, *intercap_frames(n_frames=4), number="04")
    (root / "objs" / "04.ply").unlink()
    with pytest.raises(AdapterError, match=r"objs/04\.ply' does not exist") as err:
        adapter.read(segment)
    assert err.value.field == "object_mesh" and err.value.path == str(segment / "res_1.pkl")


def test_mismatched_body_and_object_frames(ic_env):
    frames, objects = intercap_frames(n_frames=4)
    objects = {k: v[:3] for k, v in objects.items()}
    _expect(ic_env, frames, objects, "res_2.pkl", "ob_pose", "has 3 frames, the body has 4")


def test_not_a_list_of_frames(ic_env):
    _expect(ic_env, "frames", intercap_frames(n_frames=4)[1], "res_1.pkl", "<file>", "list of frames or a dict")


def test_malicious_pickle_is_refused(ic_env, tmp_path):
    root, adapter = ic_env
    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return os.system, (f"touch {marker}",)

    frames, objects = intercap_frames(n_frames=4)
    frames[0]["transl"] = Evil()
    segment = write_intercap_segment(root, frames, objects)
    with pytest.raises(UnsafePickleError, match=r"res_1\.pkl"):
        adapter.read(segment)
    assert not marker.exists()
    with open(segment / "res_1.pkl", "wb") as fh:  # torch tensors are classes outside the allowlist too
        pickle.dump({"transl": torch.zeros(4, 3)}, fh)
    with pytest.raises(UnsafePickleError, match="torch"):
        adapter.read(segment)


# -- fuzzing -----------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fuzz_env(pca_smplx_dir):
    with tempfile.TemporaryDirectory() as tmp:
        frames, objects = intercap_frames(n_frames=4)
        base = {"frames": frames, "objects": objects}
        root = Path(tmp) / "InterCap"
        write_box_ply(root / "objs" / "01.ply")
        yield root, base, leaf_paths(base), InterCapAdapter(smplx_dir=pca_smplx_dir)


def _fuzz_once(data, fuzz_env) -> None:
    root, base, paths, adapter = fuzz_env
    content = copy.deepcopy(base)
    for _ in range(data.draw(st.integers(0, 3), label="n_mutations")):
        path = data.draw(st.sampled_from(paths), label="path")
        try:
            value = get_path(content, path)
        except (KeyError, IndexError, TypeError):  # an earlier mutation removed or replaced its parent
            continue
        if data.draw(st.booleans(), label="delete"):
            set_path(content, path, DELETE)
        else:
            set_path(content, path, mutate_value(data, value))
    objects = content.get("objects") if data.draw(st.integers(0, 9), label="res_2") else None
    segment = write_intercap_segment(root, content.get("frames"), objects)
    target = data.draw(st.sampled_from(["res_1.pkl", "res_2.pkl"] if objects is not None else ["res_1.pkl"]))
    corrupt_file(data, segment / target)
    try:
        seq = adapter.read(segment)
    except ALLOWED as exc:
        assert str(segment) in str(exc) or isinstance(exc, SmplxModelError)
    else:
        validate_sequence(seq)


# 300 here; the 10,000-example run is test_fuzz_intercap_long (slow); bench reliability fuzzes every format
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_fuzz_intercap(fuzz_env, data):
    _fuzz_once(data, fuzz_env)


@pytest.mark.slow
@settings(max_examples=10_000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_fuzz_intercap_long(fuzz_env, data):
    _fuzz_once(data, fuzz_env)
