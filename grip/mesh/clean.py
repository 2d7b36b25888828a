"""Clean a raw object mesh into one watertight, outward-oriented triangle mesh in metres.

``clean_mesh`` checks the file against size limits (bytes, then the face count its header or lines
declare) before loading it, loads an OBJ/STL/PLY/OFF file (all objects/groups of an OBJ as ONE
mesh) with pymeshlab, and repairs it in three steps:

1. pymeshlab's repair filters: duplicate and unreferenced vertices, duplicate and zero-area faces,
   non-manifold edges (vertices split, then the smallest faces removed where splitting is not
   enough) and vertices, holes up to ``max_hole_edges`` boundary edges. Vertices with NaN/Inf
   coordinates are dropped with their faces by pymeshlab's loader: they are counted and reported.
2. Closing the components: overlapping connected components are unioned into one manifold with
   manifold3d; a component that is still open is replaced by its convex hull when that moves none of
   its points by more than ``HULL_TOLERANCE_FRACTION`` of the bounding-box diagonal (pieces of a convex
   decomposition), and dropped if it is flat; parts that only touch or leave a numerical gap are
   bridged by thin prisms.
3. A watertight fallback when an open component is not convex: the surface is rebuilt by screened
   Poisson reconstruction from its oriented points (kept only if most of it lies on the input, see
   ``REBUILD_MIN_SUPPORT``). A mesh still not watertight after that, or enclosing no volume, raises
   ``MeshError`` unless ``allow_open`` is set (then it is written and marked ``"open": true``).

Every report states how far cleaning moved the surface (``surface_distance_m``: one-sided Hausdorff
distances, max and mean, in metres, both ways).

It then orients every face coherently and outwards, optionally decimates to a face budget, converts
to metres, applies the scale, and writes a binary PLY atomically. It returns a JSON-serialisable
report of what it did and measured. Every failure is one ``MeshError`` line naming the file.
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

from grip.files import atomic_write_bytes, portable_path
from grip.mesh.cleaned import MeshError
from grip.mesh.mesh_file import (
    Declared,
    check_face_limit,
    check_ply_header,
    count_nonfinite,
    declared_counts,
    read_obj_arrays,
)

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
# Size limits, checked before loading. Measured: 1.31 M faces (72 MB OBJ) peaked at 1.49 GB and took 127 s on
# a shared 2-core machine (face budget 20 000); the workflow's clean_mesh job has 2 GB and 10 min: 2 M faces
# would not fit, 1 M (about 1.2 GB) leaves a margin. 200 MB holds a 1 M-face OBJ with normals and UVs.
DEFAULT_MAX_FACES = 1_000_000
DEFAULT_MAX_BYTES = 200_000_000
HULL_TOLERANCE_FRACTION = 1e-3  # an open component may become its hull if no point moves more (of the diagonal)
HULL_GATE_POINTS = 50_000  # at most this many of a component's points are checked against its hull
REBUILD_DEPTH = 8  # octree depth of the screened Poisson fallback (cells of 1/256 of 1.5 x the largest extent)
REBUILD_SCALE = 1.5  # its reconstruction box, relative to the points' bounding box (1.1 clips past large holes)
REBUILD_SAMPLE_CELLS = 4.0  # faces larger than (this many cells)^2 get extra points at that spacing
REBUILD_MAX_SAMPLES = 2_000  # ... at most this many (the spacing grows instead; a box: volume within 0.1 %)
REBUILD_MIN_SUPPORT = 0.5  # ... and counts only if this share of its area lies within one cell of the input
DISTANCE_SAMPLES = 10_000  # area-uniform samples per direction of the surface distance
DISTANCE_VERTICES = 100_000  # at most this many vertices per direction, for its maximum


@dataclass(frozen=True)
class CleanConfig:
    """Cleaning options (immutable: derive variants with ``dataclasses.replace``); saved into the report.

    Attributes:
        scale: factor applied to the vertex coordinates (e.g. the URDF ``<mesh scale>``), after unit conversion.
        units: units of the input file, "m", "cm" or "mm"; the output is always in metres.
        face_budget: if set, quadric decimation to at most this many faces.
        max_hole_edges: holes with up to this many boundary edges are closed.
        merge_parts: union overlapping connected components into one manifold (manifold3d).
        allow_open: write a mesh that is still not watertight after every repair (marked ``"open": true``)
            instead of raising ``MeshError``.
        max_faces: refuse files with more faces than this (checked on the header or lines before loading).
        max_bytes: refuse files larger than this many bytes (checked before reading).
    """

    scale: float = 1.0
    units: str = "m"
    face_budget: int | None = None
    max_hole_edges: int = 100
    merge_parts: bool = True
    allow_open: bool = False
    max_faces: int = DEFAULT_MAX_FACES
    max_bytes: int = DEFAULT_MAX_BYTES


@dataclass
class _Outcome:
    """What ``_process`` made: the mesh (file units), repair counts and what was not exact."""

    ms: pymeshlab.MeshSet
    repairs: dict[str, int]
    decimation_broke: bool = False
    rebuild: dict[str, Any] | None = None  # the fallback's method, reason and parameters, if it ran
    open_reason: str | None = None  # why the mesh could not be closed (then it is written only with allow_open)


def clean_mesh(
    src: str | Path,
    out_ply: str | Path,
    report_json: str | Path | None = None,
    config: CleanConfig = CleanConfig(),
) -> dict[str, Any]:
    """Clean ``src`` into the binary PLY ``out_ply``; return the report (also written to ``report_json`` if given).

    Raises ``MeshError`` (one line naming ``src``) for a file that is missing, too large, unreadable, empty,
    degenerate or, unless ``config.allow_open``, still not watertight after every repair.
    """
    src, out_ply = Path(src), Path(out_ply)
    _check_config(config)
    try:
        return _clean(src, out_ply, report_json, config)
    except pymeshlab.PyMeshLabException as exc:
        raise MeshError(src, f"pymeshlab failed ({exc})") from exc


def _clean(src: Path, out_ply: Path, report_json: str | Path | None, config: CleanConfig) -> dict[str, Any]:
    """``clean_mesh`` once the options are checked."""
    start = time.perf_counter()
    ms, nonfinite = _load(src, config)
    report: dict[str, Any] = {"input": portable_path(src), "output": portable_path(out_ply), "config": asdict(config)}
    report["before"] = _counts(ms)
    warnings: list[str] = []
    if nonfinite[0]:
        warnings.append(
            f"{nonfinite[0]} vertices with NaN/Inf coordinates dropped, with the {nonfinite[1]} faces that used "
            "them; the holes they left are repaired like any other (see repairs)"
        )
    original = _arrays(ms, src)
    outcome = _process(ms, config, warnings, src, original)
    verts, faces = _arrays(outcome.ms, src)
    metres = (verts * (UNITS_TO_METRES[config.units] * config.scale)).astype(np.float32)  # as the PLY stores them
    mesh = trimesh.Trimesh(metres.astype(np.float64), faces, process=False)
    problem = _not_solid(mesh, outcome.open_reason)
    if problem is not None and not config.allow_open:
        raise MeshError(src, f"{problem}; --allow-open (mesh.allow_open) writes it anyway")
    data = trimesh.exchange.ply.export_ply(mesh, encoding="binary", vertex_normal=False, include_attributes=False)
    atomic_write_bytes(out_ply, data)
    report["after"] = _counts(_meshset(mesh.vertices, mesh.faces))
    report["repairs"] = outcome.repairs
    report["decimation_broke_watertightness"] = outcome.decimation_broke
    report["nonfinite_vertices"], report["faces_dropped"] = nonfinite
    factor = UNITS_TO_METRES[config.units] * config.scale
    report["surface_distance_m"] = _surface_distance(*original, verts, faces, factor)
    report["fallback"] = outcome.rebuild
    if outcome.rebuild is not None and outcome.rebuild["used"]:
        moved, added = report["surface_distance_m"]["input_to_output"], report["surface_distance_m"]["output_to_input"]
        warnings.append(
            f"surface rebuilt by {outcome.rebuild['method']} ({outcome.rebuild['reason']}): the input surface "
            f"moved by up to {moved['max']:.3g} m (mean {moved['mean']:.3g} m); the output lies up to "
            f"{added['max']:.3g} m (mean {added['mean']:.3g} m) from the input"
        )
    report.update(_measure(mesh, warnings))
    report["open"] = problem is not None
    if problem is not None:
        warnings.append(f"written anyway because allow_open is set: {problem}")
    report["warnings"] = warnings
    report["mesh_sha256"] = hashlib.sha256(data).hexdigest()
    if report_json is not None:  # no timing in the report: the same mesh gives the same bytes
        atomic_write_bytes(Path(report_json), (json.dumps(report, indent=2) + "\n").encode())
    log.info("cleaned %s -> %s in %.2f s (%s)", src, out_ply, time.perf_counter() - start, report["after"])
    return report


def _not_solid(mesh: trimesh.Trimesh, open_reason: str | None) -> str | None:
    """Why the final mesh is no solid (not watertight, or a flat, doubled sheet enclosing no volume), or None."""
    if not mesh.is_watertight:
        return f"not watertight after repair ({open_reason or 'the mesh is not watertight'})"
    diagonal = float(np.linalg.norm(mesh.extents))
    if not mesh.volume > SLIVER_VOLUME_FRACTION * diagonal**3:
        return f"encloses no volume ({mesh.volume:.3g} m^3: flat)"
    return None


def _process(
    ms: pymeshlab.MeshSet,
    config: CleanConfig,
    warnings: list[str],
    src: Path,
    original: tuple[np.ndarray, np.ndarray],
) -> _Outcome:
    """Repair, close the components (union, hulls or the fallback), orient and decimate (file units).

    ``original`` is the mesh as loaded (vertices, faces): what a rebuild must stay on.
    """
    repairs, hole_error = _repair(ms, config.max_hole_edges, src)
    if hole_error is not None:
        warnings.append(hole_error)
    outcome = _Outcome(ms, repairs)
    if (config.merge_parts and _counts(ms)["components"] > 1) or not _is_closed(ms):
        _close(outcome, config, warnings, src, original)
    if outcome.rebuild is None:
        repairs.update(_orient(outcome.ms))
    if config.face_budget is not None:
        repairs["faces_removed_by_decimation"], outcome.decimation_broke = _decimate(
            outcome, config.face_budget, warnings
        )
    return outcome


def _close(
    outcome: _Outcome,
    config: CleanConfig,
    warnings: list[str],
    src: Path,
    original: tuple[np.ndarray, np.ndarray],
) -> None:
    """Make every component a closed solid: union (merge_parts), convex hulls of convex open parts, else rebuild.

    Sets ``outcome.ms`` to the closed mesh, or leaves the repaired one and sets ``outcome.open_reason``.
    """
    verts, faces = _arrays(outcome.ms, src)
    diagonal = float(np.linalg.norm(verts.max(axis=0) - verts.min(axis=0)))
    parts = _split(verts, faces)
    made = [_component_solid(part, HULL_TOLERANCE_FRACTION * diagonal) for part in parts]
    kinds = [kind for _, kind in made]
    if all(kind == "flat" for kind in kinds):
        outcome.open_reason = "no component encloses a volume (all are flat)"
        if not config.allow_open:
            raise MeshError(src, outcome.open_reason)
        return
    unconvex = [index for index, kind in enumerate(kinds) if kind == "open"]
    if unconvex:
        kept = [part for part, kind in zip(parts, kinds, strict=True) if kind != "flat"]
        reason = f"{_listed(unconvex)} open and not convex"
        factor = UNITS_TO_METRES[config.units] * config.scale
        _rebuild_into(outcome, kept, reason, warnings, src, len(parts) - len(kept), factor, original)
        return
    if config.merge_parts and len(parts) > 1:
        verts, faces, merged = _merge_components(made, diagonal, warnings)
    else:
        verts, faces, merged = _closed_parts(parts, made, warnings)
    outcome.repairs.update(merged)
    outcome.ms = _meshset(verts, faces)


def _rebuild_into(
    outcome: _Outcome,
    parts: list[trimesh.Trimesh],
    reason: str,
    warnings: list[str],
    src: Path,
    dropped: int,
    factor: float,
    original: tuple[np.ndarray, np.ndarray],
) -> None:
    """Replace ``outcome.ms`` by the watertight rebuild of ``parts``, or set ``open_reason`` if there is none.

    A rebuild counts only if at least ``REBUILD_MIN_SUPPORT`` of its area lies within one octree cell
    of the ``original`` surface, as loaded (a sheet, or a flap, would be inflated into a blob it invents);
    ``factor`` converts to metres.
    """
    offsets = np.cumsum([0] + [len(part.vertices) for part in parts[:-1]])
    verts = np.vstack([part.vertices for part in parts])
    faces = np.vstack([part.faces + offset for part, offset in zip(parts, offsets, strict=True)])
    oriented = _meshset(verts, faces)
    outcome.repairs.update(_orient(oriented))
    outcome.repairs["components_dropped_flat"] = dropped
    if dropped:
        warnings.append(f"{dropped} flat component(s) (no volume) dropped before the rebuild")
    verts, faces = _arrays(oriented, src)
    rebuilt, stats = _poisson(verts, faces)
    outcome.rebuild = {
        "method": "screened Poisson reconstruction",
        "reason": reason,
        "depth": REBUILD_DEPTH,
        "scale": REBUILD_SCALE,
        **stats,
        "watertight": rebuilt is not None,
        "used": False,
    }
    failure = f"{reason}; the Poisson rebuild is not watertight either"
    if rebuilt is not None:
        within = REBUILD_SCALE * float(np.ptp(verts, axis=0).max()) / 2**REBUILD_DEPTH  # one octree cell
        samples = _surface_points(*_arrays(rebuilt, src), DISTANCE_SAMPLES)
        support = float((_point_distances(samples, *_compact(*original)) <= within).mean())
        outcome.rebuild.update(support=round(support, 4), support_within_m=within * factor)
        failure = (
            f"{reason}; the Poisson rebuild invents most of its surface (only {support:.0%} of it lies within "
            f"{within * factor:.3g} m of the input, under {REBUILD_MIN_SUPPORT:.0%})"
        )
        rebuilt = rebuilt if support >= REBUILD_MIN_SUPPORT else None
    if rebuilt is None:
        outcome.open_reason = failure
        outcome.ms = oriented
    else:
        outcome.ms, outcome.rebuild["used"] = rebuilt, True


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
    if config.max_faces < 4 or config.max_bytes < 1:
        raise ValueError(f"max_faces must be >= 4 and max_bytes >= 1, got {config.max_faces!r}, {config.max_bytes!r}")


def _load(src: Path, config: CleanConfig) -> tuple[pymeshlab.MeshSet, tuple[int, int]]:
    """Load ``src`` as one mesh; return it and (NaN/Inf vertices dropped, faces dropped with them).

    Raises MeshError if the file is missing, over the size limits, unreadable, empty or without faces.
    """
    if not src.is_file():
        raise MeshError(src, "file does not exist")
    if src.suffix.lower() not in SUPPORTED_SUFFIXES:
        raise MeshError(src, f"unsupported format {src.suffix!r} (expected one of {', '.join(SUPPORTED_SUFFIXES)})")
    size = src.stat().st_size
    if size == 0:
        raise MeshError(src, "empty file (no vertices)")
    if size > config.max_bytes:
        raise MeshError(src, f"file is {size} bytes, over the limit of {config.max_bytes} bytes (max_bytes)")
    declared = declared_counts(src)
    check_face_limit(src, declared.faces, config.max_faces)
    if src.suffix.lower() == ".obj":  # pymeshlab's OBJ reader corrupts memory on a bad index: never give it one
        verts, faces, nonfinite = read_obj_arrays(src)
        _check_not_empty(src, len(verts), len(faces), nonfinite)
        ms = _meshset(verts, faces)
    else:
        ms, nonfinite = _load_with_pymeshlab(src, declared)
    check_face_limit(src, ms.current_mesh().face_number(), config.max_faces)
    return ms, nonfinite


def _load_with_pymeshlab(src: Path, declared: Declared) -> tuple[pymeshlab.MeshSet, tuple[int, int]]:
    """A PLY / STL / OFF file read by pymeshlab (parts merged), and the NaN/Inf vertices its loader dropped."""
    if src.suffix.lower() == ".ply":
        check_ply_header(src)
    ms = pymeshlab.MeshSet()
    try:
        ms.load_new_mesh(str(src))
    except pymeshlab.PyMeshLabException as exc:
        raise MeshError(src, f"unreadable mesh file ({exc})") from exc
    if ms.mesh_number() > 1:
        ms.generate_by_merging_visible_meshes()
    mesh = ms.current_mesh()
    nonfinite = count_nonfinite(src, declared, mesh.vertex_number(), mesh.face_number())
    _check_not_empty(src, mesh.vertex_number(), mesh.face_number(), nonfinite)
    return ms, nonfinite


def _check_not_empty(src: Path, vertices: int, faces: int, nonfinite: tuple[int, int]) -> None:
    """MeshError for a mesh without (finite) vertices or without faces."""
    if vertices == 0:
        finite = f" with finite coordinates: {nonfinite[0]} have NaN/Inf ones" if nonfinite[0] else ""
        raise MeshError(src, f"empty mesh (no vertices{finite})")
    if faces == 0:
        raise MeshError(src, f"mesh has {vertices} vertices but no faces")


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


def _repair(ms: pymeshlab.MeshSet, max_hole_edges: int, src: Path) -> tuple[dict[str, int], str | None]:
    """Run the pymeshlab repair filters in order; return how many elements each one touched, and why
    closing holes failed (None if it did not).

    A mesh that is already a closed two-manifold is neither welded nor stripped of its zero-area
    faces: its vertices at the same place belong to sheets that only touch (a manifold3d union's
    output, e.g. a cleaned mesh cleaned again), and merging them or removing those faces would open
    it (non-manifold edges, holes). Non-manifold edges are repaired by splitting vertices rather than deleting
    faces: parts that only share an edge (e.g. convex pieces welded by the duplicate-vertex merge)
    come apart whole. Edges that splitting leaves non-manifold lose their smallest faces (pymeshlab's
    "Remove Faces").
    """
    counts: dict[str, int] = {}
    closed = _is_closed(ms)
    for key, name, which in _REMOVALS:
        if closed and name in ("meshing_remove_duplicate_vertices", "meshing_remove_null_faces"):
            counts[key] = 0
            continue
        before = _sizes(ms)[which]
        getattr(ms, name)()
        counts[key] = counts.get(key, 0) + before - _sizes(ms)[which]
    if _sizes(ms)[1] == 0:
        raise MeshError(src, "no faces left after repair (the mesh was entirely degenerate)")
    counts["non_manifold_edges_repaired"] = _non_manifold_edges(ms)
    if counts["non_manifold_edges_repaired"]:
        ms.meshing_repair_non_manifold_edges(method="Split Vertices")
        if _non_manifold_edges(ms):
            before = _sizes(ms)[1]
            ms.meshing_repair_non_manifold_edges(method="Remove Faces")
            counts["non_manifold_faces_removed"] = before - _sizes(ms)[1]
    counts["non_manifold_vertices_repaired"] = int(ms.get_topological_measures()["non_two_manifold_vertices"])
    if counts["non_manifold_vertices_repaired"]:
        ms.meshing_repair_non_manifold_vertices()
    ms.meshing_remove_unreferenced_vertices()  # the splits leave unused copies behind: bookkeeping, not a repair
    if _sizes(ms)[1] == 0:
        raise MeshError(src, "no faces left after repair (the mesh was entirely degenerate)")
    counts["holes_closed"], counts["hole_faces_added"], error = _close_holes(ms, max_hole_edges)
    return counts, error


def _non_manifold_edges(ms: pymeshlab.MeshSet) -> int:
    """Edges of the current mesh shared by more than two faces.

    Counted here: pymeshlab's ``non_two_manifold_edges`` changes with the filters run before in the
    process (6, 7 or 25 for one mesh with 6), which would make reports differ between runs.
    """
    faces = ms.current_mesh().face_matrix().astype(np.int64)
    if len(faces) == 0:
        return 0
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges[:, 0] * (int(faces.max()) + 1) + edges[:, 1], return_counts=True)
    return int((counts > 2).sum())


def _close_holes(ms: pymeshlab.MeshSet, max_hole_edges: int) -> tuple[int, int, str | None]:
    """Close holes of up to ``max_hole_edges`` boundary edges; return (holes closed, faces added, error or None)."""
    if ms.get_topological_measures()["boundary_edges"] == 0:
        return 0, 0, None
    if remaining := _non_manifold_edges(ms):  # the filter would raise, and a raising filter can corrupt pymeshlab
        return 0, 0, f"closing holes skipped: {remaining} non-manifold edges remain"
    kept = pymeshlab.Mesh(vertex_matrix=ms.current_mesh().vertex_matrix(), face_matrix=ms.current_mesh().face_matrix())
    try:
        result = ms.meshing_close_holes(maxholesize=int(max_hole_edges) + 1) or {}  # pymeshlab's bound is exclusive
    except pymeshlab.PyMeshLabException as exc:  # the mesh goes on as it was (the filter may have left it half-done)
        ms.clear()
        ms.add_mesh(kept)
        return 0, 0, f"closing holes failed: {' '.join(str(exc).split())}"
    return int(result.get("closed_holes", 0)), int(result.get("new_faces", 0)), None


def _merge_components(
    made: list[tuple[manifold3d.Manifold | None, str]], diagonal: float, warnings: list[str]
) -> tuple[np.ndarray, np.ndarray, dict[str, int]]:
    """Union the components' solids into one manifold (manifold3d); open convex ones are their hulls.

    ``made`` is ``_component_solid`` of each component (none "open", not all "flat"). Convex
    decompositions (e.g. pybullet's random_urdfs) are pieces that touch or leave numerical
    gaps rather than overlap: pieces still apart after the union are bridged where their facing
    surfaces are closer than ``BRIDGE_GAP_FRACTION`` of the bounding-box ``diagonal``.
    """
    solids = [solid for solid, _ in made if solid is not None]
    hulled, flat = _note_replaced_parts(made, warnings, " in the union", " from the union")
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


def _note_replaced_parts(
    made: list[tuple[manifold3d.Manifold | None, str]], warnings: list[str], hull_where: str, flat_where: str
) -> tuple[list[int], list[int]]:
    """(hulled, flat) part indices of ``made``, each group named in ``warnings`` (``*_where``: where it happened)."""
    hulled = [index for index, (_, kind) in enumerate(made) if kind == "hull"]
    flat = [index for index, (_, kind) in enumerate(made) if kind == "flat"]
    if hulled:
        warnings.append(f"{_listed(hulled)} not watertight: replaced by convex hull(s){hull_where}")
    if flat:
        warnings.append(f"{_listed(flat)} flat (no volume): dropped{flat_where}")
    return hulled, flat


def _closed_parts(
    parts: list[trimesh.Trimesh], made: list[tuple[manifold3d.Manifold | None, str]], warnings: list[str]
) -> tuple[np.ndarray, np.ndarray, dict[str, int]]:
    """The components side by side, without a union: closed ones as they are, open convex ones as their hulls."""
    meshes = [part if kind == "solid" else _as_trimesh(solid) for part, (solid, kind) in zip(parts, made, strict=True)]
    meshes = [mesh for mesh, (_, kind) in zip(meshes, made, strict=True) if kind != "flat"]
    hulled, flat = _note_replaced_parts(made, warnings, "", "")
    offsets = np.cumsum([0] + [len(mesh.vertices) for mesh in meshes[:-1]])
    verts = np.vstack([np.asarray(mesh.vertices, np.float64) for mesh in meshes])
    faces = np.vstack([np.asarray(mesh.faces, np.int64) + offset for mesh, offset in zip(meshes, offsets, strict=True)])
    return verts, faces, {"components_replaced_by_hull": len(hulled), "components_dropped_flat": len(flat)}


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


def _component_solid(part: trimesh.Trimesh, tolerance: float) -> tuple[manifold3d.Manifold | None, str]:
    """The component as a manifold3d solid and how it was made.

    "solid" (itself, closed), "hull" (open, but its convex hull is within ``tolerance`` of every one of
    its points), "flat" (no volume) or "open" (open and not convex: no solid).
    """
    solid = _as_manifold(part)
    if solid is not None:
        return solid, "solid"
    hull = manifold3d.Manifold.hull_points(np.asarray(part.vertices, np.float64))
    if hull.is_empty():
        return None, "flat"
    return (hull, "hull") if _hull_gap(part, _as_trimesh(hull)) <= tolerance else (None, "open")


def _hull_gap(part: trimesh.Trimesh, hull: trimesh.Trimesh) -> float:
    """How deep inside its convex hull the component's vertices and face centroids lie, at most.

    That is how far replacing the component by its hull moves its surface (0 for a convex piece
    missing some faces). At most ``HULL_GATE_POINTS`` points, evenly strided, are checked.
    """
    points = np.vstack([part.vertices, part.triangles_center])
    points = points[:: max(1, len(points) // HULL_GATE_POINTS)]
    normals, areas = hull.face_normals, hull.area_faces
    keep = areas > 1e-12 * float(areas.max())
    normals, offsets = normals[keep], np.einsum("ij,ij->i", normals[keep], hull.triangles[keep][:, 0])
    deepest = 0.0
    for chunk in np.array_split(points, max(1, len(points) // 2048)):
        depth = (offsets[None, :] - chunk @ normals.T).min(axis=1)
        deepest = max(deepest, float(depth.max()))
    return deepest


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


def _decimate(outcome: _Outcome, budget: int, warnings: list[str]) -> tuple[int, bool]:
    """Quadric edge-collapse decimation to at most ``budget`` faces (topology, boundary and normals preserved).

    Returns (faces removed, whether a watertight mesh stopped being watertight); a mesh it opens is
    given back undecimated (watertight matters more than the face budget).
    """
    ms = outcome.ms
    start = _sizes(ms)[1]
    if start <= budget:
        ms.meshing_remove_unreferenced_vertices()
        return 0, False
    was_closed = _is_closed(ms)
    kept = (ms.current_mesh().vertex_matrix().copy(), ms.current_mesh().face_matrix().copy()) if was_closed else None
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
    if broke and kept is not None:
        warnings.append(f"decimation to {budget} faces broke watertightness: kept the undecimated {start} faces")
        outcome.ms = _meshset(*kept)
        return 0, True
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


def _poisson(verts: np.ndarray, faces: np.ndarray) -> tuple[pymeshlab.MeshSet | None, dict[str, int]]:
    """The screened Poisson surface of an oriented mesh's points, outwards, without sealed voids.

    Returns (the surface, or None if it is not watertight; {"points": used, "voids_filled": inner
    shells dropped}). An inner shell (negative signed volume) is a void no capture can see into:
    inverted normals make them, so they are filled.
    """
    cell = REBUILD_SCALE * float(np.ptp(verts, axis=0).max()) / 2**REBUILD_DEPTH
    points, normals = _oriented_points(verts, faces, REBUILD_SAMPLE_CELLS * cell)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=points, v_normals_matrix=normals))
    ms.generate_surface_reconstruction_screened_poisson(
        depth=REBUILD_DEPTH, scale=REBUILD_SCALE, preclean=True, threads=1
    )
    ms.meshing_remove_unreferenced_vertices()
    stats = {"points": len(points), "voids_filled": 0}
    if ms.current_mesh().face_number() == 0 or not _is_closed(ms):
        return None, stats
    out_verts, out_faces = ms.current_mesh().vertex_matrix(), ms.current_mesh().face_matrix().astype(np.int64)
    signed = _signed_volumes(out_verts, out_faces)
    if signed.sum() < 0:
        out_faces, signed = out_faces[:, ::-1], -signed
    labels = _component_labels(out_verts, out_faces)
    solid = np.bincount(labels, weights=signed) > 0
    stats["voids_filled"] = int((~solid).sum())
    out_faces = out_faces[solid[labels]]
    used, local = np.unique(out_faces, return_inverse=True)
    return _meshset(out_verts[used], local.reshape(-1, 3)), stats


def _oriented_points(verts: np.ndarray, faces: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """(P, 3) points and unit normals for Poisson: the used vertices (area-weighted normals), plus samples.

    Faces larger than ``spacing``^2 get ``area / spacing^2`` uniform samples with the face normal
    (a box's 12 triangles alone are too few points); the spacing grows to keep the samples under
    ``REBUILD_MAX_SAMPLES``. Deterministic (fixed seed).
    """
    tri = verts[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = np.linalg.norm(cross, axis=1) / 2
    vertex_normals = np.zeros_like(verts)
    np.add.at(vertex_normals, faces.ravel(), np.repeat(cross, 3, axis=0))
    length = np.linalg.norm(vertex_normals, axis=1)
    used = np.flatnonzero(length > 0)
    spacing = max(spacing, float(np.sqrt(area.sum() / REBUILD_MAX_SAMPLES)))
    count = np.floor(area / spacing**2).astype(np.int64)
    which = np.repeat(np.arange(len(faces)), count)
    samples = _on_triangles(tri[which], np.random.default_rng(0))
    face_normals = cross[which] / (2 * area[which])[:, None]
    points = np.vstack([verts[used], samples])
    normals = np.vstack([vertex_normals[used] / length[used, None], face_normals])
    return points, normals


def _on_triangles(tri: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(N, 3) one uniform random point on each of the (N, 3, 3) triangles."""
    root, second = np.sqrt(rng.random(len(tri))), rng.random(len(tri))
    weights = np.column_stack([1 - root, root * (1 - second), root * second])
    return np.einsum("pk,pkj->pj", weights, tri)


def _surface_points(verts: np.ndarray, faces: np.ndarray, count: int) -> np.ndarray:
    """(count, 3) area-uniform random points on a mesh (fixed seed); its vertices if it has no area."""
    tri = verts[faces]
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    if not area.sum() > 0:
        return verts[np.unique(faces)]
    rng = np.random.default_rng(0)
    return _on_triangles(tri[rng.choice(len(tri), count, p=area / area.sum())], rng)


def _surface_distance(
    verts_in: np.ndarray, faces_in: np.ndarray, verts_out: np.ndarray, faces_out: np.ndarray, factor: float
) -> dict[str, dict[str, float]]:
    """How far cleaning moved the surface, in metres: one-sided Hausdorff distances, max and mean.

    ``input_to_output``: from points of the input surface to the output (how far the input surface
    moved, or was removed); ``output_to_input``: the other way (surface added, e.g. closed holes).
    Means are over ``DISTANCE_SAMPLES`` area-uniform samples (fixed seed: the report is reproducible),
    maxima over those and the vertices (up to ``DISTANCE_VERTICES`` of them, strided), so a maximum
    is a sampled estimate (at most the true one); both are exactly 0 when the output is made of the
    input's triangles. Both meshes are in file units, ``factor`` converts.
    """
    zero = {"max": 0.0, "mean": 0.0}
    if np.array_equal(_triangle_set(verts_in, faces_in), _triangle_set(verts_out, faces_out)):
        return {"input_to_output": zero, "output_to_input": dict(zero)}  # the same triangles: nothing moved
    meshes = [_compact(verts_in, faces_in), _compact(verts_out, faces_out)]
    out = {}
    for key, (sampled, target) in {"input_to_output": (0, 1), "output_to_input": (1, 0)}.items():
        verts, faces = meshes[sampled]
        samples = _surface_points(verts, faces, DISTANCE_SAMPLES)
        corners = verts[:: max(1, len(verts) // DISTANCE_VERTICES)]
        near = _point_distances(samples, *meshes[target])
        far = max(float(near.max()), float(_point_distances(corners, *meshes[target]).max()))
        out[key] = {"max": far * factor, "mean": float(near.mean()) * factor}
    return out


def _triangle_set(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(T, 9) the distinct triangles with area, each as its 3 corners in sorted order, rows sorted.

    Equal for two meshes made of the same triangles, whatever their vertex indices, face order,
    orientation, duplicate faces or zero-area faces.
    """
    tri = np.asarray(verts, np.float64)[faces]
    tri = tri[np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1) > 0]
    order = np.lexsort((tri[:, :, 2], tri[:, :, 1], tri[:, :, 0]), axis=-1)
    rows = np.take_along_axis(tri, order[:, :, None], axis=1).reshape(-1, 9)
    rows = rows[np.lexsort(rows.T[::-1])]
    return rows[np.r_[True, np.any(rows[1:] != rows[:-1], axis=1)]] if len(rows) else rows


def _compact(verts: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The mesh without its unreferenced vertices (they are no surface)."""
    used, local = np.unique(faces, return_inverse=True)
    return np.asarray(verts, np.float64)[used], local.reshape(-1, 3).astype(np.int32)


def _point_distances(points: np.ndarray, verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(P,) distance from each point to the surface (verts, faces), by pymeshlab's ``get_hausdorff_distance``."""
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=np.ascontiguousarray(points, np.float64)))
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=np.asarray(verts, np.float64), face_matrix=np.asarray(faces, np.int32)))
    span = np.ptp(np.vstack([points.min(axis=0), points.max(axis=0), verts.min(axis=0), verts.max(axis=0)]), axis=0)
    reach = pymeshlab.PureValue(2.0 * float(np.linalg.norm(span)) + 1e-9)  # every point counts
    ms.get_hausdorff_distance(
        sampledmesh=0,
        targetmesh=1,
        samplevert=True,
        sampleface=False,
        samplenum=len(points),
        maxdist=reach,
        savesample=True,
    )
    return np.asarray(ms.mesh(2).vertex_scalar_array(), np.float64)  # the samples, their distance as quality
