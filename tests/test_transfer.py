"""Grasp transfer: the placed mesh (size, centre, contact distance) against geometric truth; the whole command."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import trimesh

from grip.data.sequence import read_sequence, write_sequence
from grip.demo import BOX_HALF, make_demo_sequence
from grip.transfer import contact_shift, matched_mesh, size_of


def test_the_new_mesh_gets_the_old_size_and_centre():
    source = trimesh.creation.box(extents=[0.06, 0.08, 0.12])
    source.apply_translation([0.01, -0.02, 0.03])
    target = trimesh.creation.icosphere(subdivisions=3, radius=0.3)
    target.apply_translation([1.0, 2.0, 3.0])
    placed, scale = matched_mesh(source, target)
    assert size_of(placed) == pytest.approx(size_of(source), rel=1e-9)
    assert scale == pytest.approx(size_of(source) / size_of(target))
    np.testing.assert_allclose(placed.bounds.mean(axis=0), source.bounds.mean(axis=0), atol=1e-12)


@pytest.mark.parametrize("gap", [0.004, -0.002])  # a point outside the old object, and one inside it
def test_contact_shift_gives_the_point_its_old_distance(gap):
    source = trimesh.creation.box(extents=[0.1, 0.1, 0.1])  # faces at +-0.05
    target = trimesh.creation.box(extents=[0.1, 0.1, 0.06])  # thinner along z: top face at 0.03
    point = np.array([0.0, 0.0, 0.05 + gap])  # above the old top face by ``gap``
    shift = contact_shift(source, target, point)
    target.apply_translation(shift)
    np.testing.assert_allclose(shift, [0.0, 0.0, 0.02], atol=1e-12)  # the new top face moves up to the old one
    assert -trimesh.proximity.signed_distance(target, point[None])[0] == pytest.approx(gap, abs=1e-9)


@pytest.mark.slow  # 21 s: a whole transfer (predict, metrics, physics); the helpers above stay in the default suite
def test_grip_transfer_writes_the_sequence_mesh_and_summary(anny, tmp_path):
    """The demo sequence moved onto a sphere of the box's size; hands from the shipped weights."""
    trimesh.creation.box(extents=2 * BOX_HALF).export(tmp_path / "box.ply")
    seq, _, _ = make_demo_sequence(anny, n_frames=40)
    seq.object_mesh = "box.ply"
    demo_files = {"sequence": write_sequence(seq, tmp_path / "demo.h5"), "mesh": tmp_path / "box.ply"}
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    target = tmp_path / "ball.ply"
    sphere.export(target)
    out = tmp_path / "out" / "demo_ball.h5"
    cmd = [
        sys.executable,
        "-m",
        "grip.cli",
        "transfer",
        str(demo_files["sequence"]),
        "--mesh",
        str(demo_files["mesh"]),
        "--object",
        str(target),
        "--object-id",
        "ball",
        "--out",
        str(out),
        "--max-frames",
        "2",
    ]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    summary = json.loads(out.with_suffix(".json").read_text())
    assert summary["to_object"] == "ball" and summary["from_object"] == read_sequence(demo_files["sequence"]).object_id
    placed = trimesh.load(out.with_suffix(".ply"), process=False)
    source = trimesh.load(demo_files["mesh"], process=False)
    assert size_of(placed) == pytest.approx(size_of(source), rel=1e-5)
    seq = read_sequence(out)
    assert seq.object_id == "ball" and seq.hands_gt is None and seq.contact is None
    assert seq.provenance["hands"] == "grip-predicted"
    assert set(summary["hands"]) == {"left", "right"} and "rule_stable_share" in summary["physics"]
