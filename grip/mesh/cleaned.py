"""Reading a cleaned mesh: its triangles exactly as written and its cached distance structure.

Kept apart from ``grip.mesh.clean`` (pymeshlab, manifold3d) so that the stages that only read cleaned
meshes (sensors, inference, physics, metrics) do not import the cleaning libraries.
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict
from functools import lru_cache
from pathlib import Path

import trimesh

from grip.files import sha256_file
from grip.geometry.distance import GRID_FORMAT_VERSION, DistanceGridConfig, MeshDistance
from grip.paths import cache_dir


class MeshError(ValueError):
    """A mesh file cannot be cleaned (missing, too large, unreadable, empty, degenerate, not watertight).

    The message is one line: the file, then the problem (whitespace, e.g. a library's multi-line
    message, is collapsed).
    """

    def __init__(self, path: str | Path, problem: str) -> None:
        self.path, self.problem = str(path), " ".join(str(problem).split())
        super().__init__(f"{path}: {self.problem}")


def load_clean_mesh(path: str | Path) -> trimesh.Trimesh:
    """Read a cleaned PLY back exactly as written (``process=False``: no merging or reordering).

    A process reads each file once (``grip batch`` runs a chunk of one object's sequences): the mesh is
    kept by path, size and mtime, and every call gets its own copy (callers may move it).
    """
    path = Path(path)
    if not path.is_file():
        raise MeshError(path, "file does not exist")
    stat = path.stat()
    return _read_clean_mesh(str(path), stat.st_size, stat.st_mtime_ns).copy()


@lru_cache(maxsize=8)
def _read_clean_mesh(path: str, size: int, mtime_ns: int) -> trimesh.Trimesh:
    try:
        mesh = trimesh.load(path, file_type="ply", process=False, force="mesh")
    except Exception as exc:
        raise MeshError(path, f"unreadable PLY ({exc})") from exc
    if len(mesh.faces) == 0:
        raise MeshError(path, "mesh has no faces")
    return mesh


def distance_for_mesh(mesh_path: str | Path, grid: DistanceGridConfig | None = None) -> MeshDistance:
    """The distance structure of a cleaned mesh, built on first use and cached by the mesh's bytes and grid."""
    grid = grid or DistanceGridConfig()
    text = f"{sha256_file(mesh_path, chars=16)}{sorted(asdict(grid).items())}v{GRID_FORMAT_VERSION}"
    key = hashlib.sha256(text.encode()).hexdigest()[:20]
    cached = cache_dir() / "grip" / "distance" / f"{key}.npz"
    if cached.is_file():
        return _load_distance(str(cached), cached.stat().st_mtime_ns)
    mesh = load_clean_mesh(mesh_path)
    distance = MeshDistance.build(mesh.vertices, mesh.faces, grid, watertight=bool(mesh.is_watertight))
    cached.parent.mkdir(parents=True, exist_ok=True)
    distance.save(cached)
    return distance


@lru_cache(maxsize=8)
def _load_distance(path: str, mtime_ns: int) -> MeshDistance:
    """A cached distance structure, read once per process (its arrays are only read)."""
    return MeshDistance.load(path)
