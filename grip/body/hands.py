"""Hand definitions shared by the backends: the 99-vertex sample, the closed
hand surface, fingertips, anatomical joint limits, and the versioned asset file.

Everything here is derived from a model's own template mesh and skinning
weights, so the same code builds the assets of any backend.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
import trimesh

from grip.body.base import FINGERS, N_HAND_SAMPLES

ASSET_VERSION = 1

# Anatomical limits [min, max] (rad) of (flexion, twist, abduction) per joint level.
# Long fingers: MCP, PIP, DIP. Thumb: CMC, MCP, IP. Hand-anatomy ranges, widened a
# little so captured poses are not clipped.
LONG_FINGER_LIMITS = np.array(
    [
        [[-0.35, 1.65], [-0.20, 0.20], [-0.40, 0.40]],
        [[-0.10, 1.90], [-0.10, 0.10], [-0.10, 0.10]],
        [[-0.15, 1.45], [-0.10, 0.10], [-0.10, 0.10]],
    ]
)
THUMB_LIMITS = np.array(
    [
        [[-0.70, 1.00], [-0.70, 0.70], [-0.70, 0.90]],
        [[-0.40, 1.10], [-0.30, 0.30], [-0.30, 0.30]],
        [[-0.40, 1.40], [-0.15, 0.15], [-0.15, 0.15]],
    ]
)


def finger_limits() -> torch.Tensor:
    """(2, 15, 3, 2) limits in the canonical joint order, the same for both hands."""
    per_hand = np.concatenate([THUMB_LIMITS] + [LONG_FINGER_LIMITS] * 4)  # (15, 3, 2)
    return torch.tensor(np.stack([per_hand, per_hand]), dtype=torch.float64)


def farthest_point_sample(
    points: np.ndarray, count: int, seeds: list[int], importance: np.ndarray | None = None
) -> np.ndarray:
    """Indices of ``count`` points of (N, 3) ``points`` by farthest-point sampling.

    Starts from ``seeds``; each next point maximises ``importance * distance`` to the
    chosen set (importance > 1 draws more samples to a region). Deterministic.
    """
    weight = np.ones(len(points)) if importance is None else importance
    chosen = list(dict.fromkeys(seeds))
    dist = np.full(len(points), np.inf)
    for c in chosen:
        dist = np.minimum(dist, np.linalg.norm(points - points[c], axis=1))
    while len(chosen) < count:
        nxt = int(np.argmax(weight * dist))
        chosen.append(nxt)
        dist = np.minimum(dist, np.linalg.norm(points - points[nxt], axis=1))
    return np.array(chosen, dtype=np.int64)


def palm_frame(
    joint_pos: np.ndarray, side: str, wrist: int, middle_base: int, index_base: int, pinky_base: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit (distal, radial, volar normal) of a hand from (J, 3) joint positions.

    distal = wrist -> middle base; radial = pinky base -> index base, made orthogonal
    to distal; the normal points out of the palm (fingers flex towards it).
    """
    f = joint_pos[middle_base] - joint_pos[wrist]
    f = f / np.linalg.norm(f)
    t = joint_pos[index_base] - joint_pos[pinky_base]
    t = t - f * (t @ f)
    t = t / np.linalg.norm(t)
    n = np.cross(t, f) if side == "right" else np.cross(f, t)
    return f, t, n


def hand_surface(faces: np.ndarray, in_hand: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The hand part of a body mesh, closed by a fan at the wrist.

    Args:
        faces: (F, 3) body faces.
        in_hand: (V,) bool, vertices that belong to the hand.
    Returns:
        surface_vertices (Vh,) body indices, surface_faces (F', 3) local indices with
        Vh = the cap centre, cap_loop (L,) local indices of the boundary loop.
    """
    hand_faces = faces[in_hand[faces].all(axis=1)]
    hand_faces = _largest_component(hand_faces)
    surface_vertices = np.unique(hand_faces)
    local = np.full(in_hand.shape[0], -1, dtype=np.int64)
    local[surface_vertices] = np.arange(surface_vertices.size)
    lf = local[hand_faces]
    directed = np.concatenate([lf[:, [0, 1]], lf[:, [1, 2]], lf[:, [2, 0]]])
    undirected = np.sort(directed, axis=1)
    _, inverse, counts = np.unique(undirected, axis=0, return_inverse=True, return_counts=True)
    boundary = directed[counts[inverse.reshape(-1)] == 1]
    if boundary.size == 0:
        raise ValueError("the hand part of the mesh has no boundary to cap")
    _check_single_loop(boundary)
    centre = surface_vertices.size
    cap = np.column_stack([boundary[:, 1], boundary[:, 0], np.full(len(boundary), centre)])
    cap_loop = np.unique(boundary)
    return surface_vertices, np.concatenate([lf, cap]), cap_loop


def _largest_component(faces: np.ndarray) -> np.ndarray:
    labels = trimesh.graph.connected_component_labels(trimesh.graph.face_adjacency(faces), node_count=len(faces))
    keep = np.bincount(labels).argmax()
    return faces[labels == keep]


def _check_single_loop(boundary: np.ndarray) -> None:
    nxt = {int(a): int(b) for a, b in boundary}
    if len(nxt) != len(boundary):
        raise ValueError("the hand boundary is not a simple loop")
    start = int(boundary[0, 0])
    node, steps = nxt[start], 1
    while node != start:
        node, steps = nxt[node], steps + 1
        if steps > len(boundary):
            break
    if steps != len(boundary):
        raise ValueError(f"the hand boundary has several loops ({len(boundary)} edges, first loop {steps})")


def fingertips(
    vertices: np.ndarray, dominant: np.ndarray, distal_joints: list[int], joint_pos: np.ndarray, candidates: np.ndarray
) -> np.ndarray:
    """(5,) per finger, the vertex dominated by its distal joint farthest from that joint."""
    tips = []
    for j in distal_joints:
        ids = candidates[dominant[candidates] == j]
        if ids.size == 0:
            raise ValueError(f"no vertex is dominated by distal joint {j}")
        tips.append(int(ids[np.argmax(np.linalg.norm(vertices[ids] - joint_pos[j], axis=1))]))
    return np.array(tips, dtype=np.int64)


def build_hand_assets(
    vertices: np.ndarray,
    faces: np.ndarray,
    weights: np.ndarray,
    hand_joints: list[int],
    finger_joints: np.ndarray,
    wrist: int,
    middle_base: int,
    joint_pos: np.ndarray,
    side: str,
) -> dict:
    """Assets of one hand from a model's mesh at its flat pose.

    The 99 samples: seeded with the palm centre and the five finger pads (the most
    palm-facing vertex of each distal segment), then farthest-point sampling that
    favours the palm side (x1.5) over the back and the wrist stump (x0.5).

    Args:
        vertices: (V, 3) posed at the flat hand; faces: (F, 3).
        weights: (V, J) dense skinning weights; hand_joints: joints of the hand
            (wrist and everything below it).
        finger_joints: (15,) canonical order; joint_pos: (J, 3) at the same pose.
    Returns:
        dict of numpy arrays: sample_vertices, surface_vertices, surface_faces,
        cap_loop, fingertip_vertices.
    """
    in_hand = weights[:, hand_joints].sum(1) > 0.5
    surface_vertices, surface_faces, cap_loop = hand_surface(faces, in_hand)
    points = vertices[surface_vertices]
    closed = np.concatenate([points, points[cap_loop].mean(0, keepdims=True)])
    normals = trimesh.Trimesh(closed, surface_faces, process=False).vertex_normals[:-1]
    distal, _, volar = palm_frame(joint_pos, side, wrist, middle_base, int(finger_joints[3]), int(finger_joints[12]))
    dominant = weights.argmax(1)[surface_vertices]
    palm_centre = 0.5 * (joint_pos[wrist] + joint_pos[middle_base])
    palm = np.where(
        np.isin(dominant, finger_joints),
        np.inf,
        np.linalg.norm(points - palm_centre, axis=1) - 0.02 * (normals @ volar),
    )
    seeds = [int(np.argmin(palm))]
    for f in range(len(FINGERS)):
        on_distal = np.flatnonzero(dominant == finger_joints[3 * f + 2])
        seeds.append(int(on_distal[np.argmax(normals[on_distal] @ volar)]))
    importance = np.where(normals @ volar > 0.2, 1.5, 1.0)
    importance[(points - joint_pos[wrist]) @ distal < 0.0] = 0.5
    samples = surface_vertices[farthest_point_sample(points, N_HAND_SAMPLES, seeds, importance)]
    tips = fingertips(
        vertices,
        weights.argmax(1),
        [int(finger_joints[3 * f + 2]) for f in range(len(FINGERS))],
        joint_pos,
        surface_vertices,
    )
    return {
        "sample_vertices": samples,
        "surface_vertices": surface_vertices,
        "surface_faces": surface_faces,
        "cap_loop": cap_loop,
        "fingertip_vertices": tips,
    }


def save_assets(path: Path, model_id: str, n_vertices: int, per_side: dict[str, dict]) -> None:
    """Write a versioned JSON hand-asset file (atomic rename)."""
    doc = {
        "asset_version": ASSET_VERSION,
        "model": model_id,
        "n_vertices": int(n_vertices),
        "hands": {side: {k: np.asarray(v).tolist() for k, v in assets.items()} for side, assets in per_side.items()},
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(doc, separators=(",", ":")))
    tmp.replace(path)


def load_assets(path: Path, model_id: str, n_vertices: int) -> dict[str, dict[str, np.ndarray]]:
    """Read a hand-asset file, checking version, model and vertex count."""
    doc = json.loads(Path(path).read_text())
    if doc.get("asset_version") != ASSET_VERSION or doc.get("model") != model_id or doc.get("n_vertices") != n_vertices:
        raise ValueError(
            f"{path}: hand assets are for {doc.get('model')!r} v{doc.get('asset_version')} with "
            f"{doc.get('n_vertices')} vertices, expected {model_id!r} v{ASSET_VERSION} with {n_vertices}"
        )
    return {side: {k: np.asarray(v, dtype=np.int64) for k, v in a.items()} for side, a in doc["hands"].items()}
