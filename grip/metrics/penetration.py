"""Hand-object penetration and contact metrics: volume (exact and voxel protocol), depth, contact ratio, heatmaps.

Volumes need closed, outward-oriented hand and object surfaces in metres (the project's closed hand
surfaces, ``HandPoser.surfaces``, and cleaned object meshes). Results are per hand, in cm^3 or mm.

* Exact volume: manifold3d's boolean intersection of the hand and the object solids, ``.volume()``; the
  object solid is built once, each hand-frame costs one ``Manifold`` construction and one intersection.
* Voxel protocol: the object's voxel centres on the lattice ``pitch * Z^3`` (all lattice points inside the
  object, or trimesh's surface voxels, see ``MetricConfig.voxel_object``), computed once; per hand-frame,
  the centres inside the hand are counted and the volume is count * pitch^3.
  Inside test (``lattice_winding``): the integer winding number from signed crossings of +z rays along the
  lattice columns, exact for closed meshes (a self-intersecting hand counts as the union of its parts,
  nonzero rule). Shared edges are evaluated bit-identically from both sides, so no crossing is lost or
  doubled; lattice points are nudged by ~1e-6 pitch so that rays never graze axis-aligned edges or vertices.
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import manifold3d
import numpy as np
import torch
import trimesh

from grip.geometry.distance import exact_signed_distance
from grip.metrics.config import DEFAULT_CONFIG, MetricConfig

HANDS = ("left", "right")
CM3 = 1e6  # m^3 -> cm^3
MM = 1000.0
LATTICE_NUDGE = 1e-6 * np.array([0.41421356, 0.73205081, 0.23606798])  # in units of the pitch


def solid(vertices: np.ndarray, faces: np.ndarray, name: str) -> manifold3d.Manifold:
    """A manifold3d solid of a closed, outward-oriented mesh (V, 3), (F, 3); ValueError naming ``name`` if not."""
    mesh = manifold3d.Mesh64(
        vert_properties=np.ascontiguousarray(vertices, dtype=np.float64),
        tri_verts=np.ascontiguousarray(faces, dtype=np.uint64),
    )
    result = manifold3d.Manifold(mesh)
    status = result.status()
    if status != manifold3d.Error.NoError:
        raise ValueError(f"{name} is not a valid closed manifold mesh (manifold3d: {status.name})")
    if result.volume() < 0:
        raise ValueError(f"{name} is inside out (negative volume): its faces must be oriented outwards")
    return result


def intersection_volume(a: manifold3d.Manifold, b: manifold3d.Manifold) -> float:
    """Volume (cm^3) of the intersection of two solids in metres."""
    return (a ^ b).volume() * CM3


def lattice_winding(
    vertices: np.ndarray, faces: np.ndarray, pitch: float, lo: np.ndarray, hi: np.ndarray
) -> np.ndarray:
    """Winding numbers (nx, ny, nz) int of a closed mesh (V, 3), (F, 3) at lattice points.

    The points are ``pitch * (index + LATTICE_NUDGE)`` for integer ``index`` in the box [lo, hi] (3,),
    inclusive. For an outward-oriented closed mesh the winding number is 1 inside, 0 outside.
    """
    lo, hi = np.asarray(lo, dtype=np.int64), np.asarray(hi, dtype=np.int64)
    shape = np.maximum(hi - lo + 1, 0)
    grid = np.zeros(int(np.prod(shape)), dtype=np.int32)
    v = np.asarray(vertices, dtype=np.float64) / pitch - LATTICE_NUDGE  # lattice points at integers
    faces = np.asarray(faces, dtype=np.int64)
    if grid.size == 0 or faces.size == 0:
        return grid.reshape(shape)
    tri, ix, iy = _triangle_columns(v[faces][:, :, :2], lo[:2], hi[:2])
    sign, z = _column_crossings(v, faces[tri], ix, iy)
    level = np.floor(z)
    keep = (sign != 0) & (level >= lo[2])  # crossings below the box reach no point of it
    level = np.minimum(level[keep], hi[2]).astype(np.int64) - lo[2]  # above it: every point of the column
    flat = ((ix[keep] - lo[0]) * shape[1] + (iy[keep] - lo[1])) * shape[2] + level
    grid += np.bincount(flat, weights=sign[keep], minlength=grid.size).astype(np.int32)
    grid = grid.reshape(shape)
    return np.flip(
        np.cumsum(np.flip(grid, axis=2), axis=2, dtype=np.int32), axis=2
    )  # a point sums the crossings above it


def _triangle_columns(xy: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every (triangle, lattice column) pair whose column lies in a triangle's xy bounding box (clipped to [lo, hi]).

    Args:
        xy: (F, 3, 2) projected triangles in lattice units.
    Returns:
        (P,) triangle index, (P,) column x index, (P,) column y index.
    """
    first = np.maximum(np.ceil(xy.min(axis=1)), lo).astype(np.int64)  # (F, 2)
    last = np.minimum(np.floor(xy.max(axis=1)), hi).astype(np.int64)
    extent = np.maximum(last - first + 1, 0)
    count = extent[:, 0] * extent[:, 1]
    tri = np.repeat(np.arange(len(xy)), count)
    local = np.arange(tri.size) - np.repeat(np.cumsum(count) - count, count)
    ny = extent[tri, 1]
    return tri, first[tri, 0] + local // ny, first[tri, 1] + local % ny


def _column_crossings(
    v: np.ndarray, faces: np.ndarray, ix: np.ndarray, iy: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Signed crossings of triangles (P, 3) with the vertical lines x = ix, y = iy (lattice units).

    Each edge function is computed from the edge's endpoints in increasing vertex order and then signed,
    so the two faces sharing an edge see the same value with opposite signs; an exact zero is broken by the
    edge's direction (``_canonical_positive``). Returns (P,) crossing signs (+1 where the face normal points
    up, -1 down, 0 for no crossing) and (P,) crossing heights z in lattice units.
    """
    px, py = ix.astype(np.float64), iy.astype(np.float64)
    edge_value = []
    for k in range(3):
        i, j = faces[:, (k + 1) % 3], faces[:, (k + 2) % 3]
        a, b = np.minimum(i, j), np.maximum(i, j)
        va, vb = v[a], v[b]
        s = (vb[:, 0] - va[:, 0]) * (py - va[:, 1]) - (vb[:, 1] - va[:, 1]) * (px - va[:, 0])
        edge_value.append(np.where(i < j, s, -s))
    e = np.stack(edge_value)  # (3, P), e[k] is the barycentric weight of vertex k times twice the signed area
    sign = np.where(_canonical_positive(e, faces), 1, -1)
    total = e.sum(axis=0)
    crossing = (sign[0] == sign[1]) & (sign[1] == sign[2]) & (total != 0)
    z = np.einsum("kp,pk->p", e, v[faces][:, :, 2]) / np.where(crossing, total, 1.0)
    return np.where(crossing, sign[0], 0), z


def _canonical_positive(e: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(3, P) tie-broken sign test of the edge values: an exact zero is positive in the edge's increasing
    vertex order, so exactly one of the two faces sharing the edge keeps it."""
    ascending = np.stack([faces[:, (k + 1) % 3] < faces[:, (k + 2) % 3] for k in range(3)])
    return np.where(e == 0, ascending, e > 0)


def _lattice_box(vertices: np.ndarray, pitch: float) -> tuple[np.ndarray, np.ndarray]:
    """Integer index box [lo, hi] (3,), (3,) of the lattice points inside the bounding box of (V, 3) vertices."""
    v = np.asarray(vertices, dtype=np.float64) / pitch - LATTICE_NUDGE
    return np.ceil(v.min(axis=0)).astype(np.int64), np.floor(v.max(axis=0)).astype(np.int64)


def _per_hand(hand_vertices: np.ndarray | Sequence[np.ndarray]) -> list[np.ndarray]:
    """(T, 2, V, 3) or a (left, right) pair of (T, V_h, 3) -> a list of two finite float64 (T, V_h, 3) arrays.

    Any 4-D array (numpy, or a CPU torch tensor) is read as (T, 2, V, 3)."""
    if getattr(hand_vertices, "ndim", None) == 4:
        stacked = np.asarray(hand_vertices, dtype=np.float64)
        hands = [stacked[:, 0], stacked[:, 1]]
    else:
        hands = [np.asarray(h, dtype=np.float64) for h in hand_vertices]
    if len(hands) != 2:
        raise ValueError(f"expected the two hands (left, right), got {len(hands)} arrays")
    if hands[0].shape[0] != hands[1].shape[0] or any(h.ndim != 3 or h.shape[2] != 3 for h in hands):
        raise ValueError(f"hand vertices must be (T, V, 3) with the same T, got {[h.shape for h in hands]}")
    for name, h in zip(HANDS, hands, strict=True):
        bad = np.flatnonzero(~np.isfinite(h).all(axis=(1, 2)))
        if bad.size:
            raise ValueError(f"{name} hand vertices are not finite in frames {bad[:10].tolist()}")
    return hands


class PenetrationVolume:
    """Penetration volume (cm^3) of closed hand surfaces into one rigid object, exact or voxel protocol.

    Everything about the object (its solid, its voxel centres) is built once; hand meshes change per frame
    and share their faces. Hands that do not reach the object's bounding box cost nothing.
    """

    def __init__(
        self,
        object_vertices: np.ndarray,
        object_faces: np.ndarray,
        hand_faces: Sequence[np.ndarray],
        config: MetricConfig = DEFAULT_CONFIG,
    ) -> None:
        """Object (Vo, 3) metres and (Fo, 3) faces, in the frame of the hand vertices; (left, right) hand faces
        (F_h, 3) into their hands' vertices. ValueError if the object is not a closed outward-oriented manifold."""
        if len(hand_faces) != 2:
            raise ValueError(f"expected the faces of the two hands (left, right), got {len(hand_faces)}")
        self.config = config
        self.object_vertices = np.asarray(object_vertices, dtype=np.float64)
        self.object_faces = np.asarray(object_faces, dtype=np.int64)
        self.hand_faces = [np.asarray(f, dtype=np.int64) for f in hand_faces]
        self.object = solid(self.object_vertices, self.object_faces, "object mesh")
        self.bounds = np.stack([self.object_vertices.min(axis=0), self.object_vertices.max(axis=0)])
        self.lo, self.occupied = self._object_voxels()

    def _object_voxels(self) -> tuple[np.ndarray, np.ndarray]:
        """The object's voxel centres as a dense mask (nx, ny, nz) bool over the lattice box starting at lo (3,)."""
        pitch = self.config.voxel_pitch
        if self.config.voxel_object == "solid":
            lo, hi = _lattice_box(self.object_vertices, pitch)
            return lo, lattice_winding(self.object_vertices, self.object_faces, pitch, lo, hi) != 0
        mesh = trimesh.Trimesh(self.object_vertices, self.object_faces, process=False)
        index = np.round(mesh.voxelized(pitch).points / pitch).astype(np.int64)
        lo = index.min(axis=0)
        mask = np.zeros(index.max(axis=0) - lo + 1, dtype=bool)
        mask[tuple((index - lo).T)] = True
        return lo, mask

    @property
    def voxel_centres(self) -> np.ndarray:
        """(N, 3) the object's voxel centres counted by the voxel protocol, metres (lattice points, nudged)."""
        index = np.argwhere(self.occupied) + self.lo
        return (index + LATTICE_NUDGE) * self.config.voxel_pitch

    def _reaches_object(self, vertices: np.ndarray) -> bool:
        return bool(np.all(vertices.min(axis=0) <= self.bounds[1]) and np.all(vertices.max(axis=0) >= self.bounds[0]))

    def exact(self, hand_vertices: np.ndarray | Sequence[np.ndarray], workers: int = 1) -> np.ndarray:
        """(T, 2) exact intersection volumes (cm^3) of hand surfaces (T, 2, V, 3) or a (left, right) pair of
        (T, V_h, 3), metres. ``workers`` threads share the hand-frames (manifold3d releases the GIL).
        ValueError naming the hand and frame whose mesh is not a valid closed outward-oriented manifold."""
        hands = _per_hand(hand_vertices)
        out = np.zeros((hands[0].shape[0], 2))
        jobs = [(t, h) for h in range(2) for t in range(out.shape[0]) if self._reaches_object(hands[h][t])]

        def volume(job: tuple[int, int]) -> float:
            t, h = job
            return intersection_volume(
                solid(hands[h][t], self.hand_faces[h], f"{HANDS[h]} hand mesh (frame {t})"), self.object
            )

        with ThreadPoolExecutor(max(1, workers)) as pool:
            for (t, h), value in zip(jobs, pool.map(volume, jobs), strict=True):
                out[t, h] = value
        return out

    def voxel(self, hand_vertices: np.ndarray | Sequence[np.ndarray]) -> np.ndarray:
        """(T, 2) voxel-protocol volumes (cm^3): object voxel centres inside each hand surface times pitch^3.

        Hands as in ``exact``; the inside test is ``lattice_winding`` (nonzero winding number)."""
        hands = _per_hand(hand_vertices)
        pitch = self.config.voxel_pitch
        out = np.zeros((hands[0].shape[0], 2))
        top = self.lo + np.array(self.occupied.shape) - 1
        for h, (verts, faces) in enumerate(zip(hands, self.hand_faces, strict=True)):
            for t, frame in enumerate(verts):
                lo, hi = _lattice_box(frame, pitch)
                lo, hi = np.maximum(lo, self.lo), np.minimum(hi, top)
                if np.any(hi < lo):
                    continue
                inside = lattice_winding(frame, faces, pitch, lo, hi) != 0
                block = self.occupied[tuple(slice(a, b + 1) for a, b in zip(lo - self.lo, hi - self.lo, strict=True))]
                out[t, h] = np.count_nonzero(inside & block) * pitch**3 * CM3
        return out


def hand_signed_distance(
    hand_vertices: np.ndarray, object_vertices: np.ndarray, object_faces: np.ndarray
) -> np.ndarray:
    """(T, 2, V) exact signed distances (m, negative inside) of hand vertices (T, 2, V, 3) to a closed object mesh.

    Brute force over every face (``grip.geometry.distance.exact_signed_distance``, O(T V F)): a reference for
    evaluation; a pipeline with a ``MeshDistance`` of the object should pass its distances instead.
    """
    points = np.asarray(hand_vertices, dtype=np.float64)
    sd = exact_signed_distance(
        torch.from_numpy(points.reshape(-1, 3)),
        torch.as_tensor(np.asarray(object_vertices, dtype=np.float64)),
        torch.as_tensor(np.asarray(object_faces, dtype=np.int64)),
    )
    return sd.numpy().reshape(points.shape[:-1])


def _signed_distances(signed_distance: np.ndarray) -> np.ndarray:
    """(T, 2, V) float64, or ValueError."""
    sd = np.asarray(signed_distance, dtype=np.float64)
    if sd.ndim != 3 or sd.shape[1] != 2:
        raise ValueError(f"expected (T, 2, V) signed distances, got {sd.shape}")
    return sd


def max_penetration_depth(signed_distance: np.ndarray) -> np.ndarray:
    """(T, 2) largest depth (mm) of any hand vertex inside the object, 0 where none is, from (T, 2, V) signed
    distances (m, negative inside)."""
    sd = _signed_distances(signed_distance)
    return MM * np.maximum(-sd.min(axis=-1), 0.0)


def contact_ratio(signed_distance: np.ndarray, grasp: np.ndarray, config: MetricConfig = DEFAULT_CONFIG) -> np.ndarray:
    """(2,) share of grasp frames in which some hand vertex is inside the object or within
    ``config.contact_ratio_threshold`` of its surface; NaN for a hand with no grasp frame.

    Args:
        signed_distance: (T, 2, V) signed distances (m, negative inside).
        grasp: (T, 2) bool, the frames (per hand) that should be in contact.
    """
    sd, grasp = _signed_distances(signed_distance), np.asarray(grasp, dtype=bool)
    if grasp.shape != sd.shape[:2]:
        raise ValueError(f"grasp mask {grasp.shape} does not match signed distances {sd.shape}")
    touching = sd.min(axis=-1) <= config.contact_ratio_threshold
    count = grasp.sum(axis=0)
    return np.divide((touching & grasp).sum(axis=0), count, out=np.full(2, np.nan), where=count > 0)


def contact_heatmap(signed_distance: np.ndarray, config: MetricConfig = DEFAULT_CONFIG) -> np.ndarray:
    """(2, V) per-vertex contact frequency over the frames: share of frames with signed distance (T, 2, V)
    below ``config.contact_threshold``."""
    return (_signed_distances(signed_distance) < config.contact_threshold).mean(axis=0)


class HeatmapSimilarity(NamedTuple):
    """Per hand (2,): ``pearson`` correlation of the frequencies (NaN where a map is constant) and ``iou`` of
    the vertex sets with frequency >= ``MetricConfig.heatmap_level`` (NaN where both sets are empty)."""

    pearson: np.ndarray
    iou: np.ndarray


def heatmap_similarity(a: np.ndarray, b: np.ndarray, config: MetricConfig = DEFAULT_CONFIG) -> HeatmapSimilarity:
    """Similarity of two (2, V) contact heatmaps (e.g. prediction vs ground truth), per hand."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 2 or a.shape[0] != 2:
        raise ValueError(f"expected two (2, V) heatmaps, got {a.shape} and {b.shape}")
    da, db = a - a.mean(axis=1, keepdims=True), b - b.mean(axis=1, keepdims=True)
    norm = np.sqrt((da**2).sum(axis=1) * (db**2).sum(axis=1))
    pearson = np.divide((da * db).sum(axis=1), norm, out=np.full(2, np.nan), where=norm > 0)
    sa, sb = a >= config.heatmap_level, b >= config.heatmap_level
    union = (sa | sb).sum(axis=1)
    iou = np.divide((sa & sb).sum(axis=1), union, out=np.full(2, np.nan), where=union > 0)
    return HeatmapSimilarity(pearson, iou)
