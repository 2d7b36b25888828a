"""Repairing meshes as captures have them (grip.mesh.clean), against truths computed apart from the cleaner.

Every broken mesh is written by hand (numpy, trimesh's primitives): boxes with one defect each, whose
volume is analytic; a torus with a hole too large to close (the watertight fallback); a saddle sheet
(cannot be closed); NaN/Inf vertices; degenerate and empty files; files over the size limits.
Watertightness is trimesh's, read back from the written PLY; distances are re-measured with trimesh.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest
import trimesh

from grip.cli import main as grip_main
from grip.mesh import CleanConfig, MeshError, clean_mesh, load_clean_mesh

DEMO_MESHES = Path(__file__).resolve().parents[1] / "data" / "demo" / "meshes"
EXACT = 1e-6  # relative volume tolerance of the topological repairs (float32 PLY coordinates)
REBUILT = 0.05  # relative volume tolerance of the Poisson fallback (measured: within 3 % on a holed torus)


def write_obj(path: Path, verts: np.ndarray, faces: np.ndarray) -> Path:
    """A plain OBJ written by hand (1-based faces; NaN/Inf written as ``nan``/``inf``)."""
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in np.asarray(verts, float).tolist()]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(faces, int).tolist()]
    path.write_text("\n".join(lines) + "\n")
    return path


def write_binary_ply(path: Path, verts: np.ndarray, faces: np.ndarray) -> Path:
    """A binary little-endian PLY written by hand (float32 vertices, uchar-counted int32 faces)."""
    header = (
        f"ply\nformat binary_little_endian 1.0\nelement vertex {len(verts)}\nproperty float x\nproperty float y\n"
        f"property float z\nelement face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    body = np.asarray(verts, "<f4").tobytes()
    body += b"".join(struct.pack("<B3i", 3, *map(int, face)) for face in faces)
    path.write_bytes(header.encode() + body)
    return path


def box(lower=(0.0, 0.0, 0.0), upper=(1.0, 1.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
    """An axis-aligned box: 8 vertices, 12 outward triangles."""
    mesh = trimesh.creation.box(bounds=np.array([lower, upper], float))
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


def corner(verts: np.ndarray, point) -> int:
    """Index of the box vertex at ``point``."""
    return int(np.flatnonzero(np.all(np.isclose(verts, point), axis=1))[0])


def box_distance(points: np.ndarray) -> np.ndarray:
    """Distance of points to the surface of the unit box [0, 1]^3 (analytic)."""
    outside = np.linalg.norm(np.maximum(np.maximum(-points, points - 1.0), 0.0), axis=1)
    inside = np.minimum(points, 1.0 - points).min(axis=1)
    return np.where(outside > 0, outside, np.maximum(inside, 0.0))


def _fin():
    verts, faces = box()
    a, b = corner(verts, (1, 1, 0)), corner(verts, (1, 1, 1))  # a box edge, shared by two box faces
    tip = np.array([[1.6, 1.6, 0.5]])  # a third face on that edge: a non-manifold edge
    verts = np.vstack([verts, tip])
    return verts, np.vstack([faces, [[a, b, 8]]]), 1.0, float(box_distance(tip)[0])


def _duplicates():
    verts, faces = box()
    return verts, np.vstack([faces, faces[:4], faces[5:7, ::-1]]), 1.0, 0.0  # copies, two of them reversed


def _flipped():
    verts, faces = box()
    faces = faces.copy()
    faces[[0, 3, 7, 8]] = faces[[0, 3, 7, 8], ::-1]
    return verts, faces, 1.0, 0.0


def _hole():
    verts, faces = box()
    return verts, faces[2:], 1.0, 0.0  # one side's two triangles removed: a 4-edge hole


def _separate_component():
    verts, faces = box()
    small, small_faces = box((3.0, 3.0, 3.0), (3.2, 3.2, 3.2))
    loose = np.array([[5.0, 0.0, 0.0], [5.1, 0.0, 0.0], [5.0, 0.1, 0.0]])  # a flat scrap: no volume
    verts = np.vstack([verts, small, loose])
    faces = np.vstack([faces, small_faces + 8, [[16, 17, 18]]])
    return verts, faces, 1.0 + 0.2**3, 4.1  # the scrap is dropped: its corner (5.1, 0, 0) was 4.1 from the box


def _internal_faces():
    verts, faces = box()
    a, b = corner(verts, (0, 0, 0)), corner(verts, (1, 1, 0))
    c, d = corner(verts, (1, 1, 1)), corner(verts, (0, 0, 1))
    return verts, np.vstack([faces, [[a, b, c], [a, c, d]]]), 1.0, 0.5  # the diagonal plane through the box


def _shared_vertex():
    verts, faces = box()
    other, other_faces = box((1.0, 1.0, 1.0), (2.0, 2.0, 2.0))  # touches the first at (1, 1, 1) only
    other_faces = other_faces + 8
    other_faces[other_faces == 8 + corner(other, (1, 1, 1))] = corner(verts, (1, 1, 1))  # one vertex, both boxes
    return np.vstack([verts, other]), np.vstack([faces, other_faces]), 2.0, 0.0


BROKEN = {
    "non_manifold_edge": _fin,
    "duplicate_faces": _duplicates,
    "flipped_faces": _flipped,
    "hole": _hole,
    "separate_component": _separate_component,
    "internal_faces": _internal_faces,
    "non_manifold_vertex": _shared_vertex,
}


@pytest.mark.parametrize("name", list(BROKEN))
def test_broken_box_comes_out_watertight_with_its_volume(tmp_path, name):
    verts, faces, volume, removed = BROKEN[name]()
    src = write_obj(tmp_path / f"{name}.obj", verts, faces)
    report = clean_mesh(src, tmp_path / "out.ply", tmp_path / "out.json")

    mesh = load_clean_mesh(tmp_path / "out.ply")
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume == pytest.approx(volume, rel=EXACT)
    assert report["watertight"] and not report["open"] and report["fallback"] is None
    assert report["volume_m3"] == pytest.approx(volume, rel=EXACT)
    # the input surface only moved where a defect was removed: the fin's tip, the internal plane's centre
    moved = report["surface_distance_m"]["input_to_output"]["max"]
    assert (0.8 * removed if removed else 0.0) <= moved <= removed + 1e-6
    repairs = report["repairs"]
    expected = {
        "non_manifold_edge": repairs["non_manifold_edges_repaired"] >= 1,
        "duplicate_faces": repairs["duplicate_faces_removed"] == 6,
        "flipped_faces": repairs["faces_flipped"] >= 4,
        "hole": repairs["holes_closed"] == 1 and repairs["hole_faces_added"] == 2,
        "separate_component": report["after"]["components"] == 2,  # the small box stays; the flat scrap goes
        "internal_faces": repairs["non_manifold_edges_repaired"] >= 1,
        "non_manifold_vertex": repairs["non_manifold_vertices_repaired"] >= 1 and report["after"]["components"] == 2,
    }
    assert expected[name], repairs
    assert json.loads((tmp_path / "out.json").read_text())["repairs"] == repairs


def test_open_non_convex_mesh_is_rebuilt_and_says_how_far_it_moved(tmp_path):
    torus = trimesh.creation.torus(major_radius=0.05, minor_radius=0.02)
    centre = np.array([0.07, 0.0, 0.0])  # on the outer equator
    keep = np.linalg.norm(torus.triangles_center - centre, axis=1) > 0.012  # a hole of ~20 boundary edges
    src = write_obj(tmp_path / "torus.obj", torus.vertices, torus.faces[keep])
    report = clean_mesh(src, tmp_path / "torus.ply", config=CleanConfig(max_hole_edges=3))

    mesh = load_clean_mesh(tmp_path / "torus.ply")
    assert mesh.is_watertight and mesh.is_winding_consistent and report["watertight"] and not report["open"]
    assert mesh.volume == pytest.approx(torus.volume, rel=REBUILT)  # the intact torus: the truth
    assert report["fallback"]["method"] == "screened Poisson reconstruction" and report["fallback"]["used"]
    assert report["fallback"]["support"] >= 0.5
    assert "open and not convex" in report["fallback"]["reason"]
    assert any("rebuilt" in w and " m " in w for w in report["warnings"])
    assert "components_replaced_by_hull" not in report["repairs"]  # a torus is no convex piece

    # the stated distances, re-measured with trimesh: vertices for the maximum, fresh samples for the mean
    moved = report["surface_distance_m"]["input_to_output"]
    used = torus.vertices[np.unique(torus.faces[keep])]
    _, to_vertices, _ = trimesh.proximity.closest_point(mesh, used)
    surface = trimesh.Trimesh(torus.vertices, torus.faces[keep])
    points, _ = trimesh.sample.sample_surface(surface, 5000, seed=1)
    _, to_samples, _ = trimesh.proximity.closest_point(mesh, points)
    assert moved["max"] >= to_vertices.max() - 1e-6
    assert moved["max"] <= max(to_vertices.max(), to_samples.max()) * 1.2 + 1e-6
    assert moved["mean"] == pytest.approx(to_samples.mean(), rel=0.15)
    diagonal = float(np.linalg.norm(torus.extents))
    assert moved["max"] < 0.05 * diagonal and moved["mean"] < 0.005 * diagonal  # measured: 0.04 and 0.001


# Faces that made pymeshlab's hole filling raise ("Mesh has some not 2-manifold edges") before, on trimesh's
# icosphere(2): up to three extra faces on each of six edges (to other vertices: internal faces), 8 faces removed.
EXTRA_FACES = [[28, 98, 49], [3, 99, 93], [3, 99, 64], [3, 99, 128], [138, 157, 24], [138, 157, 145], [138, 157, 37]]
EXTRA_FACES += [[29, 107, 152], [29, 107, 64], [104, 9, 58], [104, 9, 123], [75, 73, 106], [75, 73, 64]]
REMOVED_FACES = [53, 66, 71, 72, 88, 153, 199, 306]


def test_mesh_whose_hole_filling_used_to_raise_is_repaired(tmp_path):
    sphere = trimesh.creation.icosphere(2, 1.0)
    keep = np.setdiff1d(np.arange(len(sphere.faces)), REMOVED_FACES)
    src = write_obj(tmp_path / "capture.obj", sphere.vertices, np.vstack([sphere.faces[keep], EXTRA_FACES]))
    report = clean_mesh(src, tmp_path / "capture.ply")
    mesh = load_clean_mesh(tmp_path / "capture.ply")
    assert mesh.is_watertight and report["watertight"] and not report["open"]
    assert report["repairs"]["non_manifold_edges_repaired"] == 6
    assert not any("closing holes" in w for w in report["warnings"])
    assert mesh.volume == pytest.approx(sphere.volume, rel=REBUILT)  # measured: -1.7 % (rebuilt)


def _saddle() -> tuple[np.ndarray, np.ndarray]:
    """An open, curved sheet: not flat, not convex, nothing to close."""
    x, y = np.meshgrid(np.linspace(-1, 1, 9), np.linspace(-1, 1, 9))
    x, y = x.ravel(), y.ravel()
    i, j = np.meshgrid(np.arange(8), np.arange(8))
    a = (j * 9 + i).ravel()
    faces = np.vstack([np.column_stack([a, a + 1, a + 10]), np.column_stack([a, a + 10, a + 9])])
    return np.column_stack([x, y, 0.3 * (x**2 - y**2)]), faces


def test_mesh_that_cannot_be_closed_fails_in_one_line(tmp_path):
    src = write_obj(tmp_path / "saddle.obj", *_saddle())
    with pytest.raises(MeshError) as info:  # the sheet's 32-edge outline stays open; Poisson cannot close it
        clean_mesh(src, tmp_path / "saddle.ply", config=CleanConfig(max_hole_edges=8))
    message = str(info.value)
    assert message.startswith(f"{src}: not watertight after repair") and "\n" not in message
    assert "the Poisson rebuild is not watertight either" in message and "--allow-open" in message
    assert not (tmp_path / "saddle.ply").exists()


def test_mesh_that_cannot_be_closed_is_written_open_when_allowed(tmp_path):
    src = write_obj(tmp_path / "saddle.obj", *_saddle())  # its outline is closed (<= 100 edges): still no solid
    config = CleanConfig(allow_open=True)
    report = clean_mesh(src, tmp_path / "saddle.ply", tmp_path / "saddle.json", config)
    mesh = load_clean_mesh(tmp_path / "saddle.ply")
    assert not mesh.is_watertight and len(mesh.faces) >= 128  # the repaired sheet, not the rebuild
    assert report["open"] is True and report["watertight"] is False and report["volume_m3"] is None
    rebuild = report["fallback"]
    assert rebuild["watertight"] and not rebuild["used"] and rebuild["support"] < 0.5  # Poisson inflated a blob
    needle = "the Poisson rebuild invents most of its surface"
    assert any("allow_open" in w and needle in w for w in report["warnings"])
    assert json.loads((tmp_path / "saddle.json").read_text())["open"] is True


def test_flat_mesh_fails_and_the_cli_writes_it_with_allow_open(tmp_path, capsys):
    src = write_obj(tmp_path / "sheet.obj", [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [[0, 1, 2], [0, 2, 3]])
    out = tmp_path / "sheet.ply"
    assert grip_main(["clean-mesh", str(src), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert str(src) in err and "encloses no volume" in err and "\n" not in err  # its outline is closed: doubled
    assert not out.exists()

    assert grip_main(["clean-mesh", str(src), "--out", str(out), "--allow-open"]) == 0
    printed = json.loads(capsys.readouterr().out)
    report = json.loads(out.with_suffix(".json").read_text())
    assert printed["open"] is True and report["open"] is True and report["config"]["allow_open"] is True
    assert len(load_clean_mesh(out).faces) == 4  # the sheet and the back its closed outline gave it


def _box_with_fan_top() -> tuple[np.ndarray, np.ndarray]:
    """The unit box with its top split into 4 triangles around a 9th vertex at the top's centre."""
    verts, faces = box()
    top = trimesh.Trimesh(verts, faces, process=False).face_normals[:, 2] > 0.5
    rim = [corner(verts, p) for p in ((0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1))]  # counter-clockwise from +z
    fan = [[rim[k], rim[(k + 1) % 4], 8] for k in range(4)]
    return np.vstack([verts, [[0.5, 0.5, 1.0]]]), np.vstack([faces[~top], fan])


@pytest.mark.parametrize(("fmt", "bad"), [("obj", np.nan), ("ply", np.inf)])
def test_nonfinite_vertices_are_reported_and_their_hole_repaired(tmp_path, fmt, bad):
    verts, faces = _box_with_fan_top()
    assert trimesh.Trimesh(verts, faces, process=False).is_watertight  # the intact fixture is closed
    verts[8, 0] = bad
    writer = write_obj if fmt == "obj" else write_binary_ply
    src = writer(tmp_path / f"nonfinite.{fmt}", verts, faces)
    report = clean_mesh(src, tmp_path / "out.ply")

    uses_bad = int(np.isin(faces, [8]).any(axis=1).sum())  # 4, counted on the fixture itself
    assert report["nonfinite_vertices"] == 1 and report["faces_dropped"] == uses_bad == 4
    assert any("NaN/Inf" in w and "4 faces" in w for w in report["warnings"])
    assert report["repairs"]["holes_closed"] == 1  # the square the fan left is closed again
    assert report["watertight"] and report["volume_m3"] == pytest.approx(1.0, rel=EXACT)  # a planar hole
    assert load_clean_mesh(tmp_path / "out.ply").volume == pytest.approx(1.0, rel=EXACT)


def test_finite_mesh_reports_no_nonfinite_vertices(tmp_path):
    src = write_binary_ply(tmp_path / "box.ply", *_box_with_fan_top())
    report = clean_mesh(src, tmp_path / "out.ply")
    assert report["nonfinite_vertices"] == 0 and report["faces_dropped"] == 0 and report["warnings"] == []


def _collinear(path: Path) -> None:
    write_obj(path, [[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]], [[0, 1, 2], [1, 2, 3]])


def _coincident(path: Path) -> None:
    write_obj(path, [[1, 1, 1]] * 4, [[0, 1, 2], [1, 2, 3]])


def _comments_only(path: Path) -> None:
    path.write_text("# exported by nothing\ng empty\n")


def _not_a_mesh(path: Path) -> None:
    path.write_text(json.dumps({"this": "is json", "vertices": [1, 2, 3]}))


def _png(path: Path) -> None:
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 4)


def _empty_ply(path: Path) -> None:
    write_binary_ply(path, np.zeros((0, 3)), np.zeros((0, 3), int))


def _ply_without_faces(path: Path) -> None:
    write_binary_ply(path, np.eye(3), np.zeros((0, 3), int))


def _only_nonfinite(path: Path) -> None:
    write_obj(path, [[np.nan, 0, 0], [1, np.inf, 0], [0, 1, np.nan]], [[0, 1, 2]])


def _truncated_ply(path: Path) -> None:
    data = write_binary_ply(path, *box()).read_bytes()
    path.write_bytes(data[: len(data) - 40])


@pytest.mark.parametrize(
    ("name", "make", "needle"),
    [
        ("collinear.obj", _collinear, "degenerate"),
        ("coincident.obj", _coincident, "degenerate"),
        ("comments.obj", _comments_only, "no vertices"),
        ("json.obj", _not_a_mesh, "no vertices"),
        ("image.stl", _png, ""),
        ("empty.ply", _empty_ply, "empty mesh"),
        ("vertices.ply", _ply_without_faces, "no faces"),
        ("nonfinite.obj", _only_nonfinite, "NaN/Inf"),
        ("truncated.ply", _truncated_ply, ""),
    ],
)
def test_degenerate_and_empty_files_fail_in_one_line_naming_them(tmp_path, name, make, needle):
    src = tmp_path / name
    make(src)
    with pytest.raises(MeshError) as info:
        clean_mesh(src, tmp_path / "out.ply")
    message = str(info.value)
    assert message.startswith(f"{src}: ") and "\n" not in message and needle in message
    assert not (tmp_path / "out.ply").exists()


def test_size_limits_are_checked_before_loading(tmp_path):
    garbage = tmp_path / "big.ply"
    garbage.write_bytes(bytes(range(256)) * 16)  # 4096 bytes, not even a mesh: the size is checked first
    with pytest.raises(MeshError, match=r"big\.ply: file is 4096 bytes, over the limit of 1000 bytes"):
        clean_mesh(garbage, tmp_path / "out.ply", config=CleanConfig(max_bytes=1000))

    header = tmp_path / "huge.ply"  # declares 5 M faces and holds none: the header is checked before loading
    header.write_bytes(
        b"ply\nformat binary_little_endian 1.0\nelement vertex 3000000\nproperty float x\nproperty float y\n"
        b"property float z\nelement face 5000000\nproperty list uchar int vertex_indices\nend_header\n"
    )
    with pytest.raises(MeshError, match=r"huge\.ply: mesh has 5000000 faces, over the limit of 1000000 faces"):
        clean_mesh(header, tmp_path / "out.ply")

    obj = write_obj(tmp_path / "box.obj", *box())
    with pytest.raises(MeshError, match=r"box\.obj: mesh has 12 faces, over the limit of 10 faces"):
        clean_mesh(obj, tmp_path / "out.ply", config=CleanConfig(max_faces=10))
    stl = tmp_path / "box.stl"
    stl.write_bytes(trimesh.exchange.stl.export_stl(trimesh.creation.box()))  # binary: the count is in its header
    with pytest.raises(MeshError, match=r"box\.stl: mesh has 12 faces, over the limit of 11 faces"):
        clean_mesh(stl, tmp_path / "out.ply", config=CleanConfig(max_faces=11))
    assert clean_mesh(obj, tmp_path / "out.ply", config=CleanConfig(max_faces=12))["watertight"]  # inclusive
    assert not (tmp_path / "out.json").exists()


def test_cli_size_limits(tmp_path, capsys):
    obj = write_obj(tmp_path / "box.obj", *box())
    out = tmp_path / "out.ply"
    assert grip_main(["clean-mesh", str(obj), "--out", str(out), "--max-faces", "10"]) == 2
    err = capsys.readouterr().err
    assert str(obj) in err and "12 faces, over the limit of 10 faces" in err
    assert grip_main(["clean-mesh", str(obj), "--out", str(out), "--max-bytes", "50"]) == 2
    err = capsys.readouterr().err
    assert str(obj) in err and f"{obj.stat().st_size} bytes, over the limit of 50 bytes" in err
    assert not out.exists()
    assert grip_main(["clean-mesh", str(obj), "--out", str(out), "--max-faces", "12"]) == 0
    assert json.loads(out.with_suffix(".json").read_text())["config"]["max_faces"] == 12


@pytest.mark.parametrize("name", ["random_001", "random_004"])
def test_cleaned_union_is_cleaned_again_unchanged(tmp_path, name):
    """A manifold3d union's output has vertices at the same place on sheets that only touch: welding them
    used to split the mesh and replace it by convex hulls (+66 % and +124 % volume for these two)."""
    src = DEMO_MESHES / f"{name}.ply"
    raw = trimesh.load(src, process=False)
    assert raw.is_watertight
    report = clean_mesh(src, tmp_path / "again.ply")
    assert (tmp_path / "again.ply").read_bytes() == src.read_bytes()
    assert report["volume_m3"] == pytest.approx(raw.volume, rel=1e-9) and report["warnings"] == []


def _clean_in_one_child(files: list[Path], out: Path) -> list[str]:
    """``clean_mesh`` on each file in turn in ONE child process (a crash of pymeshlab kills the child, not
    pytest); the one-line MeshError of each. A crash fails naming the file it happened on."""
    import subprocess
    import sys

    code = (
        "import sys\nfrom grip.mesh import MeshError, clean_mesh\n"
        "for src in sys.argv[2:]:\n"
        "    try:\n        clean_mesh(src, sys.argv[1])\n        print('accepted', flush=True)\n"
        "    except MeshError as exc:\n        print(str(exc).replace(chr(10), ' '), flush=True)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, str(out), *map(str, files)], capture_output=True, text=True, timeout=600
    )
    lines = done.stdout.splitlines()
    crashed = files[len(lines)] if len(lines) < len(files) else None
    assert done.returncode == 0, f"exit status {done.returncode} (-11: a segfault) on {crashed}\n{done.stderr[-1500:]}"
    return lines


def test_an_obj_face_naming_a_missing_vertex_is_one_error_not_a_crash(tmp_path):
    """pymeshlab's OBJ reader took face index V + 1 of a V-vertex file and corrupted its heap (a segfault at the
    next filter): OBJ files are parsed by trimesh and reach pymeshlab as checked arrays."""
    verts, faces = box()
    files = []
    for index in ("9", "-9", "0", "x"):
        lines = [f"v {x} {y} {z}" for x, y, z in verts] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
        lines[-1] = f"f 2 8 {index}"
        files.append(tmp_path / f"box_{index}.obj")
        files[-1].write_text("\n".join(lines) + "\n")
    for src, line in zip(files, _clean_in_one_child(files, tmp_path / "out.ply"), strict=True):
        assert line.startswith(f"{src}: "), line
    assert not (tmp_path / "out.ply").exists()


def test_an_obj_with_a_cut_vertex_line_is_one_error(tmp_path):
    """A truncated last line ``v 0 0`` made trimesh read every vertex with 2 coordinates (bench reliability:
    mesh #23); the cleaner names the file instead of raising numpy's reshape error."""
    verts, faces = box()
    lines = [f"v {x} {y} {z}" for x, y, z in verts] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    (tmp_path / "cut.obj").write_text("\n".join(lines) + "\nv 0 0\n")
    with pytest.raises(MeshError, match=r"cut\.obj: vertex lines do not all hold 3 coordinates"):
        clean_mesh(tmp_path / "cut.obj", tmp_path / "out.ply")


def test_a_ply_cut_inside_its_header_is_one_error_not_a_crash(tmp_path):
    """pymeshlab's PLY reader segfaulted on a binary PLY cut right after ``element vertex`` (bench reliability:
    mesh #167, 92 of 464 bytes; here cuts 0 and 1 byte after it crashed it)."""
    data = write_binary_ply(tmp_path / "box.ply", *box()).read_bytes()
    files = []
    for after in (0, 1, 4, 12):
        files.append(tmp_path / f"cut_{after}.ply")
        files[-1].write_bytes(data[: data.index(b"element vertex") + len(b"element vertex") + after])
    for src, line in zip(files, _clean_in_one_child(files, tmp_path / "out.ply"), strict=True):
        assert line.startswith(f"{src}: ") and "PLY header" in line, line


def test_ply_headers_from_other_writers_pass(tmp_path):
    """ASCII and binary PLYs with comments, obj_info, tabs and doubled spaces are well-formed headers."""
    from grip.mesh.mesh_file import check_ply_header

    verts, faces = box()
    trimesh.Trimesh(verts, faces).export(tmp_path / "ascii.ply", encoding="ascii")
    check_ply_header(write_binary_ply(tmp_path / "binary.ply", verts, faces))
    check_ply_header(tmp_path / "ascii.ply")
    text = (tmp_path / "ascii.ply").read_bytes().replace(b"element vertex", b"obj_info scanner x\nelement\tvertex  ")
    (tmp_path / "spaced.ply").write_bytes(text)
    check_ply_header(tmp_path / "spaced.ply")
    assert clean_mesh(tmp_path / "spaced.ply", tmp_path / "out.ply")["watertight"]
