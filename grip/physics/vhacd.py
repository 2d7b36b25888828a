"""Cached V-HACD convex decomposition of an object mesh, for pybullet's dynamic collision shape.

pybullet's ``p.vhacd`` works on files and costs about 0.2 s for the duck (100k voxels), so each
decomposition is computed once and kept under ``cache_dir() / "grip" / "vhacd"`` as
``<sha256>.obj`` (one ``o`` group per convex hull). The key hashes the vertex and face bytes and the
V-HACD settings; the file is written under a temporary name and renamed, so a reader never sees
half a file.

V-HACD voxelises the mesh, so its hulls are larger than the mesh by about a voxel: measured here
at 100k voxels, hull vertices lie 2.3 mm outside the duck (10 cm), 2.3 mm outside the mug and 3.2 mm
outside a 20 cm box. That matters for grasps, whose finger pads touch the true surface to within a
fraction of a millimetre: against a hull 2-3 mm proud they overlap it and are pushed apart. So each
hull is refitted (``refit=True``): its vertices outside the mesh move to their closest point on the
mesh surface, the mesh vertices inside the hull join them, and the convex hull of those points
replaces it (a box comes out exact).
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import os
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pybullet as p
import trimesh
from scipy.spatial import ConvexHull, QhullError

from grip.paths import cache_dir

CACHE_FORMAT_VERSION = 2


@dataclass(frozen=True)
class VhacdSettings:
    """The V-HACD options that change the result (all part of the cache key)."""

    resolution: int = 100_000  # voxels; pybullet's own default (1M) takes ~3.4 s on the duck
    concavity: float = 0.001
    max_vertices_per_hull: int = 64
    refit: bool = True  # tighten each hull onto the true surface (see the module docstring)

    def __post_init__(self) -> None:
        if not 1_000 <= self.resolution <= 16_000_000:
            raise ValueError(f"vhacd resolution must be in [1000, 16000000], got {self.resolution}")
        if not 0.0 <= self.concavity <= 1.0:
            raise ValueError(f"vhacd concavity must be in [0, 1], got {self.concavity}")
        if not 4 <= self.max_vertices_per_hull <= 1024:
            raise ValueError(f"vhacd max_vertices_per_hull must be in [4, 1024], got {self.max_vertices_per_hull}")


@dataclass(frozen=True)
class Decomposition:
    """A decomposed OBJ on disk; ``computed`` is False when it came from the cache."""

    path: Path
    key: str
    n_hulls: int
    computed: bool
    seconds: float


def default_cache_dir() -> Path:
    """``grip.paths.cache_dir() / "grip" / "vhacd"``."""
    return cache_dir() / "grip" / "vhacd"


def cache_key(vertices: np.ndarray, faces: np.ndarray, settings: VhacdSettings) -> str:
    """sha256 hex of the (V,3) float64 vertices, (F,3) int64 faces, their shapes and the settings."""
    v = np.ascontiguousarray(vertices, dtype="<f8")
    f = np.ascontiguousarray(faces, dtype="<i8")
    header = json.dumps(
        {"format": CACHE_FORMAT_VERSION, "v": v.shape, "f": f.shape, **asdict(settings)}, sort_keys=True
    )
    digest = hashlib.sha256(header.encode())
    digest.update(v.tobytes())
    digest.update(f.tobytes())
    return digest.hexdigest()


def decompose(
    vertices: np.ndarray, faces: np.ndarray, settings: VhacdSettings, folder: Path | None = None
) -> Decomposition:
    """Convex-decompose a (V,3) / (F,3) mesh, or return the cached result for the same bytes and settings."""
    start = time.perf_counter()
    folder = Path(folder) if folder is not None else default_cache_dir()
    key = cache_key(vertices, faces, settings)
    path = folder / f"{key}.obj"
    computed = not path.is_file()
    if computed:
        _run_vhacd(vertices, faces, settings, path)
    return Decomposition(path, key, _count_hulls(path), computed, time.perf_counter() - start)


def _run_vhacd(vertices: np.ndarray, faces: np.ndarray, settings: VhacdSettings, path: Path) -> None:
    """Run pybullet's V-HACD into a temporary file beside ``path``, then rename it over ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".obj.tmp")
    os.close(fd)
    try:
        with tempfile.TemporaryDirectory() as work:
            source, log = Path(work) / "input.obj", Path(work) / "vhacd.log"
            source.write_text(_obj_text(vertices, faces))
            with _silenced_stdout():  # V-HACD prints its usage text and progress to the C stdout
                p.vhacd(
                    str(source),
                    tmp,
                    str(log),
                    resolution=settings.resolution,
                    concavity=settings.concavity,
                    maxNumVerticesPerCH=settings.max_vertices_per_hull,
                )
        if _count_hulls(Path(tmp)) == 0:
            raise ValueError(f"V-HACD produced no convex hull for the object mesh ({len(faces)} faces)")
        if settings.refit:
            hulls = [refit_hull(h, vertices, faces) for h in read_hulls(Path(tmp))]
            Path(tmp).write_text(_hulls_text(hulls))
        os.replace(tmp, path)
    finally:
        Path(tmp).unlink(missing_ok=True)


def read_hulls(path: Path) -> list[np.ndarray]:
    """The vertices (n, 3) of each ``o`` group of a V-HACD OBJ (vertex numbering is global)."""
    groups: list[list[int]] = []
    verts: list[list[float]] = []
    with open(path) as handle:
        for line in handle:
            if line.startswith("o "):
                groups.append([])
            elif line.startswith("v "):
                verts.append([float(x) for x in line.split()[1:4]])
            elif line.startswith("f ") and groups:
                groups[-1].extend(int(tok.split("/")[0]) - 1 for tok in line.split()[1:])
    points = np.asarray(verts, dtype=np.float64)
    return [points[sorted(set(g))] for g in groups if g]


def refit_hull(hull: np.ndarray, vertices: np.ndarray, faces: np.ndarray, tolerance: float = 5e-4) -> np.ndarray:
    """(n, 3) hull vertices -> (m, 3) vertices of the hull tightened onto the mesh (V, 3) / (F, 3)."""
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    closest, _, _ = trimesh.proximity.closest_point(mesh, hull)
    inside = trimesh.proximity.signed_distance(mesh, hull) > 0  # trimesh: positive inside
    points = np.where(inside[:, None], hull, closest)
    try:
        planes = ConvexHull(hull).equations  # (k, 4): n . x + d <= 0 inside
        enclosed = (vertices @ planes[:, :3].T + planes[:, 3] <= tolerance).all(1)
        points = np.vstack([points, vertices[enclosed]])
        return points[ConvexHull(points).vertices]
    except QhullError:  # a flat or degenerate hull: keep V-HACD's
        return hull


def _hulls_text(hulls: list[np.ndarray]) -> str:
    """An OBJ with one ``o`` group (its convex hull's faces) per (n, 3) point set."""
    lines, offset = [], 1
    for k, points in enumerate(hulls):
        hull = ConvexHull(points)
        lines.append(f"o convex_{k}")
        lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in points]
        centre = points.mean(0)
        for tri in hull.simplices:
            a, b, c = points[tri]
            if np.dot(np.cross(b - a, c - a), a - centre) < 0:  # outward winding
                tri = tri[[0, 2, 1]]
            lines.append("f " + " ".join(str(i + offset) for i in tri))
        offset += len(points)
    return "\n".join(lines) + "\n"


def _obj_text(vertices: np.ndarray, faces: np.ndarray) -> str:
    """A minimal Wavefront OBJ of (V,3) vertices and (F,3) 0-based faces."""
    v = "\n".join(f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in np.asarray(vertices, dtype=np.float64))
    f = "\n".join(f"f {a} {b} {c}" for a, b, c in np.asarray(faces, dtype=np.int64) + 1)
    return f"{v}\n{f}\n"


def _count_hulls(path: Path) -> int:
    """Number of ``o`` groups (convex hulls) in a V-HACD OBJ."""
    with open(path) as handle:
        return sum(line.startswith("o ") for line in handle)


@contextmanager
def _silenced_stdout() -> Iterator[None]:
    """Send file descriptor 1 to /dev/null for the block (process-wide: C output too, other threads too)."""
    sys.stdout.flush()
    libc = ctypes.CDLL(None)
    saved, devnull = os.dup(1), os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        libc.fflush(None)
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)
