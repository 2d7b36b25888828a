"""Sensors: the full sensor set of both hands against a 5k-face real object.

Object: pybullet_data's duck, cleaned (scale 0.1: 16 cm), subdivided and decimated
to 5,000 faces. Motion: the demo's reach-and-grasp (approach, contact,
manipulation), tiled to many frames, with the object where the demo's box was.
Reports, in one run: sensor frames/s (2 x 1024 ambient + 2 x 99 proximity + future
cues + voxel), the raw query primitive's points/s on the same points, the error
against the exact brute-force reference for points within 2 cm of the surface, the
per-object build time, and the peak memory of a shard-writing precompute.
"""

from __future__ import annotations

import dataclasses
import resource
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from bench.timing import best_rate
from grip.body.anny_backend import AnnyBody
from grip.demo import make_demo_sequence
from grip.geometry.distance import MeshDistance, exact_signed_distance
from grip.sensors import SensorConfig, compute_sensors
from grip.sensors.features import SensorRig, sequence_rotations


def bench_object(folder: Path, faces: int = 5000):
    """The cleaned, 5k-face duck as a trimesh."""
    import pybullet_data
    import trimesh

    from grip.mesh.clean import CleanConfig, clean_mesh
    from grip.mesh.cleaned import load_clean_mesh

    src = Path(pybullet_data.getDataPath()) / "duck.obj"
    first = clean_mesh(src, folder / "duck.ply", config=CleanConfig(scale=0.1))
    mesh = load_clean_mesh(folder / "duck.ply")
    while len(mesh.faces) < faces:
        mesh = mesh.subdivide()
    mesh.export(folder / "duck_dense.ply")
    clean_mesh(folder / "duck_dense.ply", folder / "duck_5k.ply", config=CleanConfig(face_budget=faces))
    out = load_clean_mesh(folder / "duck_5k.ply")
    assert isinstance(out, trimesh.Trimesh)
    return out, first


def _tile(seq, repeats: int):
    tile = {
        k: np.concatenate([getattr(seq, k)] * repeats)
        for k in ("root_orient", "root_transl", "pose", "object_rotation", "object_transl")
    }
    return dataclasses.replace(seq, **tile, hands_gt=None, contact=None, phase=None)


def run(quick: bool = False) -> dict:
    torch.manual_seed(0)
    body = AnnyBody(dtype=torch.float32)
    with tempfile.TemporaryDirectory() as tmp:
        mesh, _ = bench_object(Path(tmp))
        start = time.perf_counter()
        distance = MeshDistance.build(mesh.vertices, mesh.faces, watertight=bool(mesh.is_watertight))
        build_s = time.perf_counter() - start
        base, _, _ = make_demo_sequence(body)
        base.object_rotation[:] = np.eye(3)
        seq = _tile(base, 12 if quick else 40)
        config = SensorConfig(hand_input="mean")
        rig = SensorRig(body, torch.as_tensor(seq.shape, dtype=body.dtype), config)
        repeats = 2 if quick else 5
        fps = best_rate(lambda: compute_sensors(body, seq, distance, config, rig=rig), seq.n_frames, repeats)

        rotations = sequence_rotations(body, seq, config)
        ambient, samples = rig.hand_points(rotations, torch.as_tensor(seq.root_transl, dtype=torch.float32))
        offset = torch.as_tensor(seq.object_transl[:, None, None], dtype=torch.float32)
        points = (torch.cat([ambient, samples], dim=2) - offset).reshape(-1, 3)  # object frame (R = I here)
        qps = best_rate(lambda: distance.signed_distance(points), points.shape[0], repeats)
        sd = distance.signed_distance(points)
        # before the exact check, whose brute force would dominate the peak memory
        peak = _precompute_peak_memory(body, base, distance, config, 10_000 if quick else 100_000, Path(tmp))
        near = points[sd.abs() < 0.02]
        gen = torch.Generator().manual_seed(0)
        check = near[torch.randperm(near.shape[0], generator=gen)[: 600 if quick else 3000]]
        exact = exact_signed_distance(check.double(), torch.tensor(mesh.vertices), torch.tensor(mesh.faces))
        err = (distance.signed_distance(check).double() - exact).abs()
        sign_ok = ((distance.signed_distance(check) < 0) == (exact < 0))[exact.abs() > 1e-5].float().mean()
    return {
        "benchmark": "sensors",
        "quick": quick,
        "object_faces": len(mesh.faces),
        "frames": seq.n_frames,
        "frames_per_s": round(fps, 1),
        "query_points_per_s": round(qps, 1),
        "points_per_frame": int(points.shape[0] // seq.n_frames),
        "near_surface_share": round(float((sd.abs() < 0.02).float().mean()), 4),
        "max_error_mm_near_surface": round(float(err.max()) * 1000, 6),
        "p99_error_mm_near_surface": round(float(err.quantile(0.99)) * 1000, 6),
        "sign_agreement_near_surface": round(float(sign_ok), 6),
        "checked_points": int(check.shape[0]),
        "distance_build_s": round(build_s, 2),
        "fine_grid_nodes": int(np.prod(distance.fine["counts"])),
        "coarse_grid_nodes": int(np.prod(distance.coarse["counts"])),
        **peak,
    }


def _precompute_peak_memory(body, base, distance, config, frames: int, folder: Path) -> dict:
    """Sensors of ``frames`` frames (sequences of the demo length) written to shards: peak RSS and time."""
    from grip.data.shards import ShardWriter

    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    rig = SensorRig(body, torch.as_tensor(base.shape, dtype=body.dtype), config)
    start = time.perf_counter()
    seq = _tile(base, 10)
    n = max(1, frames // seq.n_frames)
    with ShardWriter(folder / "shards", provenance={"sensor_config": config.digest()}) as writer:
        for i in range(n):
            features = compute_sensors(body, seq, distance, config, rig=rig).as_dict()
            features.pop("voxel")  # as measured: the stored ambient_sd gives it
            writer.add(f"seq{i:05d}", features)
    seconds = time.perf_counter() - start
    size = sum(p.stat().st_size for p in (folder / "shards").glob("*.h5"))
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return {
        "precompute_frames": n * seq.n_frames,
        "precompute_frames_per_s": round(n * seq.n_frames / seconds, 1),
        "precompute_peak_rss_mb": round(peak / 1024, 1),
        "rss_before_precompute_mb": round(before / 1024, 1),
        "shard_bytes_per_frame": round(size / (n * seq.n_frames), 1),
    }
