"""The workflow's sequence table, input preparation and failure collection."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from grip.data.adapters.base import AdapterError
from grip.data.sequence import read_sequence, write_sequence
from grip.demo import BOX_HALF, make_demo_sequence
from grip.mesh.clean import clean_mesh
from grip.workflow.dataset import DatasetConfigError, collect_failures, prepare_input, sequence_table, weight_paths


def test_synth_table_comes_from_the_plan_without_generating(tmp_path):
    config = {"dataset": "d", "source": {"adapter": "synth", "config": "config/synth/demo.yaml"}}
    table = sequence_table(config, results=str(tmp_path))
    assert len(table) == 6
    for sid, entry in table.items():
        assert entry.source == f"{tmp_path}/d/synth/sequences/{entry.split}/{sid}.h5"
        assert sid.startswith(entry.object_id)
    assert not (tmp_path / "d").exists()  # nothing generated


def test_canonical_table_reads_only_attributes_and_only_filters(tmp_path, anny):
    seq, _, _ = make_demo_sequence(anny, n_frames=10)
    for name in ("a", "sub/b"):
        write_sequence(seq, tmp_path / "data" / f"{name}.h5")
    config = {"dataset": "d", "source": {"adapter": "canonical", "root": str(tmp_path / "data")}}
    table = sequence_table(config)
    assert list(table) == ["a", "sub/b"] and {e.object_id for e in table.values()} == {seq.object_id}
    config["source"]["only"] = ["sub/b"]
    assert list(sequence_table(config)) == ["sub/b"]
    config["source"]["only"] = ["nope"]
    with pytest.raises(DatasetConfigError, match="nope"):
        sequence_table(config)


def test_missing_root_says_what_to_do(tmp_path):
    for adapter in ("canonical", "grab"):
        config = {"dataset": "d", "source": {"adapter": adapter, "root": str(tmp_path / "absent")}}
        with pytest.raises(DatasetConfigError, match="does not exist"):
            sequence_table(config)
    with pytest.raises(DatasetConfigError, match=r"source\.root is not set"):
        sequence_table({"dataset": "d", "source": {"adapter": "generic"}})


def test_an_unreadable_file_is_listed_under_its_own_object(tmp_path, anny):
    seq, _, _ = make_demo_sequence(anny, n_frames=10)
    write_sequence(seq, tmp_path / "data" / "good.h5")
    (tmp_path / "data" / "bad.h5").write_bytes(b"not hdf5")
    table = sequence_table({"dataset": "d", "source": {"adapter": "canonical", "root": str(tmp_path / "data")}})
    assert table["bad"].object_id == "unreadable_bad" and table["good"].object_id == seq.object_id


def test_ids_that_would_leave_the_results_folder_are_refused(tmp_path, anny):
    seq, _, _ = make_demo_sequence(anny, n_frames=10)
    seq.object_id = "../../etc"
    write_sequence(seq, tmp_path / "data" / "a.h5")
    with pytest.raises(AdapterError):
        sequence_table({"dataset": "d", "source": {"adapter": "canonical", "root": str(tmp_path / "data")}})


def test_prepare_sets_flat_input_hands_and_the_cleaned_mesh(tmp_path, anny):
    seq, _, _ = make_demo_sequence(anny, n_frames=12)
    raw_mesh = tmp_path / "box_raw.ply"
    trimesh.creation.box(extents=2 * BOX_HALF).export(raw_mesh)
    clean_mesh(raw_mesh, tmp_path / "meshes" / "box.ply")
    src = write_sequence(seq, tmp_path / "raw" / "s.h5")
    out = prepare_input(src, tmp_path / "input" / "s.h5", tmp_path / "meshes" / "box.ply", "flat")
    back = read_sequence(out)
    fingers = anny.finger_joint_index().numpy().reshape(-1) - 1
    assert np.allclose(back.pose[:, fingers], 0.0)  # flat = identity rotations
    other = np.setdiff1d(np.arange(back.pose.shape[1]), fingers)
    assert np.allclose(back.pose[:, other], seq.pose[:, other], atol=1e-6)  # the body is untouched
    assert np.allclose(back.hands_gt, seq.hands_gt, atol=1e-6)
    assert back.object_mesh == "../meshes/box.ply" and back.provenance["source_file"] == str(src)


def test_collect_failures_names_the_first_missing_stage(tmp_path):
    (tmp_path / "results/d/input").mkdir(parents=True)
    (tmp_path / "results/d/input/ok.h5").write_text("x")
    (tmp_path / "results/d/hands").mkdir(parents=True)
    (tmp_path / "results/d/hands/ok.h5").write_text("x")
    (tmp_path / "logs/ingest/d").mkdir(parents=True)
    (tmp_path / "logs/ingest/d/bad.log").write_text("reading\nerror: bad.h5: field 'body/pose': has NaN\n")
    stages = ["ingest:results/{dataset}/input/{sequence}.h5", "refine_hands:results/{dataset}/hands/{sequence}.h5"]
    failures = collect_failures("d", {"ok": "box", "bad": "box"}, stages, tmp_path)
    assert list(failures) == ["bad"]
    assert failures["bad"]["stage"] == "ingest" and "has NaN" in failures["bad"]["error"]


def test_default_weights_live_in_the_package():
    paths = weight_paths({"cnet": "/x/c.safetensors"})
    assert paths["cnet"] == "/x/c.safetensors" and paths["rnet"].endswith("grip/models/weights/rnet.safetensors")
