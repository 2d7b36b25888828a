"""Grasp transfer (the paper's supplementary application): the same body motion with another object.

``transfer_sequence`` replaces a sequence's object by another mesh of about the same size: the new mesh
is scaled so that its bounding-box diagonal equals the old one's and moved so that the two boxes share
their centre in the object frame; then it is shifted (``contact_shift``) so that the point of the hands
closest to the old object (mean hands, over all frames) is as far from the new surface as it was from
the old one: the wrists come from the body motion and cannot move, so without this a thinner object
would be out of the fingers' reach. It follows the old object's rigid motion (same rotation and
translation per frame). Everything tied to the old object goes: ground-truth hands and contact labels;
the phase labels (reach, grasp, release timing of the body motion) stay. The hands are then generated
for the new object by the inference pipeline (stage-1 sensors recomputed against it, CNet, RNet), and
scored without ground truth: penetration, contact ratio (``grip.evaluate``) and physics stability
(``grip.physics``).

Files (``run_transfer``): the new mesh (cleaned PLY, in the object frame), the upgraded sequence
(canonical HDF5, naming that mesh) and a JSON summary: sizes, scale, metrics per hand, physics readings
and runtime.
"""

from __future__ import annotations

import dataclasses
import hashlib
import time
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from grip.body.base import BodyModel
from grip.data.jsonable import json_ready
from grip.data.posing import HandPosing, signed_distances, to_object_frame
from grip.data.sequence import Sequence, read_sequence, write_sequence
from grip.evaluate.sequence import HandEvaluator
from grip.files import atomic_write_bytes, portable_path
from grip.geometry.distance import MeshDistance
from grip.inference import Pipeline, upgraded_sequence
from grip.mesh.cleaned import distance_for_mesh, load_clean_mesh
from grip.physics.sequence import check_sequence_physics


def size_of(mesh: trimesh.Trimesh) -> float:
    """The bounding-box diagonal (m): the size two objects are matched by."""
    return float(np.linalg.norm(mesh.extents))


def matched_mesh(source: trimesh.Trimesh, target: trimesh.Trimesh) -> tuple[trimesh.Trimesh, float]:
    """``target`` scaled to ``source``'s bounding-box diagonal, its box centred on ``source``'s: (mesh, scale)."""
    scale = size_of(source) / size_of(target)
    centre_source = source.bounds.mean(axis=0)
    centre_target = target.bounds.mean(axis=0)
    vertices = (np.asarray(target.vertices) - centre_target) * scale + centre_source
    return trimesh.Trimesh(vertices, np.asarray(target.faces), process=False), scale


def contact_shift(source: trimesh.Trimesh, target: trimesh.Trimesh, point: np.ndarray) -> np.ndarray:
    """(3,) translation of ``target`` that gives ``point`` (object frame) the signed distance it has to ``source``."""
    (closest_source,), _, (tri_source,) = trimesh.proximity.closest_point(source, point[None])
    (closest_target,), _, (tri_target,) = trimesh.proximity.closest_point(target, point[None])
    sd_source = float(np.dot(point - closest_source, source.face_normals[tri_source]))
    normal = target.face_normals[tri_target]
    sd_target = float(np.dot(point - closest_target, normal))
    return (sd_target - sd_source) * normal


def closest_hand_point(body: BodyModel, seq: Sequence, distance: MeshDistance) -> np.ndarray:
    """(3,) the vertex of the mean hands closest to the object over the whole sequence, in the object frame."""
    mean = np.broadcast_to(body.mean_hand().double().numpy(), (seq.n_frames, 2, 15, 3, 3))
    surfaces = HandPosing(body, seq.shape)(seq, mean).surfaces  # (T, 2, V + 1, 3)
    sd = signed_distances(distance, seq, surfaces)
    t, h, v = np.unravel_index(int(np.argmin(sd)), sd.shape)
    return to_object_frame(surfaces[t : t + 1, h, v : v + 1], seq)[0, 0]


def transfer_sequence(seq: Sequence, object_id: str, mesh_file: str, mesh_sha256: str, scale: float) -> Sequence:
    """``seq`` holding ``object_id`` (its mesh at ``mesh_file``, relative to the sequence file) on the same
    rigid motion; ground-truth hands and contact labels dropped; the provenance names the transfer."""
    provenance = {k: v for k, v in seq.provenance.items() if k != "created_utc"}
    provenance |= {"transfer_from_object": seq.object_id, "transfer_scale": f"{scale:.6g}"}
    return dataclasses.replace(
        seq,
        object_id=object_id,
        object_mesh=mesh_file,
        object_mesh_sha256=mesh_sha256,
        hands_gt=None,
        contact=None,
        provenance=provenance,
    )


def _write_ply(mesh: trimesh.Trimesh, path: Path) -> str:
    """Binary PLY written atomically; its sha256."""
    data = trimesh.exchange.ply.export_ply(mesh, encoding="binary", vertex_normal=False, include_attributes=False)
    atomic_write_bytes(path, data)
    return hashlib.sha256(data).hexdigest()


def run_transfer(
    sequence: str | Path,
    source_mesh: str | Path,
    target_mesh: str | Path,
    object_id: str,
    out_sequence: str | Path,
    out_mesh: str | Path,
    pipeline: Pipeline,
    every: int = 3,
    max_frames: int = 40,
) -> dict[str, Any]:
    """Transfer one sequence to ``target_mesh`` (a cleaned mesh), generate its hands with ``pipeline``
    (``grip.inference.Pipeline``), score them; write the mesh and the sequence; return the summary."""
    start = time.perf_counter()
    out_sequence, out_mesh = Path(out_sequence), Path(out_mesh)
    seq = read_sequence(sequence)
    source, target = load_clean_mesh(source_mesh), load_clean_mesh(target_mesh)
    mesh, scale = matched_mesh(source, target)
    point = closest_hand_point(pipeline.body, seq, distance_for_mesh(source_mesh))
    shift = contact_shift(source, mesh, point)
    mesh.apply_translation(shift)
    digest = _write_ply(mesh, out_mesh)
    relative = portable_path(out_mesh, out_sequence.parent)
    moved = transfer_sequence(seq, object_id, relative, digest, scale)
    distance = distance_for_mesh(out_mesh)
    prediction = pipeline.predict_sequence(moved, distance)
    provenance = pipeline.provenance(Path(sequence))
    upgraded = upgraded_sequence(moved, prediction, pipeline.body, provenance, relative)
    out_sequence.parent.mkdir(parents=True, exist_ok=True)
    write_sequence(upgraded, out_sequence)
    body = pipeline.body
    metrics = HandEvaluator(body, upgraded, mesh, distance, upgraded).evaluate().summary
    physics, _ = check_sequence_physics(body, upgraded, mesh, distance, every=every, max_frames=max_frames)
    summary = {
        "sequence": seq.sequence_id,
        "from_object": seq.object_id,
        "to_object": object_id,
        "size_from_m": size_of(source),
        "size_to_m": size_of(target),
        "scale": scale,
        "shift_m": shift.tolist(),
        "frames": seq.n_frames,
        "hands": {side: metrics["hands"][side] for side in ("right", "left")},
        "physics": physics,
        "prediction_seconds": prediction.timings.get("total"),
        "seconds": round(time.perf_counter() - start, 3),
    }
    return json_ready(summary)
