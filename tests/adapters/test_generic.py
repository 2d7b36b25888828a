"""Generic .npz / HDF5 format: round trips, listing, one test per bad-input class, fuzzing."""

from __future__ import annotations

import copy
import os
import tempfile
from pathlib import Path

import h5py
import numpy as np
import pytest
import roma
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from grip.body.smplx_backend import SmplxModelError
from grip.data.adapters import AdapterError, GenericAdapter, check_sequence_id, get_adapter, sequence_path
from grip.data.adapters.generic import listed_fields
from grip.data.safe_pickle import PickleDataError, UnsafePickleError, load_npz_arrays
from grip.data.sequence import SequenceFormatError, read_sequence, validate_sequence, write_sequence
from grip.files import sha256_file
from tests.adapters.formats import corrupt_file, generic_fields, mutate_value, write_box_ply, write_generic

ALLOWED = (AdapterError, SequenceFormatError, SmplxModelError, UnsafePickleError)


@pytest.fixture
def folder(tmp_path) -> Path:
    write_box_ply(tmp_path / "box.ply")
    return tmp_path


def _read(path: Path):
    return GenericAdapter().read(path)


@pytest.mark.parametrize("suffix", [".npz", ".h5"])
@pytest.mark.parametrize("rotvec", [False, True])
def test_round_trip_keeps_every_field(folder, suffix, rotvec, tmp_path):
    fields = generic_fields(n_frames=12, rotvec=rotvec)
    path = write_generic(folder / f"seq{suffix}", fields)
    seq = _read(path)
    assert seq.sequence_id == "seq" and seq.fps == 30.0 and seq.n_frames == 12
    assert seq.body_model == "smplx" and seq.gender == "neutral" and seq.n_joints == 55
    for name in ("shape", "root_orient", "root_transl", "pose", "object_transl", "hands_gt", "contact", "phase"):
        assert np.array_equal(getattr(seq, name), fields[name]), name
    if rotvec:
        expected = roma.rotvec_to_rotmat(torch.as_tensor(fields["object_rotvec"])).numpy()
    else:
        expected = fields["object_rotation"]
    assert np.allclose(seq.object_rotation, expected, atol=1e-12)
    assert seq.object_mesh == str((folder / "box.ply").resolve())
    assert seq.object_mesh_sha256 == sha256_file(folder / "box.ply", chars=16)
    assert seq.provenance["adapter"] == "generic" and seq.provenance["source_file"] == str(path)
    back = read_sequence(write_sequence(seq, tmp_path / "out" / "seq.h5"))
    for name in ("shape", "root_orient", "root_transl", "pose", "object_rotation", "object_transl", "hands_gt"):
        assert np.allclose(getattr(back, name), getattr(seq, name), atol=1e-6), name
    assert np.array_equal(back.contact, seq.contact) and np.array_equal(back.phase, seq.phase)


def test_anny_and_other_rates(folder):
    fields = generic_fields(n_frames=13, body_model="anny", optional=False)
    fields["fps"] = 60.0
    seq = _read(write_generic(folder / "anny.npz", fields))
    assert seq.n_joints == 104 and seq.n_frames == 7 and seq.provenance["source_fps"] == "60"
    assert np.array_equal(seq.pose, fields["pose"][::2])
    fields["fps"] = 25.0
    seq = _read(write_generic(folder / "anny25.h5", fields))
    assert seq.n_frames == 15 and seq.fps == 30.0
    validate_sequence(seq)


def test_absolute_mesh_path_and_string_datasets(folder, tmp_path):
    fields = generic_fields(optional=False)
    fields["object_mesh"] = str(write_box_ply(tmp_path / "elsewhere" / "mesh.ply"))
    path = folder / "strings.h5"
    with h5py.File(path, "w") as f:
        for key, value in fields.items():
            f.create_dataset(key, data=value)  # strings as scalar datasets (bytes), fps as a dataset
    seq = _read(path)
    assert seq.object_mesh == str((tmp_path / "elsewhere" / "mesh.ply").resolve()) and seq.body_model == "smplx"


def test_listing_names_files_and_survives_unreadable_ones(folder):
    (folder / "sub").mkdir()
    (folder / "sub" / "b.h5").write_bytes(b"not hdf5")
    (folder / "a.npz").write_bytes(b"not a zip")
    (folder / "bad name.npz").write_bytes(b"")
    (folder / "notes.txt").write_text("x")
    entries = get_adapter("generic").list_sequences(folder)
    assert [e.id for e in entries] == ["a", "sub/b"]
    assert entries[1].path == folder / "sub" / "b.h5" and entries[1].object_id is None
    assert entries[0].object_id is None and entries[0].split is None
    (folder / "a.h5").write_bytes(b"")
    with pytest.raises(AdapterError, match="'a' is also"):
        GenericAdapter().list_sequences(folder)


def test_listing_reads_object_id_and_split(folder):
    fields = generic_fields(n_frames=4)
    write_generic(folder / "a.npz", {**fields, "split": "train"})
    write_generic(folder / "b.h5", {**fields, "split": "test"})  # strings as root attributes
    write_generic(folder / "c.npz", {**fields, "split": "holdout"})
    write_generic(folder / "d.npz", {**fields, "object_id": "../box"})
    write_generic(folder / "e.npz", {**fields, "object_mesh": "nowhere.ply"})
    write_generic(folder / "f.npz", {k: v for k, v in fields.items() if k != "object_id"})
    with h5py.File(folder / "g.h5", "w") as f:  # strings as scalar datasets (bytes)
        f.create_dataset("object_id", data=b"box")
        f.create_dataset("object_mesh", data=b"box.ply")
        f.create_dataset("split", data=b"val")
    listed = {e.id: (e.object_id, e.split) for e in GenericAdapter().list_sequences(folder)}
    assert listed == {
        "a": ("box", "train"),
        "b": ("box", "test"),
        "c": ("box", None),  # the full read names the bad split
        "d": (None, None),
        "e": (None, None),  # no usable mesh: not shared, so its failure stays its own
        "f": (None, None),
        "g": ("box", "val"),
    }
    _expect(folder / "c.npz", "split", "'holdout' is not one of")


def test_listing_refuses_one_object_id_with_two_meshes(folder, tmp_path):
    fields = generic_fields(n_frames=4)
    write_generic(folder / "s1" / "a.npz", {**fields, "object_mesh": "../box.ply"})
    (folder / "s2").mkdir()
    (folder / "s2" / "box.ply").write_bytes((folder / "box.ply").read_bytes())  # a byte-identical copy is fine
    write_generic(folder / "s2" / "b.npz", fields)
    assert [e.object_id for e in GenericAdapter().list_sequences(folder)] == ["box", "box"]
    (folder / "s2" / "box.ply").write_bytes((folder / "box.ply").read_bytes() + b"\n")
    with pytest.raises(AdapterError, match=r"s1/a\.npz with the same object_id 'box'") as err:
        GenericAdapter().list_sequences(folder)
    assert err.value.field == "object_mesh" and err.value.path == str(folder / "s2" / "b.npz")


def test_split_reaches_the_provenance(folder):
    path = write_generic(folder / "seq.npz", {**generic_fields(n_frames=4), "split": "validation"})
    assert _read(path).provenance["split"] == "validation"
    (entry,) = GenericAdapter().list_sequences(folder)
    assert GenericAdapter().read(entry).provenance["split"] == "validation"
    assert "split" not in _read(write_generic(folder / "seq.npz", generic_fields(n_frames=4))).provenance
    _expect(_bad(folder, split=np.zeros(3)), "split", "must be a non-empty string")


def test_npz_member_subset_reads_only_those_members(tmp_path):
    evil = np.empty((), dtype=object)
    evil[()] = {"x": 1}
    path = tmp_path / "a.npz"
    np.savez(path, object_id="box", big=np.zeros(1000), evil=evil)
    assert list(load_npz_arrays(path, members=("object_id", "absent"))) == ["object_id"]
    with pytest.raises(PickleDataError, match="big: member of 8128 bytes exceeds 100"):
        load_npz_arrays(path, members=("big",), max_member_bytes=100)
    with pytest.raises(PickleDataError, match="numeric arrays only"):
        load_npz_arrays(path)


# -- one test per bad-input class --------------------------------------------------------------------------------------
def _bad(folder: Path, suffix: str = ".npz", **changes) -> Path:
    fields = generic_fields(n_frames=6)
    for key, value in changes.items():
        if value is None:
            fields.pop(key)
        else:
            fields[key] = value
    return write_generic(folder / f"bad{suffix}", fields)


def _expect(path: Path, field: str, match: str) -> AdapterError:
    with pytest.raises(AdapterError, match=match) as err:
        _read(path)
    assert err.value.path == str(path) and err.value.field == field, (err.value.path, err.value.field)
    return err.value


@pytest.mark.parametrize("suffix", [".npz", ".h5"])
def test_truncated_file(folder, suffix):
    path = _bad(folder, suffix)
    path.write_bytes(path.read_bytes()[:300])
    with pytest.raises(AdapterError, match="bad") as err:
        _read(path)
    assert err.value.path == str(path)


def test_unreadable_file(folder):
    path = folder / "garbage.h5"
    path.write_bytes(os.urandom(200))
    _expect(path, "<file>", "not a readable HDF5 file")


def test_missing_key(folder):
    _expect(_bad(folder, root_transl=None), "root_transl", "is missing")


def test_wrong_shape(folder):
    _expect(_bad(folder, pose=np.zeros((6, 53, 3))), "pose", r"shape \(6, 53, 3\), expected \('T', 54, 3\)")


def test_wrong_dtype(folder):
    _expect(_bad(folder, root_orient=np.full((6, 3), "a")), "root_orient", "dtype <U1")


def test_nan(folder):
    pose = generic_fields(n_frames=6)["pose"]
    pose[2, 5, 1] = np.nan
    _expect(_bad(folder, pose=pose), "pose", r"non-finite values \(first at index \[2, 5, 1\]\)")


def test_inf(folder):
    transl = np.zeros((6, 3))
    transl[4, 0] = np.inf
    _expect(_bad(folder, ".h5", object_transl=transl), "object_transl", "non-finite")


def test_zero_frames(folder):
    fields = generic_fields(n_frames=6)
    empty = {k: v[:0] for k, v in fields.items() if isinstance(v, np.ndarray) and k != "shape"}
    _expect(_bad(folder, **empty), "root_orient", "zero frames")


def test_missing_fps(folder):
    _expect(_bad(folder, ".h5", fps=None), "fps", "is missing")


def test_bad_fps(folder):
    _expect(_bad(folder, fps=np.array(-30.0)), "fps", "must be positive")


def test_fps_out_of_range(folder):
    _expect(_bad(folder, fps=np.array(0.001)), "fps", "outside the accepted")


def test_implausibly_large_values(folder):
    _expect(_bad(folder, object_rotvec=np.full((6, 3), 1e200), object_rotation=None), "object_rotvec", "beyond")


def test_missing_object_mesh(folder):
    _expect(_bad(folder, object_mesh="nowhere/mug.ply"), "object_mesh", "does not exist")


def test_mismatched_frame_counts(folder):
    _expect(_bad(folder, object_transl=np.zeros((5, 3))), "object_transl", "has 5 frames, root_orient has 6")


def test_object_rotation_that_is_not_a_rotation(folder):
    rotation = np.tile(np.eye(3), (6, 1, 1))
    rotation[3] = np.diag([1.0, 1.0, -1.0])  # a reflection
    _expect(_bad(folder, object_rotation=rotation), "object_rotation", "frame 3 is not a rotation matrix")
    rotation[3] = 1.1 * np.eye(3)
    _expect(_bad(folder, object_rotation=rotation), "object_rotation", "frame 3 is not a rotation matrix")


def test_both_or_neither_object_rotation(folder):
    _expect(_bad(folder, object_rotvec=np.zeros((6, 3))), "object_rotation", "exactly one")
    _expect(_bad(folder, object_rotation=None), "object_rotation", "exactly one")


def test_unknown_body_model_and_gender(folder):
    _expect(_bad(folder, body_model="smpl"), "body_model", "not one of")
    _expect(_bad(folder, gender="other"), "gender", "not one of")


def test_unsafe_object_id(folder):
    _expect(_bad(folder, object_id="../mug"), "object_id", "not a plain name")


def test_pickled_member_is_refused_without_unpickling(folder, tmp_path):
    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return os.system, (f"touch {marker}",)

    evil = np.empty((), dtype=object)
    evil[()] = Evil()
    _expect(_bad(folder, body_model=evil), "body_model", "numeric arrays only")
    assert not marker.exists()


# -- fuzzing -----------------------------------------------------------------------------------------------------------
_BASE = {**generic_fields(n_frames=5), "split": "test"}
_BASE_ROTVEC = generic_fields(n_frames=5, rotvec=True, optional=False)


def _fuzz_once(data, workdir: Path) -> None:
    fields = copy.deepcopy(data.draw(st.sampled_from([_BASE, _BASE_ROTVEC]), label="base"))
    for _ in range(data.draw(st.integers(0, 3), label="n_mutations")):
        key = data.draw(st.sampled_from(sorted(fields)), label="key")
        fields[key] = mutate_value(data, fields[key])
    fields = {k: v for k, v in fields.items() if v is not None}
    suffix = data.draw(st.sampled_from([".npz", ".h5"]), label="suffix")
    path = workdir / f"fuzz{suffix}"
    write_generic(path, fields, lenient=True)
    corrupt_file(data, path, flips=suffix == ".npz")  # random bytes in HDF5 can crash libhdf5 itself
    listed = listed_fields(path)  # never raises: one broken file must not break a dataset's listing
    assert set(listed) <= {"object_id", "object_mesh", "split"} and all(isinstance(v, str) for v in listed.values())
    try:
        seq = GenericAdapter().read(path)
    except ALLOWED as exc:
        assert str(path) in str(exc) or isinstance(exc, SmplxModelError)
    else:
        validate_sequence(seq)


@pytest.fixture(scope="module")
def workdir():
    with tempfile.TemporaryDirectory() as tmp:
        write_box_ply(Path(tmp) / "box.ply")
        yield Path(tmp)


# 300 here; the 10,000-example run is test_fuzz_generic_long (slow); bench reliability fuzzes every format
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_fuzz_generic(workdir, data):
    _fuzz_once(data, workdir)


@pytest.mark.slow
@settings(max_examples=10_000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_fuzz_generic_long(workdir, data):
    _fuzz_once(data, workdir)


# -- sequence ids ------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "raw",
    ["", "..", "../x", "a/../b", "/etc/passwd", "a//b", "a/", ".hidden", "a b", "a\\b", "C:x", "é", "x" * 201, None, 3],
)
def test_unsafe_ids_are_rejected(raw):
    with pytest.raises(AdapterError, match="not a safe id"):
        check_sequence_id(raw, "listing")


def test_safe_ids_map_inside_the_folder(tmp_path):
    assert check_sequence_id("s1/mug_drink_1") == "s1/mug_drink_1"
    assert sequence_path(tmp_path, "s1/mug_drink_1") == tmp_path / "s1" / "mug_drink_1.h5"
    assert sequence_path(tmp_path, "01/01/Seg_0", ".npz") == tmp_path / "01" / "01" / "Seg_0.npz"


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=40))
def test_any_accepted_id_stays_inside_the_folder(raw):
    folder = Path(tempfile.gettempdir()) / "results"
    try:
        path = sequence_path(folder, raw)
    except AdapterError:
        return
    assert path.resolve().is_relative_to(folder.resolve()) and ".." not in Path(raw).parts


@pytest.mark.parametrize("where", ["parent", "absolute", "symlink"])
def test_a_mesh_outside_the_dataset_folders_is_refused(tmp_path, where):
    root, outside = tmp_path / "dataset", tmp_path / "outside"
    mesh = write_box_ply(outside / "box.ply")
    fields = generic_fields(n_frames=6)
    if where == "symlink":
        root.mkdir()
        (root / "box.ply").symlink_to(mesh)  # inside by name, outside once followed
        fields["object_mesh"] = "box.ply"
    else:
        fields["object_mesh"] = "../outside/box.ply" if where == "parent" else str(mesh)
    path = write_generic(root / "seq.npz", fields)
    with pytest.raises(AdapterError, match=r"seq\.npz: field 'object_mesh': object mesh .* is outside the dataset"):
        GenericAdapter().read(path, mesh_roots=[root])
    seq = GenericAdapter().read(path, mesh_roots=[root, outside])  # a configured mesh folder
    assert seq.object_mesh == str(mesh.resolve())
    assert GenericAdapter().read(path).object_mesh == str(mesh.resolve())  # the API without roots: no check
