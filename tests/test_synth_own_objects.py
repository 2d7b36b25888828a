"""``grip synth`` on the user's own meshes: config parsing, clear refusals, sizes and units, and a real run."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from bench.synth import everyday_shapes
from grip.mesh.cleaned import load_clean_mesh
from grip.synth.config import SynthConfigError, load_config, object_entries, plan

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def shapes(tmp_path_factory) -> dict[str, Path]:
    """The bench's ten everyday shapes, STL in millimetres."""
    return everyday_shapes(tmp_path_factory.mktemp("shapes"))


def _config(tmp_path: Path, text: str):
    path = tmp_path / "own.yaml"
    path.write_text(text)
    return load_config(path)


def test_own_meshes_from_a_list_and_a_folder_with_units_sizes_and_classes(tmp_path, shapes):
    scans = tmp_path / "scans"
    scans.mkdir()
    (scans / "ball.stl").write_bytes(shapes["ball"].read_bytes())
    (scans / "notes.txt").write_text("not a mesh")
    (tmp_path / "plate.stl").write_bytes(shapes["plate"].read_bytes())
    config = _config(
        tmp_path,
        "sequences: 8\n"
        "own_objects:\n"
        "  - {mesh: plate.stl, units: mm, label: dish}\n"  # relative: the config file's folder
        f"  - {{mesh: '{shapes['coffee_mug']}', id: big_mug, largest_side: 0.5}}\n"
        f"  - {{mesh: '{shapes['pan']}', units: mm, large: false}}\n"
        "own_object_folder: scans\n"
        "own_object_units: mm\n",
    )
    entries = object_entries(config)
    assert list(entries) == ["plate", "big_mug", "pan", "ball"]  # with own meshes and no objects: only those
    plate, mug, pan, ball = entries.values()
    assert plate.label == "dish" and plate.units == "mm" and not plate.large  # 22 cm: one hand
    assert mug.label == "big_mug" and mug.large and mug.units == "m"  # scaled to 0.5 m: both hands
    side_mm = float(np.max(trimesh.load(shapes["coffee_mug"]).extents))
    assert mug.scale == pytest.approx(0.5 / side_mm)
    assert not pan.large  # 34 cm would be carried with both hands; the config says one
    assert ball.source.endswith("scans/ball.stl") and ball.units == "mm"
    assert {j.object_id for j in plan(config)} == set(entries)
    with_catalogue = load_config(tmp_path / "own.yaml", objects=("duck",))
    assert list(object_entries(with_catalogue)) == ["duck", "plate", "big_mug", "pan", "ball"]


def test_an_edited_mesh_is_a_new_config(tmp_path, shapes):
    (tmp_path / "can.stl").write_bytes(shapes["can"].read_bytes())
    config = _config(tmp_path, "own_objects: [{mesh: can.stl, units: mm}]\n")
    before = config.digest()
    (tmp_path / "can.stl").write_bytes(shapes["bottle"].read_bytes())
    assert config.digest() != before


@pytest.mark.parametrize(
    ("item", "match"),
    [
        ("{mesh: nowhere.stl}", r"own_objects\[0\]\.mesh: .*nowhere\.stl: no such file"),
        ("{mesh: can.stl, units: mm, id: a/b}", r"own_objects\[0\]\.id: 'a/b' is not a plain name"),
        ("{mesh: can.stl, units: mm, id: duck}", r"own_objects\[0\]\.id: 'duck' is already an object's id"),
        ("{mesh: can.stl, units: inch}", r"own_objects\[0\]\.units: 'inch'"),
        (
            "{mesh: can.stl}",
            r"largest side 120 m in m is not a hand-held size: give units: cm \(1\.2 m\) or units: mm \(0\.12 m\)",
        ),
        ("{mesh: can.stl, largest_side: 9}", r"own_objects\[0\]\.largest_side: 9 m"),
        ("{mesh: empty.stl}", r"own_objects\[0\]\.mesh: .*empty\.stl: "),
        ("{mesh: can.stl, colour: red}", r"own_objects\[0\]: unknown keys \['colour'\]"),
        ("[can.stl]", r"own_objects\[0\]: expected a mesh path or a mapping"),
    ],
)
def test_unusable_own_meshes_are_refused_naming_the_field_and_the_file(tmp_path, shapes, item, match):
    (tmp_path / "can.stl").write_bytes(shapes["can"].read_bytes())
    (tmp_path / "empty.stl").write_bytes(b"")
    with pytest.raises(SynthConfigError, match=match):
        _config(tmp_path, f"own_objects:\n  - {item}\n")


def test_a_folder_without_meshes_is_refused(tmp_path):
    (tmp_path / "none").mkdir()
    with pytest.raises(SynthConfigError, match=r"own_object_folder: .*none: no mesh file"):
        _config(tmp_path, "own_object_folder: none\n")


def test_grip_synth_generates_on_a_folder_of_own_meshes(tmp_path, shapes):
    """A real run of the CLI on two own meshes in millimetres: cleaned into metres, planned, gated, counted."""
    folder = tmp_path / "meshes_in"
    folder.mkdir()
    for name in ("can", "coffee_mug"):
        (folder / f"{name}.stl").write_bytes(shapes[name].read_bytes())
    config = tmp_path / "synth.yaml"
    config.write_text("name: own\nseed: 3\nsequences: 2\nsubjects: 1\ntest_objects: []\nvalidation_objects: []\n")
    out = tmp_path / "out"
    command = [str(Path(sys.executable).with_name("grip")), "synth", str(config), "--out", str(out), "--workers", "1"]
    command += ["--meshes", str(folder), "--mesh-units", "mm", "--no-progress"]
    done = subprocess.run(command, capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    card = json.loads((out / "card.json").read_text())
    assert set(card["per_object"]) == {"can", "coffee_mug"} and not card["unusable_objects"]
    for name, row in card["per_object"].items():
        assert row["own"] and row["label"] == name and row["planned"] == 1 and row["candidates"] > 0
        assert row["candidates"] >= row["past_contact"] >= row["past_rule"] >= row["accepted"]  # where they stop
        cleaned = load_clean_mesh(out / "meshes" / f"{name}.ply")
        raw = trimesh.load(shapes[name])
        assert np.allclose(np.sort(cleaned.extents), np.sort(raw.extents) / 1000.0, atol=2e-3)  # metres
    written = sorted((out / "sequences").rglob("*.h5"))
    assert len(written) == card["sequences"] == sum(row["written"] for row in card["per_object"].values())
    assert len(written) + len(card["failed_sequences"]) == 2
    assert "## Own objects" in (out / "card.md").read_text()
