"""The ``grip`` console entry point."""

import subprocess
from pathlib import Path

from tests.test_sequence import make_sequence

GRIP = Path(__file__).resolve().parents[1] / ".venv" / "bin" / "grip"


def _grip(*args: str) -> subprocess.CompletedProcess:
    import shutil
    import sys

    exe = str(GRIP) if GRIP.exists() else shutil.which("grip")
    cmd = [exe, *args] if exe else [sys.executable, "-m", "grip.cli", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300)


def test_help_lists_the_stages():
    out = _grip("--help")
    assert out.returncode == 0
    for stage in ("demo", "body-info", "body-assets", "clean-mesh", "sensors", "render", "validate"):
        assert stage in out.stdout


def test_validate_reports_good_and_bad_files(tmp_path):
    from grip.data.sequence import write_sequence

    good = write_sequence(make_sequence(), tmp_path / "good.h5")
    bad = tmp_path / "bad.h5"
    bad.write_bytes(b"not hdf5")
    ok = _grip("validate", str(good))
    assert ok.returncode == 0 and "12 frames" in ok.stdout
    fail = _grip("validate", str(good), str(bad))
    assert fail.returncode == 1 and str(bad) in fail.stderr


def test_body_info_reports_closed_hands():
    import json

    out = _grip("body-info")
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout)
    assert info["model"] == "anny" and info["hands"]["right"]["watertight"]
    assert info["hands"]["left"]["finger_joints"][0] == "finger1-1.L"


def test_ingest_lists_and_converts_a_generic_dataset_and_reports_bad_files(tmp_path):
    from grip.data.sequence import read_sequence
    from tests.adapters.formats import generic_fields, write_box_ply, write_generic

    root = tmp_path / "raw"
    write_box_ply(root / "subject1" / "box.ply")  # object_mesh is relative to each file
    fields = generic_fields(n_frames=6)
    write_generic(root / "subject1" / "take1.npz", fields)
    write_generic(root / "subject1" / "take2.npz", {k: v for k, v in fields.items() if k != "fps"})
    listing = _grip("ingest", "--adapter", "generic", "--root", str(root), "--list")
    assert listing.returncode == 0 and "subject1/take1" in listing.stdout and "subject1/take2" in listing.stdout
    out = _grip("ingest", "--adapter", "generic", "--root", str(root), "--out", str(tmp_path / "canonical"))
    assert out.returncode == 1 and "fps" in out.stderr  # take2 lacks its frame rate; take1 is still written
    seq = read_sequence(tmp_path / "canonical" / "subject1" / "take1.h5")
    assert seq.n_frames == 6 and seq.sequence_id == "subject1/take1"


def test_ingest_refuses_a_mesh_outside_the_root_and_writes_mesh_paths_relative_in_the_checkout(tmp_path):
    from grip.data.sequence import read_sequence
    from tests.adapters.formats import generic_fields, write_box_ply, write_generic

    root, outside = tmp_path / "raw", tmp_path / "outside"
    write_box_ply(outside / "box.ply")
    write_generic(root / "take.npz", generic_fields(n_frames=6) | {"object_mesh": "../outside/box.ply"})
    args = ("ingest", "--adapter", "generic", "--root", str(root), "--out", str(tmp_path / "canonical"))
    refused = _grip(*args)
    assert refused.returncode == 1 and "field 'object_mesh'" in refused.stderr and "outside" in refused.stderr
    assert not (tmp_path / "canonical" / "take.h5").exists()
    done = subprocess.run(  # run in the checkout tmp_path: the mesh path is written relative to the file
        [str(GRIP), *args, "--mesh-root", str(outside)], capture_output=True, text=True, timeout=300, cwd=tmp_path
    )
    assert done.returncode == 0, done.stderr
    seq = read_sequence(tmp_path / "canonical" / "take.h5")
    assert seq.object_mesh == "../outside/box.ply" and seq.provenance["source_file"] == "raw/take.npz"


def test_clean_mesh_from_a_canonical_file_refuses_a_mesh_outside_its_folders(tmp_path, capsys):
    import dataclasses

    from grip.cli import main
    from grip.data.sequence import write_sequence
    from tests.adapters.formats import write_box_ply

    mesh = write_box_ply(tmp_path / "outside" / "box.ply")
    source = write_sequence(dataclasses.replace(make_sequence(), object_mesh=str(mesh)), tmp_path / "dataset" / "s.h5")
    args = ["clean-mesh", "--from-sequence", str(source), "--out", str(tmp_path / "m.ply")]
    assert main([*args, "--mesh-root", str(tmp_path / "dataset")]) == 2
    assert "field 'object/mesh'" in capsys.readouterr().err and not (tmp_path / "m.ply").exists()
    assert main([*args, "--mesh-root", str(tmp_path / "dataset"), "--mesh-root", str(mesh.parent)]) == 0
    assert (tmp_path / "m.ply").is_file()
