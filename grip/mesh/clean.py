"""Clean a raw object mesh into one watertight, outward-oriented triangle mesh in metres.

``clean_mesh`` loads an OBJ/STL/PLY/OFF file (all objects/groups of an OBJ as ONE mesh) with
pymeshlab, repairs it (duplicate and unreferenced vertices, duplicate and zero-area faces,
non-manifold edges and vertices, holes up to ``max_hole_edges`` boundary edges), unions
overlapping connected components into one manifold with manifold3d (a component that is not
watertight is replaced by its convex hull; parts that only touch or leave a numerical gap are
bridged by thin prisms), orients every face coherently and outwards,
optionally decimates to a face budget, converts to metres, applies the scale, and writes a
binary PLY atomically. It returns a JSON-serialisable report of what it did and measured.
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import manifold3d
import numpy as np
import pymeshlab
import scipy.spatial
import trimesh

from grip.files import atomic_write_bytes
from grip.mesh.cleaned import MeshError

log = logging.getLogger(__name__)

UNITS_TO_METRES = {"m": 1.0, "cm": 0.01, "mm": 0.001}
SUPPORTED_SUFFIXES = (".obj", ".stl", ".ply", ".off")
LARGEST_PLAUSIBLE_M = 3.0
SMALLEST_PLAUSIBLE_M = 0.01
BRIDGE_GAP_FRACTION = 3e-4  # gaps between parts below this fraction of the bbox diagonal are bridged
BRIDGE_DEPTH_FRACTION = 1e-5  # how far (fraction of the diagonal) a bridge reaches into the parts it joins
BRIDGE_MIN_PIECE_FRACTION = 1e-6  # pieces smaller than this fraction of diagonal^3 are not bridged
MAX_BRIDGE_ROUNDS = 5
MAX_BRIDGE_PIECES = 100  # beyond this many separate pieces the pairwise gap search is skipped
SLIVER_VOLUME_FRACTION = 1e-12  # union pieces below this fraction of diagonal^3 are numerical slivers: dropped


@dataclass(frozen=True)
class CleanConfig:
    """Cleaning options (immutable: derive variants with ``dataclasses.replace``); saved into the report.

    Attributes:
        scale: factor applied to the vertex coordinates (e.g. the URDF ``<mesh scale>``), after unit conversion.
        units: units of the input file, "m", "cm" or "mm"; the output is always in metres.
        face_budget: if set, quadric decimation to at most this many faces.
        max_hole_edges: holes with up to this many boundary edges are closed.
        merge_parts: union overlapping connected components into one manifold (manifold3d).
    """

    scale: float = 1.0
    units: str = "m"
    face_budget: int | None = None
    max_hole_edges: int = 100
    merge_parts: bool = True


def clean_mesh(
    src: str | Path,
    out_ply: str | Path,
    report_json: str | Path | None = None,
    config: CleanConfig = CleanConfig(),
) -> dict[str, Any]:
    """Clean ``src`` into the binary PLY ``out_ply``; return the report (also written to ``report_json`` if given)."""
    src, out_ply = Path(src), Path(out_ply)
    _check_config(config)
    start = time.perf_counter()
    ms = _load(src)
    report: dict[str, Any] = {"input": str(src), "output": str(out_ply), "config": asdict(config)}
    report["before"] = _counts(ms)
    warnings: list[str] = []
    ms, repairs, broke = _process(ms, config, warnings, src)
    verts, faces = _arrays(ms, src)
    metres = (verts * (UNITS_TO_METRES[config.units] * config.scale)).astype(np.float32)  # as the PLY stores them
    mesh = trimesh.Trimesh(metres.astype(np.float64), faces, process=False)
    data = trimesh.exchange.ply.export_ply(mesh, encoding="binary", vertex_normal=False, include_attributes=False)
    atomic_write_bytes(out_ply, data)
    report["after"] = _counts(_meshset(mesh.vertices, mesh.faces))
    report["repairs"] = repairs
    report["decimation_broke_watertightness"] = broke
    report.update(_measure(mesh, warnings))
    report["warnings"] = warnings
    report["mesh_sha256"] = hashlib.sha256(data).hexdigest()
    report["elapsed_s"] = round(time.perf_counter() - start, 4)
    if report_json is not None:
        atomic_write_bytes(Path(report_json), (json.dumps(report, indent=2) + "\n").encode())
    log.info("cleaned %s -> %s in %.2f s (%s)", src, out_ply, report["elapsed_s"], report["after"])
    return report


def _process(
    ms: pymeshlab.MeshSet, config: CleanConfig, warnings: list[str], src: Path
) -> tuple[pymeshlab.MeshSet, dict[str, int], bool]:
    """Repair, merge parts, orient and decimate (file units); return (mesh, repair counts, decimation broke it)."""
    repairs = _repair(ms, config.max_hole_edges, src)
    if config.merge_parts and _counts(ms)["components"] > 1:
        verts, faces, merged = _merge_components(*_arrays(ms, src), warnings, src)
        repairs.update(merged)
        ms = _meshset(verts, faces)
    repairs.update(_orient(ms))
    broke = False
    if config.face_budget is not None:
        repairs["faces_removed_by_decimation"], broke = _decimate(ms, config.face_budget, warnings)
    return ms, repairs, broke


def _check_config(config: CleanConfig) -> None:
    """Reject options that make no sense before touching any file."""
    if config.units not in UNITS_TO_METRES:
        raise ValueError(f"units must be one of {sorted(UNITS_TO_METRES)}, got {config.units!r}")
    if not (np.isfinite(config.scale) and config.scale > 0):
        raise ValueError(f"scale must be a positive finite number, got {config.scale!r}")
    if config.face_budget is not None and config.face_budget < 4:
        raise ValueError(f"face_budget must be at least 4 (a tetrahedron), got {config.face_budget!r}")
    if config.max_hole_edges < 3:
        raise ValueError(f"max_hole_edges must be at least 3, got {config.max_hole_edges!r}")


def _load(src: Path) -> pymeshlab.MeshSet:
    """Load ``src`` as one mesh; raise MeshError if missing, unreadable, empty or without faces."""
    if not src.is_file():
        raise MeshError(src, "file does not exist")
    if src.suffix.lower() not in SUPPORTED_SUFFIXES:
        raise MeshError(src, f"unsupported format {src.suffix!r} (expected one of {', '.join(SUPPORTED_SUFFIXES)})")
    if src.stat().st_size == 0:
        raise MeshError(src, "empty file (no vertices)")
    ms = pymeshlab.MeshSet()
    try:
        ms.load_new_mesh(str(src))
    except pymeshlab.PyMeshLabException as exc:
        raise MeshError(src, f"unreadable mesh file ({' '.join(str(exc).split())})") from exc
    if ms.mesh_number() > 1:
        ms.generate_by_merging_visible_meshes()
    mesh = ms.current_mesh()
    if mesh.vertex_number() == 0:
        raise MeshError(src, "empty mesh (no vertices)")
    if mesh.face_number() == 0:
        raise MeshError(src, f"mesh has {mesh.vertex_number()} vertices but no faces")
    return ms


def _meshset(verts: np.ndarray, faces: np.ndarray) -> pymeshlab.MeshSet:
    """A MeshSet holding one mesh made of these arrays."""
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=np.asarray(verts, np.float64), face_matrix=np.asarray(faces, np.int32)))
    return ms


def _arrays(ms: pymeshlab.MeshSet, src: Path) -> tuple[np.ndarray, np.ndarray]:
    """The current mesh's (V, 3) float64 vertices and (F, 3) int64 faces; MeshError if no faces are left."""
    mesh = ms.current_mesh()
    if mesh.face_number() == 0:
        raise MeshError(src, "no faces left after repair (the mesh was entirely degenerate)")
    return mesh.vertex_matrix().astype(np.float64), mesh.face_matrix().astype(np.int64)


def _counts(ms: pymeshlab.MeshSet) -> dict[str, int]:
    """Vertices, faces and connected components (face-face adjacency) of the current mesh."""
    topo = ms.get_topological_measures()
    return {
        "vertices": int(topo["vertices_number"]),
        "faces": int(topo["faces_number"]),
        "components": int(topo["connected_components_number"]),
    }


def _sizes(ms: pymeshlab.MeshSet) -> tuple[int, int]:
    """(vertex count, face count) of the current mesh."""
    return ms.current_mesh().vertex_number(), ms.current_mesh().face_number()


_REMOVALS = (  # (report key, pymeshlab filter, 0: counts vertices / 1: counts faces), run in this order
    ("duplicate_vertices_removed", "meshing_remove_duplicate_vertices", 0),
    ("unreferenced_vertices_removed", "meshing_remove_unreferenced_vertices", 0),
    ("duplicate_faces_removed", "meshing_remove_duplicate_faces", 1),
    ("null_faces_removed", "meshing_remove_null_faces", 1),
    ("unreferenced_vertices_removed", "meshing_remove_unreferenced_vertices", 0),
)


def _repair(ms: pymeshlab.MeshSet, max_hole_edges: int, src: Path) -> dict[str, int]:
    """Run the pymeshlab repair filters in order; return how many elements each one touched.

    Non-manifold edges are repaired by splitting vertices rather than deleting faces: parts that
    only share an edge (e.g. convex pieces welded by the duplicate-vertex merge) come apart whole.
    """
    counts: dict[str, int] = {}
    for key, name, which in _REMOVALS:
        before = _sizes(ms)[which]
        getattr(ms, name)()
        counts[key] = counts.get(key, 0) + before - _sizes(ms)[which]
    counts["non_manifold_edges_repaired"] = int(ms.get_topological_measures()["non_two_manifold_edges"])
    if counts["non_manifold_edges_repaired"]:
        ms.meshing_repair_non_manifold_edges(method="Split Vertices")
    counts["non_manifold_vertices_repaired"] = int(ms.get_topological_measures()["non_two_manifold_vertices"])
    if counts["non_manifold_vertices_repaired"]:
        ms.meshing_repair_non_manifold_vertices()
    ms.meshing_remove_unreferenced_vertices()  # the splits leave unused copies behind: bookkeeping, not a repair
    counts["holes_closed"], counts["hole_faces_added"] = _close_holes(ms, max_hole_edges, src)
    return counts


def _close_holes(ms: pymeshlab.MeshSet, max_hole_edges: int, src: Path) -> tuple[int, int]:
    """Close holes of up to ``max_hole_edges`` boundary edges; return (holes closed, faces added)."""
    if ms.get_topological_measures()["boundary_edges"] == 0:
        return 0, 0
    try:
        result = ms.meshing_close_holes(maxholesize=int(max_hole_edges) + 1) or {}  # pymeshlab's bound is exclusive
    except pymeshlab.PyMeshLabException as exc:
        raise MeshError(src, f"closing holes failed ({' '.join(str(exc).split())})") from exc
    return int(result.get("closed_holes", 0)), int(result.get("new_faces", 0))


def _merge_components(
    verts: np.ndarray, faces: np.ndarray, warnings: list[str], src: Path
) -> tuple[np.ndarray, np.ndarray, dict[str, int]]:
    """Union the connected components into one manifold (manifold3d); non-watertight ones become convex hulls.

    Convex decompositions (e.g. pybullet's random_urdfs) are pieces that touch or leave numerical
    gaps rather than overlap: pieces still apart after the union are bridged where their facing
    surfaces are closer than ``BRIDGE_GAP_FRACTION`` of the bounding-box diagonal.
    """
    parts = _split(verts, faces)
    made = [_component_solid(part) for part in parts]
    solids = [solid for solid, _ in made if solid is not None]
    if not solids:
        raise MeshError(src, "no component encloses a volume (all are flat)")
    hulled = [index for index, (_, kind) in enumerate(made) if kind == "hull"]
    flat = [index for index, (_, kind) in enumerate(made) if kind == "flat"]
    if hulled:
        warnings.append(f"{_listed(hulled)} not watertight: replaced by convex hull(s) in the union")
    if flat:
        warnings.append(f"{_listed(flat)} flat (no volume): dropped from the union")
    diagonal = float(np.linalg.norm(verts.max(axis=0) - verts.min(axis=0)))
    union = manifold3d.Manifold.batch_boolean(solids, manifold3d.OpType.Add)
    union, bridges = _bridge_gaps(union, diagonal)
    pieces = union.decompose()
    kept = [piece for piece in pieces if piece.volume() > SLIVER_VOLUME_FRACTION * diagonal**3]
    union = manifold3d.Manifold.compose(kept) if len(kept) < len(pieces) else union
    n_after = len(kept)
    if n_after > 1:
        warnings.append(
            f"{n_after} parts stay separate after the union (further apart than {BRIDGE_GAP_FRACTION:g} "
            "of the bounding-box diagonal)"
        )
    out = union.to_mesh64()
    stats = {
        "components_merged": len(solids) - n_after,
        "components_replaced_by_hull": len(hulled),
        "components_dropped_flat": len(flat),
        "gap_bridges_added": bridges,
        "slivers_removed": len(pieces) - len(kept),
    }
    return np.asarray(out.vert_properties, np.float64)[:, :3], np.asarray(out.tri_verts, np.int64), stats


def _listed(indices: list[int], most: int = 10) -> str:
    """Text like "12 component(s) (0, 3, ... and 2 more) were", naming at most ``most`` indices."""
    more = f" and {len(indices) - most} more" if len(indices) > most else ""
    return f"{len(indices)} component(s) ({', '.join(map(str, indices[:most]))}{more}) were"


def _component_labels(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) connected-component label of each face (faces connected through shared edges)."""
    adjacency = trimesh.Trimesh(verts, faces, process=False).face_adjacency
    return trimesh.graph.connected_component_labels(adjacency, node_count=len(faces))


def _split(verts: np.ndarray, faces: np.ndarray) -> list[trimesh.Trimesh]:
    """The connected components as separate meshes, untouched (trimesh's own split would fill their holes)."""
    labels = _component_labels(verts, faces)
    parts = []
    for label in range(int(labels.max()) + 1):
        used, local = np.unique(faces[labels == label], return_inverse=True)
        parts.append(trimesh.Trimesh(verts[used], local.reshape(-1, 3), process=False))
    return parts


def _component_solid(part: trimesh.Trimesh) -> tuple[manifold3d.Manifold | None, str]:
    """The component as a manifold3d solid and how it was made: "solid" (itself), "hull" (convex hull) or "flat"."""
    solid = _as_manifold(part)
    if solid is not None:
        return solid, "solid"
    hull = manifold3d.Manifold.hull_points(np.asarray(part.vertices, np.float64))
    return (None, "flat") if hull.is_empty() else (hull, "hull")


def _bridge_gaps(union: manifold3d.Manifold, diagonal: float) -> tuple[manifold3d.Manifold, int]:
    """Join the pieces of ``union`` whose surfaces come within ``BRIDGE_GAP_FRACTION * diagonal``.

    Returns (solid, bridges added). Pieces under ``BRIDGE_MIN_PIECE_FRACTION * diagonal**3`` (numerical
    fragments) are not bridged.
    """
    gap, depth = BRIDGE_GAP_FRACTION * diagonal, BRIDGE_DEPTH_FRACTION * diagonal
    added = 0
    for _ in range(MAX_BRIDGE_ROUNDS):
        pieces = [piece for piece in union.decompose() if piece.volume() > BRIDGE_MIN_PIECE_FRACTION * diagonal**3]
        if len(pieces) > MAX_BRIDGE_PIECES:
            break
        bridges = [
            bridge
            for i, a in enumerate(pieces)
            for b in pieces[i + 1 :]
            if a.min_gap(b, gap) < gap
            for bridge in _bridges(_as_trimesh(a), _as_trimesh(b), gap, depth)
        ]
        if not bridges:
            break
        union = manifold3d.Manifold.batch_boolean([union, *bridges], manifold3d.OpType.Add)
        added += len(bridges)
    return union, added


def _bridges(a: trimesh.Trimesh, b: trimesh.Trimesh, gap: float, depth: float) -> list[manifold3d.Manifold]:
    """Thin prisms filling the gap where a flat patch (facet) of one solid lies within ``gap`` of the other.

    Each face that may come that close is sampled on a barycentric grid; per facet, the samples
    within ``gap`` and their closest points on the other solid, pushed ``depth`` into each solid,
    span one convex prism, so the union fuses the two while adding about (contact area) x (gap).
    """
    prisms = []
    for near, far in ((a, b), (b, a)):
        tri = near.triangles
        longest = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max(axis=1)
        faces = np.flatnonzero(_distances(far, near.vertices, gap)[1][near.faces].min(axis=1) <= gap + longest)
        samples = np.einsum("pk,fkj->fpj", _BARYCENTRIC_GRID, tri[faces])
        closest, distance = _distances(far, samples.reshape(-1, 3), gap)
        closest, distance = closest.reshape(samples.shape), distance.reshape(samples.shape[:2])
        labels = _facet_labels(near)[faces]
        for label in np.unique(labels):
            patch = labels == label
            normal = near.face_normals[faces[patch][0]]
            prism = _prism(
                samples[patch].reshape(-1, 3),
                closest[patch].reshape(-1, 3),
                distance[patch].ravel(),
                normal,
                gap,
                depth,
            )
            if prism is not None:
                prisms.append(prism)
    return prisms


def _facet_labels(mesh: trimesh.Trimesh) -> np.ndarray:
    """(F,) int: faces in the same facet (coplanar adjacent faces) share a label; other faces have their own."""
    labels = np.arange(len(mesh.faces))
    for index, facet in enumerate(mesh.facets):
        labels[facet] = len(mesh.faces) + index
    return labels


def _prism(
    points: np.ndarray, closest: np.ndarray, distance: np.ndarray, normal: np.ndarray, gap: float, depth: float
) -> manifold3d.Manifold | None:
    """The convex prism from one face's samples within ``gap`` across to the other solid, or None if degenerate.

    Its near side is pushed ``depth`` back along the face normal (into the face's solid), its far
    side ``depth`` further along the way across (into the other solid: past a closest point, that
    way leads inside); samples whose closest point lies behind the face are ignored.
    """
    across = np.where(distance[:, None] > depth, (closest - points) / np.maximum(distance, depth)[:, None], normal)
    keep = (distance <= gap) & (across @ normal > 0.0)
    if keep.sum() < 3:
        return None
    hull = np.vstack([points[keep] - depth * normal, closest[keep] + depth * across[keep]])
    prism = manifold3d.Manifold.hull_points(hull)
    return None if prism.is_empty() else prism


def _distances(mesh: trimesh.Trimesh, points: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """Closest points on ``mesh`` and distances for ``points``, exact where within ``reach`` (else inf).

    Only the faces within ``reach`` of the points' bounding box can be that close, and a point
    whose nearest vertex of those faces is farther than ``reach`` plus their longest edge cannot
    be, so trimesh is queried on that part only (in chunks, to bound its memory).
    """
    closest, distance = np.zeros_like(points), np.full(len(points), np.inf)
    if len(points) == 0:
        return closest, distance
    low, high = points.min(axis=0) - reach, points.max(axis=0) + reach
    tri = mesh.triangles
    near = np.flatnonzero(((tri.max(axis=1) >= low) & (tri.min(axis=1) <= high)).all(axis=1))
    if len(near) == 0:
        return closest, distance
    part = trimesh.Trimesh(mesh.vertices, mesh.faces[near], process=False)
    longest = float(np.linalg.norm(tri[near] - np.roll(tri[near], 1, axis=1), axis=2).max())
    nearest_vertex, _ = scipy.spatial.cKDTree(part.vertices[part.referenced_vertices]).query(points)
    query = np.flatnonzero(nearest_vertex <= reach + longest)
    for chunk in np.array_split(query, max(1, len(query) // 512)):
        if len(chunk):
            closest[chunk], distance[chunk], _ = trimesh.proximity.closest_point(part, points[chunk])
    return closest, distance


def _barycentric_grid(level: int) -> np.ndarray:
    """(P, 3) barycentric coordinates of a regular grid on a triangle, corners included."""
    return np.array([(i, j, level - i - j) for i in range(level + 1) for j in range(level + 1 - i)], float) / level


_BARYCENTRIC_GRID = _barycentric_grid(6)


def _as_trimesh(solid: manifold3d.Manifold) -> trimesh.Trimesh:
    """A manifold3d solid as a trimesh (positions only)."""
    out = solid.to_mesh64()
    return trimesh.Trimesh(np.asarray(out.vert_properties)[:, :3], np.asarray(out.tri_verts), process=False)


def _as_manifold(part: trimesh.Trimesh) -> manifold3d.Manifold | None:
    """The component as an outward-oriented manifold3d solid, or None if it is not a closed 2-manifold."""
    if not (part.is_watertight and part.is_winding_consistent):
        return None
    faces = np.asarray(part.faces, np.uint64)
    if _signed_volumes(part.vertices, part.faces).sum() < 0:
        faces = faces[:, ::-1]
    mesh = manifold3d.Mesh64(
        vert_properties=np.ascontiguousarray(part.vertices, np.float64), tri_verts=np.ascontiguousarray(faces)
    )
    solid = manifold3d.Manifold(mesh)
    if solid.status() != manifold3d.Error.NoError or solid.is_empty():
        return None
    return solid


def _orient(ms: pymeshlab.MeshSet) -> dict[str, int]:
    """Orient faces coherently (pymeshlab), then flip each component whose signed volume is negative."""
    before = ms.current_mesh().face_matrix().copy()
    ms.meshing_re_orient_faces_coherently()
    faces = ms.current_mesh().face_matrix().astype(np.int64)
    verts = ms.current_mesh().vertex_matrix()
    flip = _inward_faces(verts, faces)
    faces[flip] = faces[flip][:, ::-1]
    if flip.any():
        new = _meshset(verts, faces)
        ms.clear()
        ms.add_mesh(new.current_mesh())
    if faces.shape != before.shape or not np.array_equal(np.sort(faces, axis=1), np.sort(before, axis=1)):
        return {"faces_flipped": len(faces)}  # the filter reordered faces: count all as touched
    return {"faces_flipped": int(np.any(_cyclic_canonical(faces) != _cyclic_canonical(before), axis=1).sum())}


def _cyclic_canonical(faces: np.ndarray) -> np.ndarray:
    """Faces rotated so their smallest vertex index comes first (same orientation, comparable row by row)."""
    shift = np.argmin(faces, axis=1)
    return np.take_along_axis(faces, (shift[:, None] + np.arange(3)) % 3, axis=1)


def _inward_faces(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) bool: the faces of connected components whose signed volume is negative (oriented inwards)."""
    signed = _signed_volumes(verts, faces)
    labels = _component_labels(verts, faces)
    per_component = np.bincount(labels, weights=signed)
    return per_component[labels] < 0


def _signed_volumes(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) signed volume of the tetrahedron from the vertex centroid to each face (sums to a closed part's volume)."""
    tri = (np.asarray(verts, np.float64) - np.mean(verts, axis=0))[faces]
    return np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0


def _decimate(ms: pymeshlab.MeshSet, budget: int, warnings: list[str]) -> tuple[int, bool]:
    """Quadric edge-collapse decimation to at most ``budget`` faces (topology, boundary and normals preserved).

    Returns (faces removed, whether a watertight mesh stopped being watertight).
    """
    start = _sizes(ms)[1]
    was_closed = _is_closed(ms)
    for _ in range(3):
        if _sizes(ms)[1] <= budget:
            break
        ms.meshing_decimation_quadric_edge_collapse(
            targetfacenum=int(budget), preservetopology=True, preserveboundary=True, preservenormal=True, autoclean=True
        )
    ms.meshing_remove_unreferenced_vertices()
    final = _sizes(ms)[1]
    if final > budget:
        warnings.append(f"decimation stopped at {final} faces, above the face budget of {budget}")
    broke = was_closed and not _is_closed(ms)
    if broke:
        warnings.append(f"decimation to {budget} faces broke watertightness")
    return start - final, broke


def _is_closed(ms: pymeshlab.MeshSet) -> bool:
    """The current mesh is a closed two-manifold (no boundary edges, no non-manifold edges or vertices)."""
    topo = ms.get_topological_measures()
    return bool(topo["is_mesh_two_manifold"]) and topo["boundary_edges"] == 0


def _measure(mesh: trimesh.Trimesh, warnings: list[str]) -> dict[str, Any]:
    """Watertightness, winding, volume and size of the final mesh (metres), appending warnings."""
    watertight = bool(mesh.is_watertight)
    extents = [float(x) for x in mesh.extents]
    largest = max(extents)
    volume = float(mesh.volume) if watertight else None
    if not watertight:
        warnings.append(
            "mesh is not watertight: inside/outside metrics (penetration, volume, signed distance) must not be trusted"
        )
    if volume is not None and volume <= 0:
        warnings.append(f"mesh encloses a non-positive volume ({volume:.3g} m^3)")
    if largest > LARGEST_PLAUSIBLE_M:
        warnings.append(f"object is {largest:.3g} m across (> {LARGEST_PLAUSIBLE_M} m): check units and scale")
    if largest < SMALLEST_PLAUSIBLE_M:
        warnings.append(f"object is {largest:.3g} m across (< {SMALLEST_PLAUSIBLE_M} m): check units and scale")
    return {
        "watertight": watertight,
        "non_watertight": not watertight,
        "winding_consistent": bool(mesh.is_winding_consistent),
        "volume_m3": volume,
        "extents_m": extents,
        "largest_extent_m": largest,
    }
