"""Signed distance from points to a rigid object's surface, in the object's frame.

The object never deforms, so everything expensive is built once per object:

* ``MeshDistance`` (the fast path): a fine grid (spacing ``fine_spacing``, covering
  the object plus ``fine_margin``) storing, per node, the exact signed distance and
  the index of the closest face, and a coarse grid (``coarse_spacing``, covering
  ``coarse_margin``) of exact signed distances. A query inside the fine grid takes
  the 8 surrounding nodes' closest faces as candidates and returns the exact distance
  to the nearest candidate (exact whenever the true closest face is among them, the
  common case near the surface), signed by the face normal where the closest point is
  inside a face and by the interpolated grid elsewhere. Points outside the fine grid
  get trilinear interpolation of the coarse grid; beyond it, the distance to the grid
  box is added. Grid nodes are computed exactly with warp's BVH query.
* ``exact_signed_distance`` (the reference): brute force over every face, sign from
  the generalised winding number. Slow, exact, for tests and benchmarks.

Units: metres. Negative inside.
"""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import trimesh

from grip.geometry.triangles import closest_point_on_triangle, solid_angles
from grip.paths import configure_model_caches

GRID_FORMAT_VERSION = 2  # 2: grid signs from the winding number


@dataclass(frozen=True)
class DistanceGridConfig:
    """How the per-object structure is built (saved with it)."""

    fine_spacing: float = 0.0025
    fine_margin: float = 0.05
    coarse_spacing: float = 0.01
    coarse_margin: float = 0.45
    max_fine_nodes: int = 4_000_000  # the fine spacing grows for large objects to stay below this


def exact_signed_distance(
    points: torch.Tensor, vertices: torch.Tensor, faces: torch.Tensor, chunk: int = 2048
) -> torch.Tensor:
    """(N, 3) points -> (N,) exact signed distances to a closed mesh (V, 3), (F, 3). O(N F)."""
    tri = vertices[faces].to(points.dtype)  # (F, 3, 3)
    out = torch.empty(points.shape[0], dtype=points.dtype)
    face_chunk = max(1, 4_000_000 // max(1, min(chunk, points.shape[0])))
    for start in range(0, points.shape[0], chunk):
        p = points[start : start + chunk]
        best = torch.full((p.shape[0],), math.inf, dtype=points.dtype)
        winding = torch.zeros(p.shape[0], dtype=points.dtype)
        for f0 in range(0, tri.shape[0], face_chunk):
            t = tri[f0 : f0 + face_chunk]
            closest, _ = closest_point_on_triangle(p[:, None, :], t[None, :, 0], t[None, :, 1], t[None, :, 2])
            best = torch.minimum(best, (closest - p[:, None, :]).norm(dim=-1).min(dim=1).values)
            winding += solid_angles(p, t).sum(dim=1)
        inside = winding.abs() > 2.0 * math.pi  # winding number > 1/2
        out[start : start + chunk] = torch.where(inside, -best, best)
    return out


def _grid_axes(lo: np.ndarray, hi: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Origin (3,) and node counts (3,) of a grid covering [lo, hi] at ``spacing``."""
    counts = np.ceil((hi - lo) / spacing).astype(np.int64) + 1
    centre = 0.5 * (lo + hi)
    origin = centre - 0.5 * (counts - 1) * spacing
    return origin, counts


def _grid_points(origin: np.ndarray, counts: np.ndarray, spacing: float) -> np.ndarray:
    axes = [origin[k] + spacing * np.arange(counts[k]) for k in range(3)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def edge_neighbours(faces: np.ndarray) -> np.ndarray:
    """(F, 3) per face, up to three faces sharing an edge with it (-1 where none)."""
    out = np.full((len(faces), 3), -1, dtype=np.int32)
    fill = np.zeros(len(faces), dtype=np.int64)
    pairs = trimesh.graph.face_adjacency(np.asarray(faces))
    for a, b in np.concatenate([pairs, pairs[:, ::-1]]):
        if fill[a] < 3:
            out[a, fill[a]] = b
            fill[a] += 1
    return out


def _kernels():
    """The warp kernels, compiled on first use: warp reads its cache folder at import (so it must be set
    first) and costs seconds to import, which jobs that never query a grid skip."""
    configure_model_caches()
    from grip.geometry import _warp_kernels

    return _warp_kernels


def _bvh_query(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray):
    """Exact signed distance (N,) and closest face (N,) of points to the mesh, with warp's BVH.

    The sign comes from the winding number, also for watertight meshes: the closest face's normal (warp's
    ``mesh_query_point_sign_normal``) gives the wrong sign where the closest point is an edge or a corner
    (measured: a column of nodes 12-25 cm outside the demo's ``random_004`` read 10-25 cm inside). Points
    outside the mesh's bounding box are outside: they skip the winding number (most of a grid's nodes)."""
    k = _kernels()
    wp = k.wp
    mesh = wp.Mesh(
        points=wp.array(vertices.astype(np.float32), dtype=wp.vec3),
        indices=wp.array(faces.astype(np.int32).ravel(), dtype=wp.int32),
        support_winding_number=True,
    )
    pts = wp.array(points.astype(np.float32), dtype=wp.vec3)
    dist = wp.zeros(len(points), dtype=float)
    face = wp.zeros(len(points), dtype=wp.int32)
    margin = 1e-6 * (1.0 + float(np.abs(vertices).max()))  # float32 rounding of the box
    lo, hi = (wp.vec3(*(vertices.min(0) - margin)), wp.vec3(*(vertices.max(0) + margin)))
    wp.launch(k.bvh_query, dim=len(points), inputs=[mesh.id, pts, dist, face, 1, lo, hi])
    wp.synchronize()
    return dist.numpy().astype(np.float64), face.numpy().astype(np.int64)


class MeshDistance:
    """Fast signed distance to one rigid mesh (see the module docstring)."""

    def __init__(
        self,
        vertices: np.ndarray,
        faces: np.ndarray,
        fine: dict,
        coarse: dict,
        config: DistanceGridConfig,
        watertight: bool,
    ) -> None:
        self.vertices = np.asarray(vertices, dtype=np.float64)
        self.faces = np.asarray(faces, dtype=np.int64)
        self.config, self.watertight = config, watertight
        self.fine, self.coarse = fine, coarse
        tri = torch.as_tensor(self.vertices[self.faces], dtype=torch.float32)
        self._tri = tri  # (F, 3, 3)
        normals = torch.linalg.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        self._normals = normals / normals.norm(dim=-1, keepdim=True).clamp_min(1e-20)

    # -- construction -------------------------------------------------------------------
    @classmethod
    def build(
        cls,
        vertices: np.ndarray,
        faces: np.ndarray,
        config: DistanceGridConfig = DistanceGridConfig(),
        watertight: bool = True,
    ) -> MeshDistance:
        """Build the grids for a mesh (V, 3), (F, 3) in its own frame."""
        vertices = np.asarray(vertices, dtype=np.float64)
        faces = np.asarray(faces, dtype=np.int64)
        if len(faces) == 0 or len(vertices) == 0:
            raise ValueError("cannot build a distance structure for an empty mesh")
        lo, hi = vertices.min(0), vertices.max(0)
        spacing = config.fine_spacing
        extent = hi - lo + 2 * config.fine_margin
        while np.prod(np.ceil(extent / spacing) + 1) > config.max_fine_nodes:
            spacing *= 1.25
        grids = {}
        for name, margin, step in (
            ("fine", config.fine_margin, spacing),
            ("coarse", config.coarse_margin, config.coarse_spacing),
        ):
            origin, counts = _grid_axes(lo - margin, hi + margin, step)
            sd, face = _bvh_query(vertices, faces, _grid_points(origin, counts, step))
            grids[name] = {
                "origin": origin,
                "counts": counts,
                "spacing": np.float64(step),
                "sd": sd.reshape(tuple(counts)).astype(np.float32),
                "face": face.reshape(tuple(counts)).astype(np.int32),
            }
        grids["coarse"].pop("face")
        return cls(vertices, faces, grids["fine"], grids["coarse"], config, watertight)

    def save(self, path: str | Path) -> Path:
        """Write the structure to an ``.npz`` (no pickles), atomically."""
        path = Path(path)
        arrays = {
            "version": np.int64(GRID_FORMAT_VERSION),
            "vertices": self.vertices,
            "faces": self.faces,
            "watertight": np.bool_(self.watertight),
            "config": np.array(list(asdict(self.config).values()), dtype=np.float64),
        }
        arrays |= {f"fine_{k}": np.asarray(v) for k, v in self.fine.items()}
        arrays |= {f"coarse_{k}": np.asarray(v) for k, v in self.coarse.items()}
        tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}.npz")
        np.savez(tmp, **arrays)
        os.replace(tmp, path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> MeshDistance:
        """Read a structure written by ``save`` (allow_pickle=False)."""
        with np.load(path, allow_pickle=False) as data:
            if int(data["version"]) != GRID_FORMAT_VERSION:
                raise ValueError(
                    f"{path}: distance grid version {int(data['version'])}, expected {GRID_FORMAT_VERSION}"
                )
            values = data["config"].tolist()
            fields = list(DistanceGridConfig.__dataclass_fields__)
            kinds = [type(getattr(DistanceGridConfig(), f)) for f in fields]
            config = DistanceGridConfig(**{f: k(v) for f, k, v in zip(fields, kinds, values, strict=True)})
            fine = {k[5:]: data[k] for k in data.files if k.startswith("fine_")}
            coarse = {k[7:]: data[k] for k in data.files if k.startswith("coarse_")}
            return cls(data["vertices"], data["faces"], fine, coarse, config, bool(data["watertight"]))

    # -- queries -------------------------------------------------------------------------
    def _device_arrays(self) -> dict:
        if getattr(self, "_wp", None) is None:
            k = _kernels()
            wp = k.wp
            self._wp = {
                "fsd": wp.array(np.ascontiguousarray(self.fine["sd"], dtype=np.float32), dtype=float),
                "fface": wp.array(np.ascontiguousarray(self.fine["face"], dtype=np.int32), dtype=wp.int32),
                "forigin": wp.vec3(*[float(x) for x in self.fine["origin"]]),
                "fspacing": float(self.fine["spacing"]),
                "csd": wp.array(np.ascontiguousarray(self.coarse["sd"], dtype=np.float32), dtype=float),
                "corigin": wp.vec3(*[float(x) for x in self.coarse["origin"]]),
                "cspacing": float(self.coarse["spacing"]),
                "tv": wp.array(self._tri.reshape(-1, 3).numpy(), dtype=wp.vec3),
                "tn": wp.array(self._normals.numpy(), dtype=wp.vec3),
                "adj": wp.array(edge_neighbours(self.faces), dtype=wp.int32),
            }
        return self._wp

    def signed_distance(self, points: torch.Tensor) -> torch.Tensor:
        """(..., 3) points in the object's frame -> (...) signed distances (float32)."""
        k = _kernels()
        wp = k.wp
        shape = points.shape[:-1]
        p = points.detach().reshape(-1, 3).to(torch.float32).contiguous()
        out = torch.empty(p.shape[0], dtype=torch.float32)
        if p.shape[0]:
            a = self._device_arrays()
            inputs = [
                wp.from_torch(p, dtype=wp.vec3),
                wp.from_torch(out),
                a["fsd"],
                a["fface"],
                a["forigin"],
                a["fspacing"],
                a["csd"],
                a["corigin"],
                a["cspacing"],
                a["tv"],
                a["tn"],
                a["adj"],
            ]
            wp.launch(k.grid_query, dim=p.shape[0], inputs=inputs)
            wp.synchronize()
        return out.reshape(shape)
