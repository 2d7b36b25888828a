"""The embedded demo: what the pipeline can do so far, end to end on one sequence.

1. builds the default (Anny) body and its hands;
2. makes a 3 s reach-and-grasp sequence towards a box: the arm reaches with a
   minimum-jerk profile, the right hand pre-shapes open then closes (ground truth),
   the input hands are flat;
3. writes it as a canonical sequence file and reads it back (validated);
4. runs the hand fast path over all frames and measures the proximity-sensor
   distances of the 2x99 sampled vertices to the box (exact analytic box distance);
5. writes a figure and a JSON summary.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import torch
import trimesh

from grip.body import load_body_model
from grip.body.hands import palm_frame
from grip.data.sequence import PHASES, Sequence, read_sequence, write_sequence
from grip.files import sha256_file
from grip.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle
from grip.geometry.trajectory import min_jerk

FPS = 30.0
BOX_HALF = np.array([0.03, 0.03, 0.06])  # a 6 x 6 x 12 cm box


def box_signed_distance(points: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Exact signed distance (..., 3) -> (...) of points (box frame) to an axis-aligned box."""
    q = np.abs(points) - half
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
    return outside + np.minimum(q.max(axis=-1), 0.0)


def _finger_angles(curl: float, spread: float) -> np.ndarray:
    """(15, 3) anatomical angles of one hand: 0 = flat, 1 = closed, negative = opened."""
    thumb = [[0.55 * curl, 0.0, 0.35 * curl], [0.45 * curl, 0.0, 0.0], [0.45 * curl, 0.0, 0.0]]
    long = [[0.85 * curl, 0.0, 0.0], [1.0 * curl, 0.0, 0.0], [0.6 * curl, 0.0, 0.0]]
    angles = np.array(thumb + long * 4)
    angles[3::3, 2] += spread * np.array([0.15, 0.0, -0.12, -0.25])  # MCP abduction fans the fingers
    return angles


def make_demo_sequence(body, n_frames: int = 90) -> tuple[Sequence, np.ndarray, np.ndarray]:
    """The demo sequence; also the input and ground-truth rotations (T, J, 3, 3)."""
    t = np.arange(n_frames) / FPS
    reach = min_jerk(t / 1.4)
    phase = np.select([t < 0.2, t < 1.3, t < 1.9, t < 2.5], [0, 1, 2, 3], 3).astype(np.int8)
    rot = body.identity_rotations(n_frames).double()
    upper, lower = body.bone("upperarm01.R"), body.bone("lowerarm01.R")
    rot[:, upper] = axis_angle_to_matrix(torch.tensor(np.outer(reach, [0.95, 0.0, 0.15])))
    rot[:, lower] = axis_angle_to_matrix(torch.tensor(np.outer(reach, [0.75, 0.0, 0.0])))
    # Right hand: opens wider than the grasp while approaching, closes at 1.3-1.9 s.
    opening = -0.25 * np.sin(np.pi * np.clip(t / 1.3, 0, 1))
    curl = np.where(t < 1.3, opening, 0.55 * min_jerk((t - 1.3) / 0.6))
    right = np.stack([_finger_angles(c, 1.0) for c in curl])
    left = np.broadcast_to(_finger_angles(0.2, 0.0), right.shape)
    angles = torch.tensor(np.stack([left, right], axis=1))
    gt = body.set_fingers(rot, body.fingers_from_angles(angles).double())
    flat = body.set_fingers(rot, body.flat_hand().double().expand(n_frames, 2, 15, 3, 3))

    poser = body.hand_poser()
    with torch.no_grad():
        final = poser.pose(gt[-1:].to(body.dtype), torch.zeros(1, 3, dtype=body.dtype))
    frame = final.wrist_frames[0, 1].double().numpy()
    joints = final.joints[0, 1].double().numpy()
    palm = 0.5 * (frame[:3, 3] + joints[7])  # wrist and middle base
    box_rotation = _palm_axes(joints)  # box x faces the palm, z runs along the fingers
    # Slide the box along the palm normal until no sampled vertex of the closed hand is inside.
    local = (final.samples[0, 1].double().numpy() - palm) @ box_rotation
    footprint = (np.abs(local[:, 1]) < BOX_HALF[1]) & (np.abs(local[:, 2]) < BOX_HALF[2])
    face = max(0.0, float(local[footprint, 0].max())) if footprint.any() else 0.0
    centre = palm + box_rotation[:, 0] * (face + 0.002 + BOX_HALF[0])

    gt_rotvec = matrix_to_axis_angle(gt).numpy()
    seq = Sequence(
        sequence_id="demo_reach_box",
        body_model=body.name,
        shape=body.default_shape().double().numpy(),
        root_orient=gt_rotvec[:, 0],
        root_transl=np.zeros((n_frames, 3)),
        pose=matrix_to_axis_angle(flat).numpy()[:, 1:],
        fps=FPS,
        object_id="box_6x6x12cm",
        object_mesh="box.ply",
        object_mesh_sha256="",
        object_rotation=np.broadcast_to(box_rotation, (n_frames, 3, 3)).copy(),
        object_transl=np.broadcast_to(centre, (n_frames, 3)).copy(),
        hands_gt=matrix_to_axis_angle(body.get_fingers(gt)).numpy(),
        contact=np.stack([np.zeros(n_frames, bool), phase >= 2], axis=1),
        phase=phase,
        provenance={"source_file": "grip.demo", "config_hash": "demo-v1"},
    )
    return seq, flat.numpy(), gt.numpy()


def _palm_axes(joints: np.ndarray) -> np.ndarray:
    """(16, 3) right-hand joints (wrist, then canonical fingers) -> (3, 3) columns (volar, radial, distal)."""
    distal, radial, volar = palm_frame(joints, "right", 0, 7, 4, 13)
    axes = np.column_stack([volar, radial, distal])
    if np.linalg.det(axes) < 0:
        axes[:, 1] *= -1
    return axes


def run_demo(out_dir: str | Path) -> dict:
    """Run the demo; write ``sequence.h5``, ``box.ply``, ``demo.png``, ``summary.json`` into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    body = load_body_model("anny")
    seconds_model = time.perf_counter() - start
    box = trimesh.creation.box(extents=2 * BOX_HALF)
    box.export(out / "box.ply")
    seq, flat, gt = make_demo_sequence(body)
    seq.object_mesh_sha256 = sha256_file(out / "box.ply", chars=16)
    path = write_sequence(seq, out / "sequence.h5")
    back = read_sequence(path)

    poser = body.hand_poser(torch.as_tensor(back.shape, dtype=body.dtype))
    transl = torch.as_tensor(back.root_transl, dtype=body.dtype)
    distances = {}
    timing = {}
    for name, rot in (("input_flat", flat), ("ground_truth", gt)):
        rotations = torch.as_tensor(rot, dtype=body.dtype)
        with torch.no_grad():
            t0 = time.perf_counter()
            pose = poser.pose(rotations, transl)
            timing[name] = back.n_frames / (time.perf_counter() - t0)
        local = pose.samples.double().numpy() - back.object_transl[:, None, None, :]
        local = np.einsum("tji,thvj->thvi", back.object_rotation, local)  # R^T (p - t)
        distances[name] = box_signed_distance(local, BOX_HALF)  # (T, 2, 99)
    grasp = back.phase >= 2
    summary = {
        "sequence": str(path),
        "frames": back.n_frames,
        "fps": back.fps,
        "body_model_seconds": round(seconds_model, 3),
        "fast_path_frames_per_s": {k: round(v, 1) for k, v in timing.items()},
        "right_hand_min_distance_mm_during_grasp": {
            k: round(float(d[grasp, 1].min(axis=-1).mean() * 1000), 2) for k, d in distances.items()
        },
        "right_hand_penetration_mm_max": {
            k: round(float(max(0.0, -d[:, 1].min()) * 1000), 2) for k, d in distances.items()
        },
        "proximity_feature_mean_right_grasp": {
            k: round(float(np.exp(-50 * np.maximum(d[grasp, 1], 0)).mean()), 4) for k, d in distances.items()
        },
    }
    _figure(out / "demo.png", body, back, gt, distances)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def _figure(path: Path, body, seq: Sequence, gt: np.ndarray, distances: dict[str, np.ndarray]) -> None:
    matplotlib.use("Agg")
    frame = int(np.flatnonzero(seq.phase >= 3)[0]) if (seq.phase >= 3).any() else seq.n_frames - 1
    with torch.no_grad():
        rot = torch.as_tensor(gt[frame : frame + 1], dtype=body.dtype)
        mesh = body.forward(torch.as_tensor(seq.shape, dtype=body.dtype), rot, torch.zeros(1, 3, dtype=body.dtype))
        pose = body.hand_poser().pose(rot, torch.zeros(1, 3, dtype=body.dtype))
    v = mesh.vertices[0].double().numpy()
    fig = plt.figure(figsize=(13, 5.5))
    ax = fig.add_subplot(1, 3, 1, projection="3d")
    ax.plot_trisurf(v[:, 0], v[:, 1], v[:, 2], triangles=body.faces[::2], color="0.8", linewidth=0, alpha=0.5)
    _draw_box(ax, seq.object_rotation[frame], seq.object_transl[frame])
    ax.set_title(f"frame {frame}: body (Anny), object box")
    _equal(ax, v)
    ax = fig.add_subplot(1, 3, 2, projection="3d")
    s = pose.samples[0, 1].double().numpy()
    d = distances["ground_truth"][frame, 1]
    hand = body.hands[1]
    hv = v[hand.surface_vertices]
    ax.plot_trisurf(
        hv[:, 0],
        hv[:, 1],
        hv[:, 2],
        triangles=hand.surface_faces[hand.surface_faces.max(1) < len(hv)],
        color="pink",
        linewidth=0,
        alpha=0.35,
    )
    sc = ax.scatter(s[:, 0], s[:, 1], s[:, 2], c=np.exp(-50 * np.maximum(d, 0)), cmap="viridis", vmin=0, vmax=1, s=14)
    _draw_box(ax, seq.object_rotation[frame], seq.object_transl[frame])
    fig.colorbar(sc, ax=ax, shrink=0.6, label="proximity exp(-50 d)")
    ax.set_title("right hand: 99 sampled vertices")
    _equal(ax, np.concatenate([hv, s]))
    ax = fig.add_subplot(1, 3, 3)
    t = np.arange(seq.n_frames) / seq.fps
    for name, style in (("input_flat", "--"), ("ground_truth", "-")):
        ax.plot(t, 1000 * distances[name][:, 1].min(-1), style, label=f"right, {name}")
    for k, label in enumerate(PHASES):
        on = seq.phase == k
        if on.any():
            ax.axvspan(t[on][0], t[on][-1] + 1 / seq.fps, alpha=0.08, color=f"C{k}")
            ax.text(t[on].mean(), ax.get_ylim()[1] * 0.95 if k else 5, label, ha="center", fontsize=8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("closest sampled vertex to the box (mm)")
    ax.legend()
    ax.set_title("proximity over time")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _draw_box(ax, rotation: np.ndarray, centre: np.ndarray) -> None:
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    corners = (signs * BOX_HALF) @ rotation.T + centre
    for i in range(8):
        for j in range(i + 1, 8):
            if np.sum(signs[i] != signs[j]) == 1:
                ax.plot(*zip(corners[i], corners[j], strict=True), color="tab:blue", lw=1.2)


def _equal(ax, points: np.ndarray) -> None:
    centre = 0.5 * (points.max(0) + points.min(0))
    radius = 0.5 * (points.max(0) - points.min(0)).max()
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre, strict=True):
        setter(c - radius, c + radius)
