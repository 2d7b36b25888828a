"""GRAB adapter on FORMAT FIXTURE files: round trip, conventions, listing, bad input, fuzzing."""

from __future__ import annotations

import copy
import logging
import os
import tempfile
from pathlib import Path

import numpy as np
import pytest
import roma
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from grip.body.smplx_backend import SmplxModelError
from grip.data.adapters import AdapterError, GrabAdapter
from grip.data.adapters.grab import TEST_OBJECTS, VAL_OBJECTS, grab_split
from grip.data.safe_pickle import UnsafePickleError
from grip.data.sequence import SequenceFormatError, read_sequence, validate_sequence, write_sequence
from tests.adapters.formats import (
    BOX_VERTICES,
    DELETE,
    SMPLX_TO_CANONICAL,
    add_fullpose,
    corrupt_file,
    get_path,
    grab_record,
    hand_basis,
    leaf_paths,
    mutate_value,
    random_pca_model_dir,
    set_path,
    write_box_ply,
    write_grab_npz,
    write_grab_tree,
)

ALLOWED = (AdapterError, SequenceFormatError, SmplxModelError, UnsafePickleError)
BETAS = np.linspace(-1.0, 1.0, 10)[None]  # GRAB's <sbj>_betas.npy: (1, 10) here


@pytest.fixture(scope="session")
def pca_smplx_dir(smplx_dir, tmp_path_factory) -> Path:
    return random_pca_model_dir(smplx_dir, tmp_path_factory)


def _rotmat(rotvec: np.ndarray) -> np.ndarray:
    return roma.rotvec_to_rotmat(torch.as_tensor(rotvec)).numpy()


def _record(model_dir: Path, n_frames: int = 17, **kwargs) -> dict:
    record = grab_record(n_frames=n_frames, **kwargs)
    add_fullpose(record, *hand_basis(model_dir))
    return record


def test_round_trip_exact_motion_and_hands(pca_smplx_dir, tmp_path):
    record = _record(pca_smplx_dir)
    write_grab_tree(tmp_path / "GRAB", record, betas=BETAS)
    adapter = GrabAdapter(smplx_dir=pca_smplx_dir)
    (entry,) = adapter.list_sequences(tmp_path / "GRAB")
    seq = adapter.read(entry)

    keep = np.array([0, 4, 8, 12, 16])  # 120 -> 30 fps
    p = record["body"]["params"]
    assert seq.sequence_id == "s1/mug_drink_1" and seq.fps == 30.0 and seq.n_frames == 5
    assert entry.split == "test" and seq.provenance["split"] == "test"  # the mug is a test object: training reads it
    assert seq.body_model == "smplx" and seq.gender == "male" and seq.n_joints == 55
    assert np.array_equal(seq.shape, BETAS[0])
    assert np.array_equal(seq.root_orient, p["global_orient"][keep])
    assert np.array_equal(seq.root_transl, p["transl"][keep])
    assert np.array_equal(seq.pose[:, :21], p["body_pose"][keep].reshape(-1, 21, 3))
    for joint, key in ((21, "jaw_pose"), (22, "leye_pose"), (23, "reye_pose")):
        assert np.array_equal(seq.pose[:, joint], p[key][keep]), key
    assert not seq.pose[:, 24:].any()  # INPUT hands: flat

    # ground truth: PCA reconstruction done here, independently, then reordered to thumb..pinky
    components, means = hand_basis(pca_smplx_dir)
    for h, side in enumerate(("left", "right")):
        full = p[f"{side}_hand_pose"][keep] @ components[side][:24] + means[side]
        assert np.allclose(seq.hands_gt[:, h], full.reshape(-1, 15, 3)[:, SMPLX_TO_CANONICAL], atol=1e-12), side
        assert np.allclose(full, p["fullpose"][keep][:, 75 + 45 * h : 120 + 45 * h], atol=1e-12)

    # object: GRAB poses rows as v @ R + t; the canonical pose R_c @ v + t gives the same vertices
    obj = record["object"]["params"]
    raw = BOX_VERTICES[None] @ _rotmat(obj["global_orient"][keep]) + obj["transl"][keep][:, None]
    canonical = np.einsum("tij,vj->tvi", seq.object_rotation, BOX_VERTICES) + seq.object_transl[:, None]
    assert np.allclose(canonical, raw, atol=1e-12)
    assert not np.allclose(seq.object_rotation, _rotmat(obj["global_orient"][keep]), atol=1e-3)  # transposed
    assert seq.object_id == "mug" and seq.object_mesh.endswith("contact_meshes/mug.ply")

    ids = record["contact"]["object"][keep]
    left = np.isin(ids, [21, *range(26, 41)]).any(1)
    right = np.isin(ids, [22, *range(41, 56)]).any(1)
    assert np.array_equal(seq.contact, np.stack([left, right], 1)) and left.any() and right.any()
    assert seq.provenance["source_fps"] == "120" and seq.provenance["adapter"] == "grab"

    back = read_sequence(write_sequence(seq, tmp_path / "out" / "s1" / "mug_drink_1.h5"))
    for name in ("shape", "root_orient", "root_transl", "pose", "object_rotation", "object_transl", "hands_gt"):
        assert np.allclose(getattr(back, name), getattr(seq, name), atol=1e-6), name
    assert np.array_equal(back.contact, seq.contact) and back.fps == 30.0 and back.sequence_id == seq.sequence_id


@pytest.mark.parametrize("mode", ["keep", "mean"])
def test_input_hand_options(pca_smplx_dir, tmp_path, mode):
    record = _record(pca_smplx_dir, n_frames=8)
    npz = write_grab_tree(tmp_path / "GRAB", record)
    seq = GrabAdapter(smplx_dir=pca_smplx_dir, input_hands=mode).read(npz)
    _, means = hand_basis(pca_smplx_dir)
    if mode == "keep":
        assert np.allclose(seq.pose[:, 24:39].reshape(-1, 45), record["body"]["params"]["fullpose"][::4, 75:120])
    else:
        assert np.allclose(seq.pose[:, 39:54], np.broadcast_to(means["right"].reshape(15, 3), (2, 15, 3)))


def test_flat_hand_mean_convention(pca_smplx_dir, tmp_path, caplog):
    record = _record(pca_smplx_dir, n_frames=4)
    npz = write_grab_tree(tmp_path / "GRAB", record)
    with caplog.at_level(logging.WARNING):
        seq = GrabAdapter(smplx_dir=pca_smplx_dir, flat_hand_mean=True).read(npz)
    components, _ = hand_basis(pca_smplx_dir)
    full = record["body"]["params"]["left_hand_pose"][:1] @ components["left"][:24]
    assert np.allclose(seq.hands_gt[0, 0], full.reshape(15, 3)[SMPLX_TO_CANONICAL])
    assert "fullpose hands differ" in caplog.text  # this fixture's fullpose has the mean added
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        GrabAdapter(smplx_dir=pca_smplx_dir).read(npz)
    assert "fullpose" not in caplog.text


def test_betas_sources(pca_smplx_dir, tmp_path, caplog):
    record = _record(pca_smplx_dir, n_frames=4)
    npz = write_grab_tree(tmp_path / "GRAB", record)
    with caplog.at_level(logging.WARNING):
        seq = GrabAdapter(smplx_dir=pca_smplx_dir).read(npz)
    assert not seq.shape.any() and seq.shape.shape == (10,) and "no subject betas" in caplog.text
    side = tmp_path / "betas"
    side.mkdir()
    np.save(side / "s1_betas.npy", np.arange(16.0))
    assert np.array_equal(GrabAdapter(smplx_dir=pca_smplx_dir, betas_dir=side).read(npz).shape, np.arange(16.0))
    np.save(tmp_path / "explicit.npy", np.full((1, 10), 0.5))
    seq = GrabAdapter(smplx_dir=pca_smplx_dir).read(npz, betas_path=tmp_path / "explicit.npy")
    assert np.array_equal(seq.shape, np.full(10, 0.5))
    with pytest.raises(AdapterError, match="does not exist"):
        GrabAdapter(smplx_dir=pca_smplx_dir).read(npz, betas_path=tmp_path / "nope.npy")
    record["body"]["params"]["betas"] = np.tile(np.arange(10.0), (4, 1))  # per-frame betas inside the file
    in_file = write_grab_tree(tmp_path / "GRAB", record, name="mug_drink_2")
    assert np.array_equal(GrabAdapter(smplx_dir=pca_smplx_dir).read(in_file).shape, np.arange(10.0))
    np.save(tmp_path / "bad.npy", np.zeros((2, 10)))
    with pytest.raises(AdapterError, match=r"expected \(B,\) or \(1, B\)"):
        GrabAdapter(smplx_dir=pca_smplx_dir).read(npz, betas_path=tmp_path / "bad.npy")


def test_missing_smplx_model_says_what_to_download(tmp_path, monkeypatch):
    npz = write_grab_tree(tmp_path / "GRAB", grab_record(n_frames=4))
    with pytest.raises(SmplxModelError, match=r"smpl-x\.is\.tue\.mpg\.de") as err:
        GrabAdapter(smplx_dir=tmp_path / "no_models").read(npz)
    assert "body_model.smplx_dir" in str(err.value)
    monkeypatch.delenv("GRIP_SMPLX_DIR", raising=False)
    with pytest.raises(SmplxModelError, match="No SMPL-X model folder configured"):
        GrabAdapter().read(npz)


def test_listing_reads_names_only(tmp_path):
    root = tmp_path / "GRAB"
    for subject, name in (
        ("s2", "apple_eat_1"),
        ("s1", "mug_drink_2"),
        ("s1", "cubelarge_pass_1"),
        ("s10", "hand_lift"),
    ):
        (root / "grab" / subject).mkdir(parents=True, exist_ok=True)
        (root / "grab" / subject / f"{name}.npz").write_bytes(b"not opened")  # listing never loads
    (root / "grab" / "s1" / "bad name_1.npz").write_bytes(b"")
    (root / "grab" / "s1" / "notes.txt").write_text("")
    entries = GrabAdapter().list_sequences(root)
    assert [e.id for e in entries] == ["s1/cubelarge_pass_1", "s1/mug_drink_2", "s10/hand_lift", "s2/apple_eat_1"]
    assert [e.split for e in entries] == ["train", "test", "val", "test"]
    assert entries[0].object_id == "cubelarge" and entries[0].subject == "s1"
    assert [e.id for e in GrabAdapter().list_sequences(root / "grab")] == [e.id for e in entries]


def test_paper_split():
    assert len(TEST_OBJECTS) == 5 and len(VAL_OBJECTS) == 4
    assert [grab_split(o) for o in ("mug", "fryingpan", "wineglass")] == ["test", "val", "train"]


# -- one test per bad-input class --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def grab_env(tmp_path_factory, pca_smplx_dir):
    root = tmp_path_factory.mktemp("grab_bad") / "GRAB"
    write_box_ply(root / "tools" / "object_meshes" / "contact_meshes" / "mug.ply")
    return root, GrabAdapter(smplx_dir=pca_smplx_dir)


def _write(root: Path, record: dict, name: str = "mug_drink_1") -> Path:
    return write_grab_npz(root / "grab" / "s1" / f"{name}.npz", record)


def _expect(grab_env, changes: dict, field: str, match: str) -> None:
    root, adapter = grab_env
    record = grab_record(n_frames=8)
    for path, value in changes.items():
        set_path(record, path, value(get_path(record, path)) if callable(value) else value)
    npz = _write(root, record)
    with pytest.raises(AdapterError, match=match) as err:
        adapter.read(npz)
    assert err.value.path == str(npz) and err.value.field == field, (err.value.path, err.value.field)


def test_truncated_file(grab_env):
    root, adapter = grab_env
    npz = _write(root, grab_record(n_frames=8))
    npz.write_bytes(npz.read_bytes()[:-200])
    with pytest.raises(AdapterError, match="not a readable npz") as err:
        adapter.read(npz)
    assert err.value.path == str(npz)


def test_unreadable_member(grab_env):
    root, adapter = grab_env
    npz = _write(root, grab_record(n_frames=8))
    data = bytearray(npz.read_bytes())
    data[len(data) // 3] ^= 0xFF  # inside a member: the zip CRC check fails
    npz.write_bytes(bytes(data))
    with pytest.raises(AdapterError) as err:
        adapter.read(npz)
    assert err.value.path == str(npz) and err.value.field


def test_missing_key(grab_env):
    _expect(grab_env, {("body", "params", "transl"): DELETE}, "body.params.transl", "is missing")


def test_wrong_shape(grab_env):
    _expect(grab_env, {("body", "params", "body_pose"): lambda v: v[:, :60]}, "body.params.body_pose", "shape")


def test_wrong_dtype(grab_env):
    _expect(grab_env, {("body", "params", "transl"): lambda v: v.astype(str)}, "body.params.transl", "dtype <U")


def test_nan(grab_env):
    def poison(value):
        value = value.copy()
        value[3, 1] = np.nan
        return value

    _expect(grab_env, {("body", "params", "global_orient"): poison}, "body.params.global_orient", r"index \[3, 1\]")


def test_inf(grab_env):
    _expect(grab_env, {("object", "params", "transl"): lambda v: v * np.inf}, "object.params.transl", "non-finite")


def test_zero_frames(grab_env):
    record = grab_record(n_frames=8)
    changes = {path: (lambda v: v[:0]) for path in leaf_paths(record) if isinstance(get_path(record, path), np.ndarray)}
    _expect(grab_env, changes, "body.params.transl", "zero frames")


def test_missing_framerate(grab_env):
    _expect(grab_env, {("framerate",): DELETE}, "framerate", "is missing")
    _expect(grab_env, {("framerate",): 0.0}, "framerate", "must be positive")


def test_missing_object_mesh(grab_env):
    mesh = "tools/object_meshes/contact_meshes/nope.ply"
    _expect(grab_env, {("object", "object_mesh"): mesh}, "object.object_mesh", "does not exist")


def test_mesh_path_outside_the_dataset(grab_env):
    _expect(grab_env, {("object", "object_mesh"): "../../../etc/passwd"}, "object.object_mesh", "relative path inside")
    _expect(grab_env, {("object", "object_mesh"): "/etc/passwd"}, "object.object_mesh", "relative path inside")


def test_mismatched_body_and_object_frames(grab_env):
    _expect(
        grab_env, {("object", "params", "transl"): lambda v: v[:-1]}, "object.params.transl", "7 frames, the body has 8"
    )


def test_mismatched_counts_and_gender(grab_env):
    _expect(grab_env, {("n_frames",): 9}, "n_frames", "the arrays have 8")
    _expect(grab_env, {("gender",): "robot"}, "gender", "not one of")
    _expect(grab_env, {("body", "params"): [1, 2]}, "body.params", "must be a dictionary")


def test_malicious_pickle_is_refused(grab_env, tmp_path):
    root, adapter = grab_env
    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return os.system, (f"touch {marker}",)

    record = grab_record(n_frames=8)
    record["body"]["params"]["transl"] = Evil()
    with pytest.raises(UnsafePickleError, match=r"mug_drink_1\.npz:body"):
        adapter.read(_write(root, record))
    assert not marker.exists()


# -- fuzzing -----------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fuzz_env(pca_smplx_dir):
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "GRAB"
        write_box_ply(root / "tools" / "object_meshes" / "contact_meshes" / "mug.ply")
        base = _record(pca_smplx_dir, n_frames=6, n_body_verts=3, n_obj_verts=4)
        yield root, base, leaf_paths(base), GrabAdapter(smplx_dir=pca_smplx_dir)


def _fuzz_once(data, fuzz_env) -> None:
    root, base, paths, adapter = fuzz_env
    record = copy.deepcopy(base)
    for _ in range(data.draw(st.integers(0, 3), label="n_mutations")):
        path = data.draw(st.sampled_from(paths), label="path")
        try:
            value = get_path(record, path)
        except (KeyError, IndexError, TypeError):  # an earlier mutation removed or replaced its parent
            continue
        if data.draw(st.booleans(), label="delete"):
            set_path(record, path, DELETE)
        else:
            set_path(record, path, mutate_value(data, value))
    npz = write_grab_npz(root / "grab" / "s1" / "mug_drink_1.npz", record, object_scalars=data.draw(st.booleans()))
    corrupt_file(data, npz)
    try:
        seq = adapter.read(npz)
    except ALLOWED as exc:
        assert str(npz) in str(exc) or isinstance(exc, SmplxModelError)
    else:
        validate_sequence(seq)


# 300 here; the 10,000-example run is test_fuzz_grab_long (slow); bench reliability fuzzes every format
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_fuzz_grab(fuzz_env, data):
    _fuzz_once(data, fuzz_env)


@pytest.mark.slow
@settings(max_examples=10_000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_fuzz_grab_long(fuzz_env, data):
    _fuzz_once(data, fuzz_env)
