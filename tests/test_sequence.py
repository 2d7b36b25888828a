"""Canonical sequence file: round trips, atomic writes, and one test per bad-input class."""

import dataclasses

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from grip.data.sequence import (
    MODEL_JOINTS,
    Sequence,
    SequenceFormatError,
    read_sequence,
    validate_sequence,
    write_sequence,
)


def make_sequence(
    n_frames: int = 12, n_joints: int = 104, seed: int = 0, optional: bool = True, body_model: str = "anny"
) -> Sequence:
    rng = np.random.default_rng(seed)
    angles = rng.uniform(-np.pi, np.pi, n_frames)
    rot = np.zeros((n_frames, 3, 3))
    rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1] = (
        np.cos(angles),
        -np.sin(angles),
        np.sin(angles),
        np.cos(angles),
    )
    rot[:, 2, 2] = 1
    return Sequence(
        sequence_id="s1_mug_drink_1",
        body_model=body_model,
        shape=rng.uniform(0, 1, 6),
        root_orient=rng.normal(size=(n_frames, 3)),
        root_transl=rng.normal(size=(n_frames, 3)),
        pose=rng.normal(size=(n_frames, n_joints - 1, 3)),
        fps=30.0,
        object_id="mug",
        object_mesh="meshes/mug.ply",
        object_mesh_sha256="0123456789abcdef",
        object_rotation=rot,
        object_transl=rng.normal(size=(n_frames, 3)),
        hands_gt=rng.normal(size=(n_frames, 2, 15, 3)) if optional else None,
        contact=rng.uniform(size=(n_frames, 2)) > 0.5 if optional else None,
        phase=rng.integers(0, 6, n_frames).astype(np.int8) if optional else None,
        provenance={"source_file": "grab/s1/mug_drink_1.npz", "config_hash": "abc123"},
    )


def _assert_same(a: Sequence, b: Sequence) -> None:
    for f in dataclasses.fields(Sequence):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert y is not None and np.allclose(x, y, atol=1e-6), f.name  # stored as float32
        elif f.name == "provenance":
            assert {k: v for k, v in y.items() if k != "grip_version"} == x
        else:
            assert x == y, f.name


def test_round_trip_with_all_fields(tmp_path):
    seq = make_sequence()
    back = read_sequence(write_sequence(seq, tmp_path / "a.h5"))
    _assert_same(seq, back)
    assert back.provenance["grip_version"]
    assert back.joint_rotvec().shape == (12, 104, 3)


def test_round_trip_without_optional_fields(tmp_path):
    seq = make_sequence(optional=False)
    back = read_sequence(write_sequence(seq, tmp_path / "a.h5"))
    assert back.hands_gt is None and back.contact is None and back.phase is None
    _assert_same(seq, back)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    n_frames=st.integers(1, 40),
    model=st.sampled_from(sorted(MODEL_JOINTS)),
    seed=st.integers(0, 10_000),
    optional=st.booleans(),
)
def test_round_trip_property(tmp_path, n_frames, model, seed, optional):
    seq = make_sequence(n_frames, MODEL_JOINTS[model], seed, optional, body_model=model)
    _assert_same(seq, read_sequence(write_sequence(seq, tmp_path / f"{seed}.h5")))


def test_write_is_atomic_and_a_failed_write_keeps_the_old_file(tmp_path):
    path = write_sequence(make_sequence(), tmp_path / "a.h5")
    before = path.read_bytes()
    bad = dataclasses.replace(make_sequence(), pose=np.full((12, 103, 3), np.nan))
    with pytest.raises(SequenceFormatError):
        write_sequence(bad, path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.h5"]  # no temporary left behind


def _write_then_edit(tmp_path, edit) -> str:
    path = write_sequence(make_sequence(), tmp_path / "bad.h5")
    with h5py.File(path, "a") as f:
        edit(f)
    return str(path)


def _replace(name, value):
    def edit(f):
        del f[name]
        f[name] = value

    return edit


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda f: f.__delitem__("body/pose"), "body/pose"),
        (lambda f: f.__delitem__("object/transl"), "object/transl"),
        (_replace("body/pose", np.full((12, 103, 3), np.nan, np.float32)), "body/pose"),
        (_replace("body/root_transl", np.zeros((11, 3), np.float32)), "body/root_transl"),
        (_replace("body/root_orient", np.zeros((12, 4), np.float32)), "body/root_orient"),
        (_replace("body/pose", np.zeros((12, 103, 3), np.int32)), "body/pose"),
        (_replace("object/rotation", np.ones((12, 3, 3), np.float32)), "object/rotation"),
        (_replace("contact/phase", np.full(12, 9, np.int8)), "contact/phase"),
        (lambda f: f.attrs.__setitem__("fps", -30.0), "fps"),
        (lambda f: f.attrs.__setitem__("fps", 0.0), "fps"),
        (lambda f: f.attrs.__setitem__("schema_version", 99), "schema_version"),
        (lambda f: f["body"].attrs.__setitem__("model", "mano"), "body/model"),
        (lambda f: f["object"].attrs.__delitem__("mesh_sha256"), "object/mesh_sha256"),
    ],
)
def test_bad_input_names_file_and_field(tmp_path, edit, field):
    path = _write_then_edit(tmp_path, edit)
    with pytest.raises(SequenceFormatError) as err:
        read_sequence(path)
    assert err.value.field == field and err.value.path == path
    assert path in str(err.value) and f"'{field}'" in str(err.value)


def test_zero_length_sequence_is_refused(tmp_path):
    seq = make_sequence(n_frames=1)
    empty = dataclasses.replace(
        seq,
        root_orient=seq.root_orient[:0],
        root_transl=seq.root_transl[:0],
        pose=seq.pose[:0],
        object_rotation=seq.object_rotation[:0],
        object_transl=seq.object_transl[:0],
        hands_gt=None,
        contact=None,
        phase=None,
    )
    with pytest.raises(SequenceFormatError, match="zero frames"):
        write_sequence(empty, tmp_path / "empty.h5")
    assert not (tmp_path / "empty.h5").exists()


def test_corrupt_and_missing_files(tmp_path):
    corrupt = tmp_path / "corrupt.h5"
    corrupt.write_bytes(b"\x89HDF\r\n" + b"\x00" * 100)
    with pytest.raises(SequenceFormatError, match="not a readable HDF5") as err:
        read_sequence(corrupt)
    assert str(corrupt) in str(err.value)
    with pytest.raises(SequenceFormatError, match="does not exist"):
        read_sequence(tmp_path / "nope.h5")
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f.attrs["schema"] = "something.else"
    with pytest.raises(SequenceFormatError, match="'schema'"):
        read_sequence(other)


def test_check_body_model_names_every_mismatch() -> None:
    """A sequence is for a body model when name, joint count and (gendered models) gender agree."""
    seq = make_sequence(n_joints=104)
    anny = type("Body", (), {"name": seq.body_model, "n_joints": 104})()
    seq.check_body_model(anny)  # no gender attribute: the sequence's own is accepted
    for name, n_joints, gender in [("smplx", 104, None), (seq.body_model, 55, None), (seq.body_model, 104, "female")]:
        body = type("Body", (), {"name": name, "n_joints": n_joints, **({"gender": gender} if gender else {})})()
        with pytest.raises(ValueError, match=f"sequence {seq.sequence_id!r} is a {seq.body_model}"):
            seq.check_body_model(body)


def test_a_value_that_float32_cannot_hold_fails_at_writing_not_at_reading(tmp_path):
    seq = make_sequence()
    seq.shape = np.array([0.5, 1e39, 0.5, 0.5, 0.5, 0.5])  # finite in float64, inf once stored as float32
    with pytest.raises(SequenceFormatError, match=r"field 'body/shape': has non-finite values"):
        write_sequence(seq, tmp_path / "a.h5")
    assert list(tmp_path.iterdir()) == []


def test_validation_refuses_what_float32_cannot_hold_before_any_writing():
    """Adapters validate their float64 result: a value past float32's range is their clear error, not a
    failure of the writer later (bench reliability: GRAB betas and generic shapes of 1e39)."""
    seq = make_sequence()
    seq.shape = np.array([0.5, -4e38, 0.5, 0.5, 0.5, 0.5])
    with pytest.raises(SequenceFormatError, match=r"'body/shape': has values beyond float32's range.*index \[1\]"):
        validate_sequence(seq, "a.npz")
    seq.shape = np.array([0.5, 3.4e38, 0.5, 0.5, 0.5, 0.5])  # just inside
    validate_sequence(seq, "a.npz")


def test_the_reader_checks_the_joint_count_against_the_body_model(tmp_path):
    path = write_sequence(make_sequence(), tmp_path / "a.h5")
    with h5py.File(path, "a") as f:
        del f["body/pose"]
        f["body/pose"] = np.zeros((12, 10, 3), np.float32)
    with pytest.raises(SequenceFormatError, match=r"field 'body/pose': has 10 joints, a anny pose has 103"):
        read_sequence(path)


def test_the_same_sequence_gives_the_same_bytes(tmp_path):
    a = write_sequence(make_sequence(), tmp_path / "one" / "a.h5")
    b = write_sequence(make_sequence(), tmp_path / "two" / "a.h5")
    assert a.read_bytes() == b.read_bytes()
    with h5py.File(a) as f:
        assert "created_utc" not in f.attrs
