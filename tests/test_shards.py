"""Feature shards: round trips across shards, training windows, DataLoader workers, atomic writes, bad input."""

from __future__ import annotations

import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from torch.utils.data import DataLoader

import grip
from grip.data.shards import (
    HALF_TOLERANCE,
    ShardConfig,
    ShardDataset,
    ShardFormatError,
    ShardWriter,
    iter_sequence,
    list_sequences,
    open_shard,
    read_provenance,
)

FRAMES = {"walk_0": 1, "mug_1": 3, "mug_2": 17, "cup_3": 40, "box_4": 64, "box_5": 100, "pan_6": 137, "bat_7": 9}
FEATURES = ["ambient", "proximity", "proximity_sd", "future", "hands_gt", "phase"]
SMALL = ShardConfig(max_bytes=40_000, chunk_frames=16)


def make_features(n_frames: int, seed: int) -> dict[str, np.ndarray]:
    """Small stand-ins for the real features: (T, 2, 32) ambient, (T, 2, 9) proximity, ... (T,) phase."""
    rng = np.random.default_rng(seed)
    dist = np.abs(rng.normal(0.1, 0.1, size=(n_frames, 2, 9)))
    return {
        "ambient": np.exp(-5 * rng.uniform(0, 1, size=(n_frames, 2, 32))).astype(np.float32),
        "proximity": np.exp(-50 * dist),  # float64 input, stored as float16
        "proximity_sd": (dist - 0.05).astype(np.float32),
        "future": rng.normal(size=(n_frames, 2, 10, 2)).astype(np.float32),
        "hands_gt": rng.normal(size=(n_frames, 2, 15, 6)).astype(np.float32),
        "phase": rng.integers(0, 6, n_frames).astype(np.int8),
    }


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> tuple[Path, dict[str, dict[str, np.ndarray]], list[Path]]:
    folder = tmp_path_factory.mktemp("shards")
    data = {sid: make_features(n, seed) for seed, (sid, n) in enumerate(FRAMES.items())}
    with ShardWriter(folder, SMALL, provenance={"mesh_hash": "m123", "sensor_config_hash": "s456"}) as writer:
        for sid, features in data.items():
            writer.add(sid, features, attrs={"input_hash": f"in-{sid}"})
    return folder, data, writer.close()


def expected_stored(name: str, arr: np.ndarray) -> np.ndarray:
    """What a window holds for feature ``name``: float16-rounded for the half-precision ones, float32."""
    if name in SMALL.half_precision:
        return arr.astype(np.float16).astype(np.float32)
    return arr.astype(np.float32)


def test_round_trip_across_shards(written):
    folder, data, paths = written
    assert len(paths) >= 3
    assert sorted(p.name for p in folder.iterdir()) == sorted([*(p.name for p in paths), "index.json"])
    assert list_sequences(folder) == FRAMES
    for sid, features in data.items():
        back = iter_sequence(folder, sid, FEATURES)
        for name, arr in features.items():
            if name in SMALL.half_precision:
                assert back[name].dtype == np.float32
                assert np.max(np.abs(back[name] - arr)) <= HALF_TOLERANCE, (sid, name)
            else:
                assert back[name].dtype == arr.dtype and np.array_equal(back[name], arr), (sid, name)
    index = json.loads((folder / "index.json").read_text())
    assert index["config"] == SMALL.to_json() and index["n_frames"] == sum(FRAMES.values())
    assert index["features"]["ambient"] == {"shape": [2, 32], "dtype": "float16"}
    assert index["features"]["hands_gt"] == {"shape": [2, 15, 6], "dtype": "float32"}
    assert [s["file"] for s in index["shards"]] == [p.name for p in paths]
    assert all(s["uncompressed_bytes"] <= SMALL.max_bytes for s in index["shards"] if len(s["sequences"]) > 1)


def test_provenance_and_dtypes_in_the_files(written):
    paths = written[2]
    for path in paths:
        with open_shard(path, FEATURES) as f:
            assert f.attrs["grip_version"] == grip.__version__
            assert f.attrs["provenance_mesh_hash"] == "m123"
            for sid, group in f["sequences"].items():
                assert read_provenance(group) == {
                    "grip_version": grip.__version__,
                    "mesh_hash": "m123",
                    "sensor_config_hash": "s456",
                }
                assert group.attrs["input_hash"] == f"in-{sid}"
                assert group.attrs["n_frames"] == FRAMES[sid]
                assert group["ambient"].dtype == np.float16 and group["proximity_sd"].dtype == np.float32
                assert group["ambient"].chunks == (min(16, FRAMES[sid]), 2, 32)


@pytest.mark.parametrize(("past", "future"), [(1, 10), (0, 0), (4, 2)])
def test_windows_match_numpy(written, past, future):
    folder, data, _ = written
    ds = ShardDataset(folder, FEATURES, past=past, future=future)
    assert len(ds) == sum(FRAMES.values())
    rng = np.random.default_rng(past * 100 + future)
    indices = []
    for s, sid in enumerate(ds.sequences):  # both ends of every sequence, plus random frames
        start = sum(FRAMES[x] for x in ds.sequences[:s])
        indices += [start, start + 1, start + FRAMES[sid] - 2, start + FRAMES[sid] - 1]
    indices = [i for i in indices if 0 <= i < len(ds)] + list(rng.integers(0, len(ds), 60))
    for i in rng.permutation(indices):
        item = ds[int(i)]
        s, t = int(item["sequence_index"]), int(item["frame"])
        sid = ds.sequences[s]
        frames = np.clip(np.arange(t - past, t + future + 1), 0, FRAMES[sid] - 1)
        for name in FEATURES:
            want = expected_stored(name, data[sid][name])[frames]
            assert item[name].dtype == torch.float32 and item[name].shape == (past + 1 + future, *want.shape[1:])
            np.testing.assert_array_equal(item[name].numpy(), want, err_msg=f"{sid} t={t} {name}")


def test_window_edges_and_locate(written):
    folder, data, _ = written
    ds = ShardDataset(folder, ["proximity_sd"], past=1, future=10, sequences=["walk_0", "mug_1"])
    assert len(ds) == 4 and ds.locate(0) == (0, 0) and ds.locate(1) == (1, 0) and ds.locate(-1) == (1, 2)
    single = ds[0]["proximity_sd"].numpy()
    assert np.array_equal(single, np.repeat(data["walk_0"]["proximity_sd"][:1], 12, axis=0))
    last = ds[3]["proximity_sd"].numpy()  # frame 2 of 3: frames 1, 2, then 2 repeated
    assert np.array_equal(last, data["mug_1"]["proximity_sd"][[1] + [2] * 11])
    with pytest.raises(IndexError):
        ds[4]
    with pytest.raises(KeyError, match="nope"):
        ShardDataset(folder, ["ambient"], sequences=["nope"])
    with pytest.raises(ShardFormatError, match="'missing_feature'"):
        ShardDataset(folder, ["missing_feature"])


def test_dataloader_workers_give_the_same_batches(written):
    folder, _, _ = written
    ds = ShardDataset(folder, ["ambient", "proximity_sd", "phase"], past=1, future=10, max_open_files=2)
    ds[len(ds) - 1]  # the parent holds an open file now: workers must not use it

    def batches(workers: int) -> list[dict[str, torch.Tensor]]:
        gen = torch.Generator().manual_seed(7)
        loader = DataLoader(ds, batch_size=32, shuffle=True, generator=gen, num_workers=workers)
        return list(loader)

    serial, parallel = batches(0), batches(2)
    assert len(serial) == len(parallel) == -(-len(ds) // 32)
    for a, b in zip(serial, parallel, strict=True):
        assert a.keys() == b.keys()
        for key in a:
            assert torch.equal(a[key], b[key]), key


def test_bounded_open_files_and_cache(written):
    ds = ShardDataset(written[0], ["ambient", "hands_gt"], max_open_files=2, cache_bytes=20_000)
    for i in np.random.default_rng(0).integers(0, len(ds), 300):
        ds[int(i)]
        assert len(ds._files) <= 2 and ds._blocks.nbytes <= 20_000
    clone = pickle.loads(pickle.dumps(ds))  # what spawn-started workers receive: no open handles
    assert len(clone._files) == 0
    item = clone[5]
    assert torch.equal(item["hands_gt"], ds[5]["hands_gt"])
    ds.close()
    assert len(ds._files) == 0


def copy_of(folder: Path, tmp_path: Path) -> Path:
    target = tmp_path / "copy"
    shutil.copytree(folder, target)
    return target


def sequence_in(folder: Path, shard: str) -> str:
    index = json.loads((folder / "index.json").read_text())
    return next(s["sequences"][0] for s in index["shards"] if s["file"] == shard)


@pytest.mark.parametrize("damage", ["garbage", "truncated"])
def test_damaged_shard_names_the_file(written, tmp_path, damage):
    folder = copy_of(written[0], tmp_path)
    path = folder / "shard-00001.h5"
    raw = path.read_bytes()
    path.write_bytes(b"this is not an HDF5 file\n" * 400 if damage == "garbage" else raw[: len(raw) // 2])
    with pytest.raises(ShardFormatError, match=r"shard-00001\.h5") as info:
        open_shard(path)
    assert info.value.path == str(path)
    sid = sequence_in(folder, "shard-00001.h5")
    with pytest.raises(ShardFormatError, match=r"shard-00001\.h5"):
        iter_sequence(folder, sid)
    ds = ShardDataset(folder, ["ambient"], sequences=[sid])
    with pytest.raises(ShardFormatError, match=r"shard-00001\.h5"):
        ds[0]


def test_corrupted_chunk_fails_its_checksum(written, tmp_path):
    folder = copy_of(written[0], tmp_path)
    path = folder / "shard-00000.h5"
    sid = sequence_in(folder, "shard-00000.h5")
    with h5py.File(path, "r") as f:
        offset = f["sequences"][sid]["hands_gt"].id.get_chunk_info(0).byte_offset
    raw = bytearray(path.read_bytes())
    raw[offset + 8 : offset + 40] = bytes(32)
    path.write_bytes(bytes(raw))
    with pytest.raises(ShardFormatError, match=rf"shard-00000.h5: sequence '{sid}', feature 'hands_gt'"):
        iter_sequence(folder, sid, ["hands_gt"])


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda f, sid: f.attrs.__setitem__("schema", "grip.sequence"), "schema"),
        (lambda f, sid: f.attrs.__setitem__("schema_version", 2), "schema_version"),
        (lambda f, sid: f.attrs.__setitem__("complete", False), "complete"),
        (lambda f, sid: f["sequences"][sid].__delitem__("future"), "feature 'future': is missing"),
    ],
)
def test_wrong_schema_or_missing_feature(written, tmp_path, edit, message):
    folder = copy_of(written[0], tmp_path)
    path = folder / "shard-00002.h5"
    sid = sequence_in(folder, "shard-00002.h5")
    with h5py.File(path, "r+") as f:
        edit(f, sid)
    with pytest.raises(ShardFormatError, match=message) as info:
        open_shard(path).close()
    assert "shard-00002.h5" in str(info.value)


def test_required_feature_missing(written):
    with pytest.raises(ShardFormatError, match=r"shard-00000.h5: sequence '\w+', feature 'contact': is missing"):
        open_shard(written[2][0], ["ambient", "contact"])


def test_missing_or_broken_index(tmp_path):
    with pytest.raises(ShardFormatError, match=r"index\.json"):
        list_sequences(tmp_path)
    (tmp_path / "index.json").write_text("{not json")
    with pytest.raises(ShardFormatError, match=r"index\.json"):
        ShardDataset(tmp_path, ["ambient"])


def final_names(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if not p.name.startswith("."))


def test_exception_inside_the_writer_leaves_no_file(tmp_path):
    with pytest.raises(RuntimeError, match="boom"), ShardWriter(tmp_path, SMALL) as writer:
        for seed, (sid, n) in enumerate(FRAMES.items()):
            writer.add(sid, make_features(n, seed))
        assert len(writer._pending) >= 2  # finished shards exist, still under temporary names
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_killed_writer_leaves_no_final_name(tmp_path):
    script = f"""
import os, signal
from tests.test_shards import FRAMES, SMALL, make_features
from grip.data.shards import ShardWriter
writer = ShardWriter({str(tmp_path)!r}, SMALL)
for seed, (sid, n) in enumerate(FRAMES.items()):
    writer.add(sid, make_features(n, seed))
    if len(writer._pending) >= 2:
        os.kill(os.getpid(), signal.SIGKILL)
"""
    root = Path(__file__).resolve().parents[1]
    done = subprocess.run([sys.executable, "-c", script], cwd=root, capture_output=True, timeout=60)
    assert done.returncode == -signal.SIGKILL, done.stderr.decode()
    assert final_names(tmp_path) == []
    assert any(p.name.startswith(".shard-00000.h5.tmp-") for p in tmp_path.iterdir())


def good(n: int = 5) -> dict[str, np.ndarray]:
    return {"ambient": np.full((n, 2, 4), 0.5, np.float32), "proximity_sd": np.zeros((n, 3), np.float32)}


@pytest.mark.parametrize(
    ("sid", "features", "message"),
    [
        ("a", good(), "sequence 'a': was already added"),
        (
            "b",
            {**good(), "proximity_sd": np.full((5, 3), np.nan, np.float32)},
            "'b', feature 'proximity_sd'.*non-finite",
        ),
        ("c", {**good(), "future": np.full((5, 2), np.inf)}, "'c', feature 'future'.*non-finite"),
        ("d", {**good(), "proximity_sd": np.zeros((4, 3), np.float32)}, "'d', feature 'proximity_sd'.*T = 4"),
        ("e", good(0), "'e', feature 'ambient'.*T = 0"),
        ("f", {"ambient": np.float32(0.5)}, "'f', feature 'ambient'.*scalar"),
        ("g", {}, "'g'.*no features"),
        ("h", {**good(), "proximity_sd": np.zeros((5, 4), np.float32)}, r"'h', feature 'proximity_sd'.*\(4,\)"),
        ("i", {**good(), "ambient": np.full((5, 2, 4), 1234.567)}, "'i', feature 'ambient'.*float16"),
        ("j", {**good(), "label": np.array(["x"] * 5)}, "'j', feature 'label'.*dtype"),
        ("k", {**good(), "bad/name": np.zeros(5)}, "feature name.*'bad/name'"),
        ("x//y", good(), "sequence id.*'x//y'"),
        ("../y", good(), r"sequence id.*'\.\./y'"),
        ("", good(), "sequence id.*''"),
    ],
)
def test_bad_input_raises_and_the_writer_goes_on(tmp_path, sid, features, message):
    with ShardWriter(tmp_path, SMALL) as writer:
        writer.add("a", good())
        with pytest.raises(ShardFormatError, match=message) as info:
            writer.add(sid, features)
        assert str(tmp_path) in str(info.value)
        writer.add("z", good(2))
    assert list_sequences(tmp_path) == {"a": 5, "z": 2}


ID_PART = st.text(alphabet="a%2F_.1", min_size=1, max_size=4).filter(lambda part: part not in (".", ".."))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.lists(ID_PART, min_size=1, max_size=3).map("/".join), min_size=1, max_size=6, unique=True))
def test_nested_ids_round_trip_through_the_shards(tmp_path, ids):
    """GRAB / InterCap ids nest with '/' ('s1/mug_drink_1'); each reads back under its own id, its own data,
    even where escaping could collide ('a/b' against 'a%2Fb')."""
    folder = Path(tempfile.mkdtemp(dir=tmp_path))
    shutil.rmtree(folder)
    with ShardWriter(folder, SMALL) as writer:
        for k, sid in enumerate(ids):
            writer.add(sid, {"ambient": np.full((3, 2, 4), k / 10, np.float32)})
    assert list(list_sequences(folder)) == ids
    for k, sid in enumerate(ids):
        np.testing.assert_allclose(iter_sequence(folder, sid)["ambient"], k / 10, atol=1e-3)


def test_reserved_attribute_refused_and_existing_folder_refused(tmp_path):
    with ShardWriter(tmp_path / "one", SMALL) as writer, pytest.raises(ShardFormatError, match=r"'n_frames'.*reserved"):
        writer.add("a", good(), attrs={"n_frames": "3"})
    assert writer.close() == [] and list_sequences(tmp_path / "one") == {}
    assert len(ShardDataset(tmp_path / "one", ["ambient"])) == 0
    with pytest.raises(FileExistsError):
        ShardWriter(tmp_path / "one")
    with pytest.raises(ValueError, match="compression"):
        ShardConfig(compression="zstd")


def test_one_sequence_larger_than_max_bytes_gets_its_own_shard(tmp_path):
    with ShardWriter(tmp_path, ShardConfig(max_bytes=100)) as writer:
        for k in range(3):
            writer.add(f"s{k}", good(10))
    assert [p.name for p in writer.close()] == ["shard-00000.h5", "shard-00001.h5", "shard-00002.h5"]


SHAPES = st.lists(st.integers(1, 4), min_size=0, max_size=3).map(tuple)
KINDS = st.sampled_from(["float32", "half", "float64", "int16", "bool"])


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    specs=st.dictionaries(st.sampled_from(["a", "b", "c", "proximity"]), st.tuples(SHAPES, KINDS), min_size=1),
    frames=st.lists(st.integers(1, 30), min_size=1, max_size=4),
    compression=st.sampled_from(["lzf", "gzip", "none"]),
    chunk=st.integers(1, 8),
    max_bytes=st.integers(1, 4000),
    seed=st.integers(0, 2**16),
)
def test_round_trip_property(specs, frames, compression, chunk, max_bytes, seed):
    rng = np.random.default_rng(seed)
    half = tuple(name for name, (_, kind) in specs.items() if kind == "half")
    config = ShardConfig(max_bytes=max_bytes, compression=compression, half_precision=half, chunk_frames=chunk)
    data = {}
    for k, n in enumerate(frames):
        data[f"seq{k}"] = {name: random_array(rng, (n, *shape), kind) for name, (shape, kind) in specs.items()}
    with tempfile.TemporaryDirectory() as tmp, ShardWriter(tmp, config) as writer:
        for sid, features in data.items():
            writer.add(sid, features)
        writer.close()
        assert list_sequences(tmp) == {sid: n for sid, n in zip(data, frames, strict=True)}
        for sid, features in data.items():
            back = iter_sequence(tmp, sid)
            for name, arr in features.items():
                tol = HALF_TOLERANCE if name in half else 0.0
                want = arr.astype(np.float32) if arr.dtype.kind == "f" else arr
                assert back[name].dtype == want.dtype and back[name].shape == arr.shape
                assert np.all(np.abs(back[name].astype(np.float64) - want) <= tol), (sid, name)
        ds = ShardDataset(tmp, list(specs), past=2, future=3)
        i = int(rng.integers(0, len(ds)))
        item, (s, t) = ds[i], ds.locate(i)
        for name in specs:
            arr = iter_sequence(tmp, ds.sequences[s], [name])[name]
            back_window = arr[np.clip(np.arange(t - 2, t + 4), 0, len(arr) - 1)].astype(np.float32)
            assert np.array_equal(item[name].numpy(), back_window)
        ds.close()
    assert not os.path.exists(tmp)


def random_array(rng: np.random.Generator, shape: tuple[int, ...], kind: str) -> np.ndarray:
    if kind == "half":
        return rng.uniform(0, 1, shape).astype(np.float32)
    if kind in ("float32", "float64"):
        return rng.normal(size=shape).astype(kind)
    if kind == "int16":
        return rng.integers(-1000, 1000, shape).astype(np.int16)
    return rng.uniform(size=shape) > 0.5


# -- a folder of shard folders (the workflow's per-sequence sensors) reads as one ----------------


def _per_sequence_folders(root: Path, data: dict[str, dict[str, np.ndarray]], config: ShardConfig = SMALL) -> None:
    """One shard folder per sequence, nested like sequence ids with a '/' ("s1/<id>")."""
    for sid, features in data.items():
        with ShardWriter(root / "s1" / sid, config, provenance={"sensor_config": "s456"}) as writer:
            writer.add(sid, features)


def test_folder_of_shard_folders_reads_as_one(written, tmp_path):
    folder, data, _ = written
    root = tmp_path / "sensors"
    _per_sequence_folders(root, data)
    (root / "s1" / "unfinished").mkdir()  # a sequence still being written: no index yet, not part of it
    assert list_sequences(root) == {sid: FRAMES[sid] for sid in sorted(FRAMES)}
    merged, single = ShardDataset(root, FEATURES, 1, 3), ShardDataset(folder, FEATURES, 1, 3)
    assert len(merged) == len(single)
    for i in range(0, len(merged), 7):  # every 7th window equals the one-folder reading of the same frame
        s, t = merged.locate(i)
        j = single.sequences.index(merged.sequences[s])
        start = int(single._ends[j] - single._frames[j])
        a, b = merged[i], single[start + t]
        assert all(torch.equal(a[name], b[name]) for name in FEATURES)
    back = iter_sequence(root, "mug_2", ["hands_gt"])["hands_gt"]
    assert np.array_equal(back, data["mug_2"]["hands_gt"])


def test_merged_folders_must_agree(written, tmp_path):
    _, data, _ = written
    root = tmp_path / "sensors"
    _per_sequence_folders(root, {"mug_1": data["mug_1"]})
    other = ShardConfig(max_bytes=40_000, chunk_frames=8)
    with ShardWriter(root / "s2" / "x", other, provenance={"sensor_config": "s456"}) as writer:
        writer.add("box_4", data["box_4"])
    with pytest.raises(ShardFormatError, match=r"s2/x/index.json: config: differs from s1/mug_1"):
        list_sequences(root)
    shutil.rmtree(root / "s2")
    with ShardWriter(root / "s2" / "x", SMALL, provenance={"sensor_config": "s456"}) as writer:
        writer.add("mug_1", data["mug_1"])
    with pytest.raises(ShardFormatError, match=r"sequence 'mug_1': is also in another subfolder"):
        list_sequences(root)


def test_an_index_never_points_outside_its_folder(written, tmp_path):
    folder, _, _ = written
    copy = tmp_path / "copy"
    shutil.copytree(folder, copy)
    index = json.loads((copy / "index.json").read_text())
    index["sequences"]["mug_1"]["shard"] = "../elsewhere.h5"
    (copy / "index.json").write_text(json.dumps(index))
    with pytest.raises(ShardFormatError, match=r"sequences.shard: '../elsewhere.h5' is not a file name"):
        list_sequences(copy)
