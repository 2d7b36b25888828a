"""MoGaze adapter on FORMAT FIXTURE files: skeleton FK, object poses, the body fit, listing, bad input, fuzzing.

MoGaze is licensed and absent: the files here are written in its layout (humoro's HDF5
trajectory format) with synthetic values. The bone offsets are those third-party MoGaze
loaders quote for the dataset's skeleton; every angle is made up.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import tempfile
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from grip.data.adapters import AdapterError, MogazeAdapter, get_adapter
from grip.data.adapters.mogaze import (
    ANNY_MAP,
    COLUMNS,
    PARENTS,
    SKELETON,
    euler_xyz_to_matrix,
    load_recording,
    skeleton_fk,
)
from grip.data.fit import FitConfig, fit_joints, joint_positions
from grip.data.sequence import read_sequence, validate_sequence, write_sequence
from tests.adapters.formats import (
    BOX_VERTICES,
    DELETE,
    corrupt_file,
    get_path,
    leaf_paths,
    mutate_value,
    set_path,
    write_box_ply,
)

# humoro's prismatic joints (bone offsets, metres) with the values third-party loaders give for MoGaze.
OFFSETS = {
    "pelvisTransZ": 0.074,
    "torsoTransZ": 0.201,
    "neckTransZ": 0.234,
    "headTransY": -0.018,
    "headTransZ": 0.140,
    "linnerShoulderTransX": 0.036,
    "linnerShoulderTransZ": 0.183,
    "lShoulderTransX": 0.153,
    "lElbowTransX": 0.243,
    "lWristTransX": 0.267,
    "lWristTransY": -0.002,
    "rinnerShoulderTransX": -0.036,
    "rinnerShoulderTransZ": 0.183,
    "rShoulderTransX": -0.153,
    "rElbowTransX": -0.243,
    "rWristTransX": -0.267,
    "rWristTransY": -0.002,
    "lHipTransX": 0.090,
    "lKneeTransZ": -0.383,
    "lAnkleTransZ": -0.354,
    "lToeTransY": -0.135,
    "lToeTransZ": -0.059,
    "rHipTransX": -0.090,
    "rKneeTransZ": -0.383,
    "rAnkleTransZ": -0.354,
    "rToeTransY": -0.135,
    "rToeTransZ": -0.059,
}


# -- format fixtures ---------------------------------------------------------------------------------------------------
def human_data(n_frames: int = 40, seed: int = 0) -> np.ndarray:
    """(T, 66) joint values: a walk-like drift of the root, every joint angle moving smoothly within +-0.25 rad."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, n_frames)[:, None]
    data = np.zeros((n_frames, len(COLUMNS)))
    data[:, 0:3] = np.array([1.0, 2.0, 0.95]) + t * np.array([0.3, 0.1, 0.0])
    data[:, 3:6] = np.array([0.0, 0.0, 0.3]) + t * np.array([0.0, 0.0, 0.6])
    start, end = rng.uniform(-0.25, 0.25, (2, 60))
    data[:, 6:] = start + (end - start) * t
    return data


def unit_quaternions(rng: np.random.Generator, n_frames: int) -> np.ndarray:
    quat = rng.normal(size=(n_frames, 4))
    return quat / np.linalg.norm(quat, axis=1, keepdims=True)


def object_track(n_frames: int = 40, seed: int = 1) -> np.ndarray:
    """(T, 7) position + unit quaternion (x, y, z, w)."""
    rng = np.random.default_rng(seed)
    return np.concatenate([rng.normal(0.0, 0.5, (n_frames, 3)), unit_quaternions(rng, n_frames)], axis=1)


def recording_content(n_frames: int = 40) -> dict:
    """What the two files of a recording hold (nested: file -> dataset -> values / attributes)."""
    return {
        "human": {
            "data": human_data(n_frames),
            "attrs": {"keys_fixed": list(OFFSETS), "values_fixed": list(OFFSETS.values()), "startframe": 0},
        },
        "objects": {"cup_red": object_track(n_frames), "plate_blue": object_track(n_frames, seed=2)},
    }


def _attribute(node: h5py.HLObject, key: str, value, lenient: bool) -> None:
    try:
        node.attrs[key] = value
    except (TypeError, ValueError):
        if not lenient:
            raise


def write_recording(folder: Path, content: dict, name: str = "p1_1", lenient: bool = False) -> tuple[Path, Path]:
    """``<name>_human_data.hdf5`` (dataset ``data`` + attributes) and ``<name>_object_data.hdf5`` (``bodies/*``)."""
    folder.mkdir(parents=True, exist_ok=True)
    human, objects = folder / f"{name}_human_data.hdf5", folder / f"{name}_object_data.hdf5"
    with h5py.File(human, "w") as f:
        part = content.get("human")
        if isinstance(part, dict) and isinstance(part.get("data"), np.ndarray) and part["data"].dtype.kind in "biuf":
            dataset = f.create_dataset("data", data=part["data"])
            for key, value in (part.get("attrs") or {}).items() if isinstance(part.get("attrs"), dict) else ():
                _attribute(dataset, key, value, lenient)
        elif not lenient:
            raise ValueError("human data must be a numeric array")
    with h5py.File(objects, "w") as f:
        bodies = f.create_group("bodies")
        for key, value in (content.get("objects") or {}).items() if isinstance(content.get("objects"), dict) else ():
            try:
                bodies.create_dataset(key, data=value)
            except (TypeError, ValueError):
                if not lenient:
                    raise
    return human, objects


# -- the skeleton ------------------------------------------------------------------------------------------------------
def test_euler_convention_is_intrinsic_xyz():
    angles = np.random.default_rng(0).uniform(-3, 3, (20, 3))
    assert np.allclose(euler_xyz_to_matrix(angles), Rotation.from_euler("XYZ", angles).as_matrix(), atol=1e-12)


def test_fk_of_a_straight_chain():
    """Root + 3 joints, unit offsets along x; 90 degrees about z, x, y at joints 0, 1, 2."""
    parents = (-1, 0, 1, 2)
    offsets = np.array([[0.0, 0, 0], [1, 0, 0], [1, 0, 0], [1, 0, 0]])
    angles = np.array([[0, 0, np.pi / 2], [np.pi / 2, 0, 0], [0, np.pi / 2, 0], [0, 0, 0]])[None]
    positions, rotations = skeleton_fk(parents, offsets, euler_xyz_to_matrix(angles), np.array([[0.5, 0.0, 1.0]]))
    expected = np.array([[0, 0, 0], [0, 1, 0], [0, 2, 0], [-1, 2, 0]]) + np.array([0.5, 0.0, 1.0])
    assert np.allclose(positions[0], expected, atol=1e-12)
    assert np.allclose(rotations[0, 3] @ [1, 0, 0], [-1, 0, 0], atol=1e-12)


def test_file_layout_zero_pose_and_description(tmp_path):
    content = recording_content(n_frames=3)
    content["human"]["data"][:, 3:] = 0.0  # the zero pose: the URDF's T-pose
    human, objects = write_recording(tmp_path, content)
    rec = load_recording(human, objects, "cup_red")
    base = content["human"]["data"][0, :3]
    wrist = base + np.array([0.036 + 0.153 + 0.243 + 0.267, -0.002, 0.074 + 0.201 + 0.183])
    assert np.allclose(rec.positions[0, SKELETON.index("lWrist")], wrist, atol=1e-12)
    assert np.allclose(rec.positions[0, SKELETON.index("rToe")], base + np.array([-0.09, -0.135, -0.796]))
    assert np.allclose(rec.offsets[SKELETON.index("head")], [0.0, -0.018, 0.140])

    shuffled = recording_content(n_frames=3)
    order = np.random.default_rng(1).permutation(len(COLUMNS))
    shuffled["human"]["data"] = content["human"]["data"][:, order]
    shuffled["human"]["attrs"]["description"] = [COLUMNS[i] for i in order]
    again = load_recording(*write_recording(tmp_path / "b", shuffled), "cup_red")
    assert np.allclose(again.positions, rec.positions, atol=1e-12)


def test_object_quaternion_is_xyzw(tmp_path):
    content = recording_content(n_frames=2)
    half = np.sqrt(0.5)
    content["objects"]["cup_red"] = np.array([[0.1, 0.2, 0.3, 0.0, 0.0, half, half]] * 2)  # 90 deg about z
    rec = load_recording(*write_recording(tmp_path, content), "cup_red")
    assert np.allclose(rec.object_rotation[0], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    world = BOX_VERTICES @ rec.object_rotation[0].T + rec.object_transl[0]  # v_world = R v + t
    assert np.allclose(world[0], [0.1 + 0.04, 0.2 - 0.03, 0.3 - 0.05])


def test_body_named_through_scene_xml(tmp_path):
    content = recording_content(n_frames=2)
    content["objects"] = {"body 7": content["objects"]["cup_red"]}
    human, objects = write_recording(tmp_path, content)
    (tmp_path / "scene.xml").write_text('<scene><body id="7" name="cup_red"><color>1 0 0 1</color></body></scene>')
    rec = load_recording(human, objects, "cup_red", tmp_path / "scene.xml")
    assert rec.object_key == "body 7"
    assert np.allclose(rec.object_transl, content["objects"]["body 7"][:, :3])


# -- the fit -----------------------------------------------------------------------------------------------------------
def anny_motion(anny, n_frames: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A known Anny motion in the fit's own parameters: (T, J, 3) axis-angles, (T, 3) translations."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, n_frames)[:, None]
    rotvec = np.zeros((n_frames, anny.n_joints, 3))
    for free in ANNY_MAP.free:
        start, end = rng.uniform(-0.4, 0.4, (2, 3))
        values = start + (end - start) * t
        if free.axis is not None:  # a hinge: flexion only, 0.2 .. 0.6 rad
            values = (0.2 + np.abs(values[:, :1])) * np.asarray(free.axis)
        rotvec[:, anny.joint_names.index(free.joint)] = values
    rotvec[:, 0] = np.array([0.1, -0.2, 0.5]) + t * np.array([0.2, 0.1, 0.3])
    return rotvec, np.array([0.5, 0.2, 0.9]) + t * np.array([0.3, 0.0, 0.0])


def test_fit_recovers_a_pose_generated_by_the_body_model(anny):
    """Positions only (the map without its offsets): the phenotype and the pose come back. With the offsets the
    trunk no longer informs the phenotype (``tests/test_fit.py``), so only the match is checked then."""
    shape = np.array([0.3, 0.5, 0.5, 0.5, 0.7, 0.4])
    rotvec, translation = anny_motion(anny, 10)
    joints = [anny.joint_names.index(j) for j in ANNY_MAP.joints]
    targets = joint_positions(anny, shape, rotvec, translation)[:, joints]
    with_offsets = fit_joints(anny, targets, ANNY_MAP, FitConfig(shape_frames=10))
    assert ANNY_MAP.offsets and with_offsets.mean_error_mm < 0.5 and with_offsets.max_error_mm < 3.0
    plain = dataclasses.replace(ANNY_MAP, offsets=())
    fit = fit_joints(anny, targets, plain, FitConfig(shape_frames=10))
    assert np.abs(fit.shape - shape).max() < 0.02, fit.shape
    assert fit.mean_error_mm < 0.5 and fit.max_error_mm < 2.0, (fit.mean_error_mm, fit.max_error_mm)
    assert list(fit.joint_error_mm) == list(ANNY_MAP.names) and max(fit.joint_error_mm.values()) < 1.0
    fitted = joint_positions(anny, fit.shape, fit.rotvec, fit.translation)[:, joints]
    assert np.abs(fitted - targets).max() < 2e-3
    exact = fit_joints(anny, targets, plain, FitConfig(smooth_weight=0.0, prior_weight=0.0), shape=shape)
    assert exact.max_error_mm < 0.01  # without the regularisers the known pose is matched exactly
    chunked = fit_joints(anny, targets, plain, FitConfig(chunk_frames=3), shape=shape)  # 4 chunks, tied
    assert chunked.max_error_mm < 2.0 and np.abs(chunked.rotvec - fit.rotvec).max() < 0.05


# -- the adapter -------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def mogaze_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("mogaze")
    write_recording(root, recording_content(n_frames=37))
    write_box_ply(root / "meshes" / "cup_red.ply")
    return root


def test_read_fits_anny_and_reports_the_error(mogaze_root, tmp_path):
    adapter = MogazeAdapter(fit=FitConfig(iterations=20))
    seq = adapter.read(mogaze_root / "p1_1_human_data.hdf5", body="cup_red")
    assert seq.sequence_id == "p1_1/cup_red" and seq.fps == 30.0 and seq.n_frames == 10  # frames 0, 4, .., 36
    assert seq.body_model == "anny" and seq.n_joints == 104 and seq.shape.shape == (6,)
    assert ((seq.shape >= 0) & (seq.shape <= 1)).all()
    assert not seq.pose[:, [j - 1 for h in adapter._model().hands for j in h.finger_joints]].any()  # flat hands
    errors = json.loads(seq.provenance["fit_error_mm"])
    assert list(errors) == list(ANNY_MAP.names) and seq.provenance["source_fps"] == "120"
    assert float(seq.provenance["fit_mean_error_mm"]) < 40.0  # a different skeleton: cm, not mm
    rec = load_recording(mogaze_root / "p1_1_human_data.hdf5", mogaze_root / "p1_1_object_data.hdf5", "cup_red")
    assert np.allclose(seq.object_rotation, rec.object_rotation[::4], atol=1e-12)
    assert np.allclose(seq.object_transl, rec.object_transl[::4], atol=1e-12)
    fitted = joint_positions(adapter._model(), seq.shape, seq.joint_rotvec(), seq.root_transl)
    wrist = fitted[:, adapter._model().joint_names.index("wrist.L")]
    assert np.linalg.norm(wrist - rec.positions[::4, SKELETON.index("lWrist")], axis=-1).max() < 0.06
    validate_sequence(seq)
    back = read_sequence(write_sequence(seq, tmp_path / "p1_1" / "cup_red.h5"))
    assert (
        np.allclose(back.pose, seq.pose, atol=1e-6)
        and back.provenance["fit_error_mm"] == seq.provenance["fit_error_mm"]
    )


def test_shape_is_fitted_once_per_person(mogaze_root, tmp_path):
    write_recording(tmp_path, recording_content(n_frames=9), name="p1_2")
    write_box_ply(tmp_path / "meshes" / "cup_red.ply")
    adapter = MogazeAdapter(mesh_dir=tmp_path / "meshes", fit=FitConfig(iterations=5, shape_iterations=3))
    first = adapter.read(mogaze_root / "p1_1_human_data.hdf5", body="cup_red")
    second = adapter.read(tmp_path / "p1_2_human_data.hdf5", body="cup_red")
    assert np.array_equal(first.shape, second.shape) and second.provenance["fit_shape_from"] == "p1_1/cup_red"


def test_listing_reads_names_only(tmp_path):
    for name in ("p2_1", "p1_1", "p1_2"):
        (tmp_path / f"{name}_human_data.hdf5").write_bytes(b"never opened")
    (tmp_path / "scan_human_data.hdf5").write_bytes(b"")
    (tmp_path / "p1_1_gaze_data.hdf5").write_bytes(b"")
    entries = get_adapter("mogaze", objects=("jug", "cup_red")).list_sequences(tmp_path)
    assert [e.id for e in entries] == [
        "p1_1/cup_red",
        "p1_1/jug",
        "p1_2/cup_red",
        "p1_2/jug",
        "p2_1/cup_red",
        "p2_1/jug",
    ]
    assert (entries[0].object_id, entries[0].subject, entries[0].path.name) == ("cup_red", "p1", "p1_1_human_data.hdf5")


def test_only_anny_has_a_map():
    with pytest.raises(ValueError, match="anny"):
        MogazeAdapter(body_model="smplx")


# -- one test per bad-input class --------------------------------------------------------------------------------------
def _expect(tmp_path: Path, content: dict, which: str, field: str, match: str, body: str = "cup_red") -> None:
    human, objects = write_recording(tmp_path, content, lenient=True)
    with pytest.raises(AdapterError, match=match) as err:
        load_recording(human, objects, body)
    path = human if which == "human" else objects
    assert err.value.path == str(path) and err.value.field == field, (err.value.path, err.value.field)


def test_missing_dataset(tmp_path):
    content = recording_content(4)
    content["human"]["data"] = "absent"
    _expect(tmp_path, content, "human", "data", "is missing")


def test_wrong_width(tmp_path):
    content = recording_content(4)
    content["human"]["data"] = content["human"]["data"][:, :65]
    _expect(tmp_path, content, "human", "data", r"expected \('T', 66\)")


def test_nan(tmp_path):
    content = recording_content(4)
    content["human"]["data"][2, 10] = np.nan
    _expect(tmp_path, content, "human", "data", r"index \[2, 10\]")
    content = recording_content(4)
    content["objects"]["cup_red"][1, 0] = np.nan
    _expect(tmp_path, content, "objects", "bodies/cup_red", "non-finite")


def test_zero_frames(tmp_path):
    content = recording_content(4)
    content["human"]["data"] = content["human"]["data"][:0]
    _expect(tmp_path, content, "human", "data", "zero frames")


def test_missing_object_body(tmp_path):
    _expect(tmp_path, recording_content(4), "objects", "bodies/jug", r"is missing \(bodies: \['cup_red'", body="jug")


def test_mismatched_frame_counts(tmp_path):
    content = recording_content(4)
    content["objects"]["cup_red"] = content["objects"]["cup_red"][:3]
    _expect(tmp_path, content, "objects", "bodies/cup_red", "has 3 frames, the human data has 4")


def test_non_unit_quaternion(tmp_path):
    content = recording_content(4)
    content["objects"]["cup_red"][2, 3:] *= 1.01
    _expect(tmp_path, content, "objects", "bodies/cup_red", "frame 2: quaternion norm 1.01")


def test_missing_bone_offsets(tmp_path):
    content = recording_content(4)
    del content["human"]["attrs"]["values_fixed"]
    _expect(tmp_path, content, "human", "data.attrs.values_fixed", "bone offsets")
    content = recording_content(4)
    keys = content["human"]["attrs"]["keys_fixed"]
    content["human"]["attrs"]["keys_fixed"] = [k.replace("lKneeTransZ", "lKneeScale") for k in keys]
    _expect(tmp_path, content, "human", "data.attrs.keys_fixed", "no offset for joint 'lKnee'")


def test_description_that_does_not_name_the_columns(tmp_path):
    content = recording_content(4)
    content["human"]["attrs"]["description"] = [f"q{i}" for i in range(66)]
    _expect(tmp_path, content, "human", "data.attrs.description", "missing")


def test_missing_files_and_mesh(tmp_path, mogaze_root):
    human, objects = write_recording(tmp_path, recording_content(4))
    objects.unlink()
    with pytest.raises(AdapterError, match="does not exist") as err:
        load_recording(human, objects, "cup_red")
    assert err.value.path == str(objects)
    with pytest.raises(AdapterError, match=r"meshes/plate_blue\.ply' does not exist") as err:
        MogazeAdapter().read(mogaze_root / "p1_1_human_data.hdf5", body="plate_blue")
    assert err.value.field == "object_mesh"
    with pytest.raises(AdapterError, match="name the object"):
        MogazeAdapter().read(mogaze_root / "p1_1_human_data.hdf5")
    (tmp_path / "x_object_data.hdf5").write_bytes(b"not hdf5")
    with pytest.raises(AdapterError, match="not a readable HDF5"):
        load_recording(human, tmp_path / "x_object_data.hdf5", "cup_red")


# -- fuzzing (parsing and validation; the fit is tested above) --------------------------------------------------------
@pytest.fixture(scope="module")
def fuzz_env():
    with tempfile.TemporaryDirectory() as tmp:
        base = recording_content(n_frames=5)
        yield Path(tmp), base, leaf_paths(base)


def _fuzz_once(data, fuzz_env) -> None:
    folder, base, paths = fuzz_env
    content = copy.deepcopy(base)
    for _ in range(data.draw(st.integers(0, 3), label="n_mutations")):
        path = data.draw(st.sampled_from(paths), label="path")
        try:
            value = get_path(content, path)
        except (KeyError, IndexError, TypeError):  # an earlier mutation removed or replaced its parent
            continue
        set_path(content, path, DELETE if data.draw(st.booleans(), label="delete") else mutate_value(data, value))
    human, objects = write_recording(folder, content, lenient=True)
    corrupt_file(data, data.draw(st.sampled_from([human, objects]), label="corrupt"))
    try:
        rec = load_recording(human, objects, "cup_red")
    except AdapterError as exc:
        assert str(human) in str(exc) or str(objects) in str(exc)
    else:
        assert np.isfinite(rec.positions).all() and np.isfinite(rec.object_rotation).all()
        det = np.linalg.det(rec.object_rotation)
        assert np.allclose(det, 1.0, atol=1e-6) and rec.positions.shape == (rec.n_frames, len(PARENTS), 3)
        assert torch.isfinite(torch.as_tensor(rec.object_transl)).all()


# 300 here; the 10,000-example run is test_fuzz_mogaze_long (slow); bench reliability fuzzes every format
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_fuzz_mogaze(fuzz_env, data):
    _fuzz_once(data, fuzz_env)


@pytest.mark.slow
@settings(max_examples=10_000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_fuzz_mogaze_long(fuzz_env, data):
    _fuzz_once(data, fuzz_env)
