"""The sensors stage end to end: sequence files + cleaned mesh -> shards, equal to the in-memory features."""

import dataclasses

import numpy as np
import torch
import trimesh

from grip.data.sequence import Sequence, write_sequence
from grip.data.shards import iter_sequence, list_sequences, read_index
from grip.demo import BOX_HALF, make_demo_sequence
from grip.geometry.rotations import axis_angle_to_matrix
from grip.mesh.clean import clean_mesh
from grip.mesh.cleaned import distance_for_mesh
from grip.sensors import SensorConfig, compute_sensors
from grip.sensors.precompute import precompute_shards, unindexed


def test_shards_hold_the_in_memory_features_and_bad_files_are_skipped(tmp_path, anny, monkeypatch):
    monkeypatch.setenv("GRIP_CACHE_DIR", str(tmp_path / "cache"))
    raw = tmp_path / "box_raw.ply"
    trimesh.creation.box(extents=2 * BOX_HALF).export(raw)
    clean_mesh(raw, tmp_path / "box.ply")
    seq, _, _ = make_demo_sequence(anny, n_frames=40)
    seq.object_mesh = "box.ply"
    paths = [write_sequence(seq, tmp_path / "a.h5")]
    other = dataclasses.replace(seq, sequence_id="b", root_transl=seq.root_transl + 0.01)
    paths.append(write_sequence(other, tmp_path / "b.h5"))
    broken = tmp_path / "broken.h5"
    broken.write_bytes(b"not an hdf5 file")
    config = SensorConfig(hand_input="mean", n_future=5)
    report = precompute_shards([paths[0], broken, paths[1]], tmp_path / "shards", config, body=anny, progress=False)
    assert report.done == [seq.sequence_id, "b"]
    assert list(report.failed) == [str(broken)] and "not a readable HDF5" in report.failed[str(broken)]
    assert list_sequences(tmp_path / "shards") == {seq.sequence_id: 40, "b": 40}
    stored = iter_sequence(tmp_path / "shards", seq.sequence_id)
    expected = compute_sensors(anny, seq, distance_for_mesh(tmp_path / "box.ply"), config)
    assert np.abs(stored["proximity_sd"] - expected.proximity_sd).max() < 1e-6
    assert np.abs(stored["ambient"] - expected.ambient).max() < 1e-3  # float16 storage
    assert stored["future"].shape == (40, 2, 5, 2)
    assert stored["body_rot6d"].shape == (40, anny.n_joints, 6)
    assert stored["hands_gt_rot6d"].shape == (40, 2, 15, 6)
    assert (tmp_path / "cache" / "grip" / "distance").is_dir()  # the structure is cached per mesh
    # Ground-truth hands: their samples' distances, as the in-memory sensors give them on those fingers.
    gt_fingers = axis_angle_to_matrix(torch.as_tensor(seq.hands_gt, dtype=anny.dtype))
    expected_gt = compute_sensors(anny, seq, distance_for_mesh(tmp_path / "box.ply"), config, fingers=gt_fingers)
    assert stored["proximity_gt_sd"].shape == (40, 2, 99)
    assert np.abs(stored["proximity_gt_sd"] - expected_gt.proximity_sd).max() < 1e-6
    assert np.abs(stored["proximity_gt_sd"] - stored["proximity_sd"]).max() > 0.005  # not the stage-1 hands
    assert np.allclose(stored["body_shape"], seq.shape[None].astype(np.float32))
    assert np.abs(stored["object_velocity"]).max() == 0.0  # the demo box does not move


def test_smplx_sequences_use_the_model_folder(tmp_path, smplx_dir, smplx_body, monkeypatch):
    """An SMPL-X sequence (on the FORMAT FIXTURE model) goes through the same stage with --smplx-dir."""

    monkeypatch.setenv("GRIP_CACHE_DIR", str(tmp_path / "cache"))
    raw = tmp_path / "box_raw.ply"
    trimesh.creation.box(extents=2 * BOX_HALF).export(raw)
    clean_mesh(raw, tmp_path / "box.ply")
    T = 8
    rot = smplx_body.identity_rotations(1)
    wrist = smplx_body.hand_poser().pose(rot, torch.zeros(1, 3, dtype=rot.dtype))
    centre = wrist.middle_base[0, 1].double().numpy() + np.array([0.0, 0.0, -0.08])
    seq = Sequence(
        sequence_id="smplx_take",
        body_model="smplx",
        shape=np.zeros(10),
        root_orient=np.zeros((T, 3)),
        root_transl=np.zeros((T, 3)),
        pose=np.zeros((T, 54, 3)),
        fps=30.0,
        object_id="box",
        object_mesh="box.ply",
        object_mesh_sha256="",
        object_rotation=np.tile(np.eye(3), (T, 1, 1)),
        object_transl=np.tile(centre, (T, 1)),
    )
    path = write_sequence(seq, tmp_path / "smplx_take.h5")
    without = precompute_shards([path], tmp_path / "none", SensorConfig(), progress=False)
    assert "smpl-x.is.tue.mpg.de" in without.failed[str(path)]  # no model folder: says what to download
    report = precompute_shards([path], tmp_path / "shards", SensorConfig(), smplx_dir=smplx_dir, progress=False)
    assert report.done == ["smplx_take"] and not report.failed
    stored = iter_sequence(tmp_path / "shards", "smplx_take")
    assert stored["body_rot6d"].shape == (T, 55, 6)
    assert 0.0 < float(stored["proximity"][:, 1].max()) <= 1.0  # the right hand is near the box


def test_extending_a_training_set_precomputes_only_the_new_sequences(tmp_path, anny, monkeypatch):
    """unindexed(): ids already in a shard folder of the parent are skipped; new and unreadable files are not."""

    monkeypatch.setenv("GRIP_CACHE_DIR", str(tmp_path / "cache"))
    trimesh.creation.box(extents=2 * BOX_HALF).export(tmp_path / "box_raw.ply")
    clean_mesh(tmp_path / "box_raw.ply", tmp_path / "box.ply")
    seq, _, _ = make_demo_sequence(anny, n_frames=20)
    seq.object_mesh = "box.ply"
    first = write_sequence(seq, tmp_path / "a.h5")
    second = write_sequence(dataclasses.replace(seq, sequence_id="b"), tmp_path / "b.h5")
    broken = tmp_path / "broken.h5"
    broken.write_bytes(b"not an hdf5 file")
    parent, config = tmp_path / "training", SensorConfig(n_future=5)
    assert unindexed([first, second], parent) == [first, second]  # nothing indexed yet
    precompute_shards([first], parent / "base", config, body=anny, progress=False)
    todo = unindexed([first, second, broken], parent)
    assert todo == [second, broken]
    precompute_shards([second], parent / "extra_01", config, body=anny, progress=False)
    assert unindexed([first, second], parent) == []
    assert set(read_index(parent)["sequences"]) == {seq.sequence_id, "b"}  # one merged training set
