"""Object-mesh cleaning (grip.mesh.clean) against truths computed independently of pymeshlab/manifold3d.

Volumes of hand-built boxes are analytic; pybullet_data's random_urdfs objects are unions of
convex pieces, whose volumes come from scipy's ConvexHull and a Monte Carlo estimate of their union.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pybullet_data
import pytest
import trimesh
from scipy.spatial import ConvexHull

from grip import files as files_module
from grip.mesh import CleanConfig, MeshError, clean_mesh, load_clean_mesh

DATA = Path(pybullet_data.getDataPath())
RANDOM_000 = DATA / "random_urdfs" / "000" / "000.obj"
DUCK = DATA / "duck.obj"


def write_obj(path: Path, verts: np.ndarray, faces: np.ndarray) -> Path:
    """A plain OBJ written by hand (1-based faces), so no mesh library touches the input."""
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in np.asarray(verts, float).tolist()]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(faces, int).tolist()]
    path.write_text("\n".join(lines) + "\n")
    return path


def box(lower, upper) -> tuple[np.ndarray, np.ndarray]:
    """An axis-aligned box from ``lower`` to ``upper``: 8 vertices, 12 outward triangles."""
    mesh = trimesh.creation.box(bounds=np.array([lower, upper], float))
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


def triangle_soup(verts: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every face with its own three vertices (each shared vertex duplicated)."""
    return verts[faces].reshape(-1, 3), np.arange(3 * len(faces)).reshape(-1, 3)


def obj_pieces(path: Path) -> list[np.ndarray]:
    """The vertices of each ``o`` object of an OBJ, parsed by hand."""
    pieces: list[list[list[float]]] = [[]]
    for line in path.read_text().splitlines():
        token = line.split()
        if token and token[0] == "o":
            pieces.append([])
        elif token and token[0] == "v":
            pieces[-1].append([float(t) for t in token[1:4]])
    return [np.array(p) for p in pieces if p]


def outward(mesh: trimesh.Trimesh) -> bool:
    """For a convex mesh: every face normal points away from the centroid."""
    centre = mesh.vertices.mean(axis=0)
    return bool((np.einsum("ij,ij->i", mesh.face_normals, mesh.triangles_center - centre) > 0).all())


@pytest.mark.parametrize("scale", [1.0, 0.5])
def test_broken_cube_is_repaired(tmp_path, scale):
    verts, faces = box([0, 0, 0], [1, 1, 1])
    faces = faces[1:].copy()  # one triangle missing: a 3-edge hole
    faces[[0, 3, 5]] = faces[[0, 3, 5], ::-1]  # three faces flipped
    src = write_obj(tmp_path / "cube.obj", *triangle_soup(verts, faces))
    report = clean_mesh(src, tmp_path / "cube.ply", tmp_path / "cube.json", CleanConfig(scale=scale))

    assert report["before"] == {"vertices": 33, "faces": 11, "components": 11}
    assert report["after"] == {"vertices": 8, "faces": 12, "components": 1}
    assert report["repairs"]["duplicate_vertices_removed"] == 25
    assert report["repairs"]["holes_closed"] == 1
    assert report["repairs"]["faces_flipped"] >= 3
    assert report["watertight"] and report["winding_consistent"] and not report["non_watertight"]
    assert report["volume_m3"] == pytest.approx(scale**3, abs=1e-6)
    assert report["extents_m"] == pytest.approx([scale] * 3)

    mesh = load_clean_mesh(tmp_path / "cube.ply")
    assert mesh.is_watertight and mesh.is_winding_consistent and outward(mesh)
    assert mesh.volume == pytest.approx(scale**3, abs=1e-6)
    assert json.loads((tmp_path / "cube.json").read_text()) == json.loads(json.dumps(report))
    assert report["mesh_sha256"] == hashlib.sha256((tmp_path / "cube.ply").read_bytes()).hexdigest()
    assert report["config"]["scale"] == scale


def test_overlapping_boxes_union_volume(tmp_path):
    a, b = box([0, 0, 0], [2, 1, 1]), box([1, 0.5, 0.25], [3, 1.5, 0.75])
    verts = np.vstack([a[0], b[0]])
    faces = np.vstack([a[1], b[1] + len(a[0])])
    report = clean_mesh(write_obj(tmp_path / "boxes.obj", verts, faces), tmp_path / "boxes.ply")

    union = 2.0 + 1.0 - 1.0 * 0.5 * 0.5  # |A| + |B| - |A ∩ B|
    assert report["before"]["components"] == 2 and report["after"]["components"] == 1
    assert report["repairs"]["components_merged"] == 1
    assert report["watertight"] and report["winding_consistent"]
    assert report["volume_m3"] == pytest.approx(union, rel=1e-6)
    assert report["extents_m"] == pytest.approx([3.0, 1.5, 1.0])
    assert load_clean_mesh(tmp_path / "boxes.ply").volume == pytest.approx(union, rel=1e-6)

    apart = clean_mesh(tmp_path / "boxes.obj", tmp_path / "apart.ply", config=CleanConfig(merge_parts=False))
    assert apart["after"]["components"] == 2 and "components_merged" not in apart["repairs"]
    assert apart["volume_m3"] == pytest.approx(3.0, rel=1e-6)  # overlap counted twice: why parts are merged


@pytest.mark.parametrize("max_hole_edges", [3, 4])
def test_open_component_is_closed_or_replaced_by_its_hull(tmp_path, max_hole_edges):
    a, b = box([0, 0, 0], [1, 1, 1]), box([0.5, 0.5, 0.5], [1.5, 1.5, 1.5])
    verts = np.vstack([a[0], b[0]])
    faces = np.vstack([a[1], b[1][2:] + len(a[0])])  # b misses two adjacent triangles: one 4-edge hole
    src = write_obj(tmp_path / "open.obj", verts, faces)
    report = clean_mesh(src, tmp_path / "open.ply", config=CleanConfig(max_hole_edges=max_hole_edges))

    closed = max_hole_edges >= 4  # the bound is inclusive
    assert report["repairs"]["holes_closed"] == int(closed)
    assert report["repairs"]["components_replaced_by_hull"] == int(not closed)
    assert any("convex hull" in w for w in report["warnings"]) == (not closed)
    assert report["watertight"] and report["after"]["components"] == 1
    assert report["volume_m3"] == pytest.approx(1.0 + 1.0 - 0.125, rel=1e-6)


def test_random_urdf_000_becomes_one_solid(tmp_path):
    scale = 0.015  # random_urdfs/000/000.urdf: <mesh scale="0.015 0.015 0.015"/>
    report = clean_mesh(RANDOM_000, tmp_path / "000.ply", config=CleanConfig(scale=scale))
    pieces = [p * scale for p in obj_pieces(RANDOM_000)]
    hulls = [ConvexHull(p) for p in pieces]

    assert report["before"]["vertices"] == sum(len(p) for p in pieces)  # every object/group loaded, as one mesh
    assert report["before"]["components"] == len(pieces) == 5
    assert report["watertight"] and report["winding_consistent"] and report["after"]["components"] == 1
    assert 0.05 < report["largest_extent_m"] < 0.3
    volume = report["volume_m3"]
    assert max(h.volume for h in hulls) < volume <= sum(h.volume for h in hulls) * (1 + 1e-3)

    rng = np.random.default_rng(0)
    low, high = np.min([p.min(axis=0) for p in pieces], axis=0), np.max([p.max(axis=0) for p in pieces], axis=0)
    points = rng.uniform(low, high, size=(200_000, 3))
    inside = np.zeros(len(points), bool)
    for hull in hulls:
        inside |= (points @ hull.equations[:, :3].T + hull.equations[:, 3] <= 0).all(axis=1)
    box_volume = float(np.prod(high - low))
    estimate = inside.mean() * box_volume
    sigma = np.sqrt(inside.mean() * (1 - inside.mean()) / len(points)) * box_volume
    assert abs(volume - estimate) < 4 * sigma

    mesh = load_clean_mesh(tmp_path / "000.ply")
    assert mesh.is_watertight and len(mesh.split(only_watertight=False)) == 1
    assert mesh.volume == pytest.approx(volume, rel=1e-6)


def test_duck_keeps_its_volume(tmp_path):
    scale = 0.05  # duck_vhacd.urdf: <mesh filename="duck.obj" scale=".05 .05 .05"/>
    report = clean_mesh(DUCK, tmp_path / "duck.ply", config=CleanConfig(scale=scale))
    raw = trimesh.load(DUCK, force="mesh", process=False)
    raw.merge_vertices(merge_tex=True, merge_norm=True)

    assert report["watertight"] and report["winding_consistent"] and report["after"]["components"] == 1
    assert 0.03 < report["largest_extent_m"] < 0.2
    assert report["volume_m3"] == pytest.approx(abs(raw.volume) * scale**3, rel=1e-5)
    assert report["volume_m3"] <= ConvexHull(raw.vertices * scale).volume
    assert report["warnings"] == []


@pytest.mark.parametrize(("units", "factor"), [("mm", 1e-3), ("cm", 1e-2)])
def test_units_become_metres(tmp_path, units, factor):
    src = write_obj(tmp_path / f"cube_{units}.obj", *box([0, 0, 0], [80, 80, 80]))
    report = clean_mesh(src, tmp_path / "cube.ply", config=CleanConfig(units=units))
    assert report["extents_m"] == pytest.approx([80 * factor] * 3)
    assert report["volume_m3"] == pytest.approx((80 * factor) ** 3, rel=1e-6)
    assert load_clean_mesh(tmp_path / "cube.ply").extents == pytest.approx([80 * factor] * 3)
    with pytest.raises(ValueError, match="units"):
        clean_mesh(src, tmp_path / "cube.ply", config=CleanConfig(units="inch"))


def test_decimation_respects_the_face_budget(tmp_path):
    full = clean_mesh(DUCK, tmp_path / "full.ply", config=CleanConfig(scale=0.05))
    report = clean_mesh(DUCK, tmp_path / "duck.ply", config=CleanConfig(scale=0.05, face_budget=500))
    mesh = load_clean_mesh(tmp_path / "duck.ply")
    assert 0 < len(mesh.faces) <= 500 and report["after"]["faces"] == len(mesh.faces)
    assert report["repairs"]["faces_removed_by_decimation"] == full["after"]["faces"] - len(mesh.faces)
    assert report["decimation_broke_watertightness"] == (not report["watertight"])
    if report["watertight"]:
        assert report["volume_m3"] == pytest.approx(full["volume_m3"], rel=0.05)


def _empty(path: Path) -> None:
    path.write_bytes(b"")


def _points_only(path: Path) -> None:
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")


def _garbage(path: Path) -> None:
    path.write_bytes(np.random.default_rng(1).integers(0, 256, 4096, dtype=np.uint8).tobytes())


@pytest.mark.parametrize(
    ("name", "make"),
    [("empty.obj", _empty), ("points.obj", _points_only), ("garbage.ply", _garbage), ("garbage.stl", _garbage)],
)
def test_bad_files_raise_mesh_error_naming_them(tmp_path, name, make):
    src = tmp_path / name
    make(src)
    with pytest.raises(MeshError) as info:
        clean_mesh(src, tmp_path / "out.ply")
    assert str(src) in str(info.value)
    assert not (tmp_path / "out.ply").exists()


def test_missing_file_raises_mesh_error_naming_it(tmp_path):
    src = tmp_path / "nowhere" / "missing.obj"
    with pytest.raises(MeshError) as info:
        clean_mesh(src, tmp_path / "out.ply")
    assert str(src) in str(info.value)
    with pytest.raises(MeshError, match=r"missing\.ply"):
        load_clean_mesh(tmp_path / "missing.ply")
    _garbage(tmp_path / "garbage.ply")
    with pytest.raises(MeshError, match=r"garbage\.ply"):
        load_clean_mesh(tmp_path / "garbage.ply")


@pytest.mark.parametrize(("side", "units", "needle"), [(5.0, "m", "> 3"), (5.0, "mm", "< 0.01"), (0.1, "m", None)])
def test_implausible_sizes_warn(tmp_path, side, units, needle):
    src = write_obj(tmp_path / "cube.obj", *box([0, 0, 0], [side, side, side]))
    report = clean_mesh(src, tmp_path / "cube.ply", config=CleanConfig(units=units))
    assert report["watertight"]
    if needle is None:
        assert report["warnings"] == []
    else:
        assert len(report["warnings"]) == 1 and needle in report["warnings"][0]


def test_open_convex_mesh_is_closed_by_its_hull_or_its_holes(tmp_path):
    sections, radius, height = 32, 0.05, 0.2
    tube = trimesh.creation.cylinder(radius=radius, height=height, sections=sections)
    sides = np.abs(tube.face_normals[:, 2]) < 0.5  # drop both caps: two 32-edge holes
    src = write_obj(tmp_path / "tube.obj", tube.vertices, tube.faces[sides])
    prism = sections / 2 * radius**2 * np.sin(2 * np.pi / sections) * height  # the 32-gon prism, analytic

    report = clean_mesh(src, tmp_path / "tube.ply", config=CleanConfig(max_hole_edges=16))  # holes too large
    assert report["repairs"]["holes_closed"] == 0 and report["repairs"]["components_replaced_by_hull"] == 1
    assert report["watertight"] and not report["open"] and report["fallback"] is None
    assert report["volume_m3"] == pytest.approx(prism, rel=1e-6)
    assert report["surface_distance_m"]["input_to_output"]["max"] < 1e-6  # every input point lies on the hull
    apothem = radius * np.cos(np.pi / sections)  # a cap's centre is this far from the tube: the largest gap
    assert 0.9 * apothem < report["surface_distance_m"]["output_to_input"]["max"] <= apothem * (1 + 1e-6)  # sampled
    assert any("convex hull" in w for w in report["warnings"])

    closed = clean_mesh(src, tmp_path / "closed.ply", config=CleanConfig(max_hole_edges=64))
    assert closed["watertight"] and closed["repairs"]["holes_closed"] == 2
    assert closed["volume_m3"] == pytest.approx(prism, rel=1e-6)


def test_output_is_written_atomically(tmp_path, monkeypatch):
    src = write_obj(tmp_path / "cube.obj", *box([0, 0, 0], [0.1, 0.1, 0.1]))
    out = tmp_path / "out" / "cube.ply"
    first = clean_mesh(src, out, out.with_suffix(".json"))
    assert sorted(p.name for p in out.parent.iterdir()) == ["cube.json", "cube.ply"]
    assert clean_mesh(src, tmp_path / "again.ply")["mesh_sha256"] == first["mesh_sha256"]  # deterministic

    out.write_bytes(b"previous output")

    def fail(_fd: int) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(files_module.os, "fsync", fail)  # fails after the temporary file is partly written
    with pytest.raises(OSError, match="disk full"):
        clean_mesh(src, out)
    monkeypatch.undo()
    assert out.read_bytes() == b"previous output"
    assert sorted(p.name for p in out.parent.iterdir()) == ["cube.json", "cube.ply"]

    garbage = tmp_path / "garbage.obj"
    _garbage(garbage)
    with pytest.raises(MeshError):
        clean_mesh(garbage, out)
    assert out.read_bytes() == b"previous output"
    assert sorted(os.listdir(out.parent)) == ["cube.json", "cube.ply"]
