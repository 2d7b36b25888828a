"""The demo-dataset writer: synth folder -> generic dataset -> GenericAdapter gives the same arrays, bit for bit."""

from __future__ import annotations

import dataclasses
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from grip.data.adapters import GenericAdapter
from grip.data.demo_dataset import write_generic_dataset
from grip.data.safe_pickle import load_npz_arrays
from grip.data.sequence import Sequence, read_sequence, write_sequence
from grip.files import sha256_file
from tests.adapters.formats import write_box_ply
from tests.test_sequence import make_sequence

ARRAYS = ("shape", "root_orient", "root_transl", "pose", "object_rotation", "object_transl", "hands_gt", "contact")


def _synth_sequence(synth: Path, seq: Sequence, split: str | None) -> Path:
    """``seq`` as the synth engine writes it: ``sequences/<split>/<id>.h5``, mesh ``../../meshes/<object>.ply``."""
    mesh = synth / "meshes" / f"{seq.object_id}.ply"
    seq = dataclasses.replace(
        seq,
        object_mesh=f"../../meshes/{mesh.name}",
        object_mesh_sha256=sha256_file(mesh, chars=16),
        provenance={"created_utc": "not recorded", "input_hands": "flat", "grasping": "left,right"}
        | ({} if split is None else {"split": split}),
    )
    return write_sequence(seq, synth / "sequences" / (split or "none") / f"{seq.sequence_id}.h5")


@pytest.fixture
def synth(tmp_path) -> Path:
    """Three canonical sequences: two share the ``mug``, one SMPL-X without the optional fields nor a split."""
    folder = tmp_path / "synth"
    write_box_ply(folder / "meshes" / "mug.ply")
    write_box_ply(folder / "meshes" / "box.ply")
    (folder / "meshes" / "box.ply").write_text((folder / "meshes" / "box.ply").read_text() + "\n")  # another mesh
    _synth_sequence(folder, make_sequence(n_frames=9, seed=1), "test")
    _synth_sequence(folder, dataclasses.replace(make_sequence(n_frames=7, seed=2), sequence_id="s2_mug"), "validation")
    smplx = make_sequence(n_frames=5, n_joints=55, seed=3, optional=False)
    smplx = dataclasses.replace(smplx, sequence_id="s3_box", body_model="smplx", gender="male", object_id="box")
    _synth_sequence(folder, smplx, None)
    return folder


def test_round_trip_through_the_generic_adapter(synth, tmp_path):
    out = tmp_path / "demo"
    written = write_generic_dataset(synth, out, made_with="config/synth/demo.yaml, seed 7")
    names = [p.relative_to(out).as_posix() for p in written]
    assert names == ["README.md", "meshes/box.ply", "meshes/mug.ply", "s1_mug_drink_1.npz", "s2_mug.npz", "s3_box.npz"]
    assert (out / "meshes" / "mug.ply").read_bytes() == (synth / "meshes" / "mug.ply").read_bytes()
    entries = GenericAdapter().list_sequences(out)
    assert [(e.id, e.object_id, e.split) for e in entries] == [
        ("s1_mug_drink_1", "mug", "test"),
        ("s2_mug", "mug", "validation"),
        ("s3_box", "box", None),
    ]
    for entry in entries:
        original = read_sequence(next(synth.glob(f"sequences/*/{entry.id}.h5")))
        back = GenericAdapter().read(entry)
        for name in ARRAYS:
            a, b = getattr(original, name), getattr(back, name)
            assert (a is None and b is None) or np.array_equal(a, b), (entry.id, name)
        assert np.array_equal(back.phase, original.phase) or original.phase is None
        assert (back.body_model, back.gender, back.object_id, back.fps) == (
            original.body_model,
            original.gender,
            original.object_id,
            original.fps,
        )
        assert back.object_mesh_sha256 == original.object_mesh_sha256
        assert back.provenance.get("split") == original.provenance.get("split")
    fields = load_npz_arrays(out / "s1_mug_drink_1.npz")  # no pickles; the INPUT hands as stored
    assert str(fields["object_mesh"]) == "meshes/mug.ply" and fields["pose"].dtype == np.float32
    readme = (out / "README.md").read_text()
    assert "Made with: config/synth/demo.yaml, seed 7" in readme and "| `s2_mug` | `mug` | validation | 7 |" in readme
    assert "| `s3_box` | `box` | - | 5 | left + right |" in readme and "Total size" in readme


def test_same_input_same_bytes_at_another_time(synth, tmp_path, monkeypatch):
    first = write_generic_dataset(synth, tmp_path / "a", made_with="x")
    with monkeypatch.context() as patch:
        patch.setattr(time, "time", lambda: 2_000_000_000.0)  # a writer that dated members would differ
        second = write_generic_dataset(synth, tmp_path / "b", made_with="x")
    assert [p.read_bytes() for p in first] == [p.read_bytes() for p in second]
    with zipfile.ZipFile(first[-1]) as archive:
        assert {info.date_time for info in archive.infolist()} == {(1980, 1, 1, 0, 0, 0)}


def test_refuses_a_full_folder_and_bad_input(synth, tmp_path):
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "old.npz").write_bytes(b"")
    with pytest.raises(FileExistsError, match="not an empty folder"):
        write_generic_dataset(synth, tmp_path / "full", made_with="x")
    with pytest.raises(ValueError, match="no canonical sequences"):
        write_generic_dataset(tmp_path / "nothing", tmp_path / "out", made_with="x")
    seq = read_sequence(synth / "sequences" / "test" / "s1_mug_drink_1.h5")
    seq.provenance["split"] = "holdout"
    write_sequence(seq, synth / "sequences" / "test" / "s1_mug_drink_1.h5")
    with pytest.raises(ValueError, match=r"provenance_split.*'holdout'"):
        write_generic_dataset(synth, tmp_path / "out", made_with="x")
    seq.provenance["split"] = "test"
    write_sequence(seq, synth / "sequences" / "test" / "s1_mug_drink_1.h5")
    (synth / "meshes" / "mug.ply").write_text("changed")
    with pytest.raises(ValueError, match="mesh_sha256"):
        write_generic_dataset(synth, tmp_path / "out", made_with="x")
    assert not (tmp_path / "out").exists() and not list(tmp_path.glob(".out.tmp-*"))
