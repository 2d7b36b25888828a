"""Rendering: frames per second of the body + two hands + object scene, and MP4 wall times.

Scene: the Anny body (float32) posed per frame from the demo sequence (the body without
its hands, skinned on the CPU in batches), both closed hand surfaces of the fast path
(``HandPoser.surfaces``), the demo's 6 x 6 x 12 cm box; 640 x 480, no multisampling
(on llvmpipe 4x MSAA costs about 3x the draw time; the contact sheets use it), moderngl
on EGL (Mesa llvmpipe on this machine: the GPU is the CPU).

Rates (best of ``repeats`` runs over the same frames; every draw is timed until rasterised:
llvmpipe only rasterises when pixels are read, ``ctx.finish()`` is not enough):
* ``upload_frames_per_s``: per frame upload of every mesh (vertex normals recomputed on the
  CPU), posed vertices precomputed;
* ``upload_draw_frames_per_s``: upload + draw, no readback (``Renderer.sync`` waits for the
  rasteriser by reading one pixel): posing and readback excluded;
* ``draw_readback_frames_per_s``: draw + readback to a (480, 640, 3) uint8 array, geometry
  already on the GPU;
* ``render_readback_frames_per_s`` (= ``frames_per_s``): upload + draw + readback, posing
  excluded;
* ``end_to_end_frames_per_s``: posing from rotations (batched LBS + hand surfaces + object)
  included: what a video costs before encoding.
Wall times: ``mp4_300_frames_s`` a 300-frame single-view MP4 (``render_video``: setup, posing,
render, libx264 encode), ``preview_mp4_300_frames_s`` the side-by-side preview MP4 of the same
300 frames (two close-ups and two wide insets per frame), ``contact_sheet_s`` its PNG.
``workflow_preview_s``: what the workflow's ``render_preview`` costs per sequence (MP4 and contact sheet of the
300 frames, best of the runs) at the default size of ``config/config.yaml`` and at 480 x 360 (the default
before 2026-12-23), in the same run.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
import yaml

from bench.timing import best_rate
from grip.body.anny_backend import AnnyBody
from grip.demo import BOX_HALF, make_demo_sequence
from grip.render.cameras import plan_cameras
from grip.render.posing import CHUNK, SequencePoser, SequenceScene
from grip.render.preview import render_preview, render_video
from grip.render.scene import Renderer, gl_context

ROOT = Path(__file__).resolve().parents[1]

SIZE = (640, 480)
TARGET_FPS = 50.0
TARGET_MP4_S = 10.0


def _frame_rates(body, seq, mesh, rotations: np.ndarray, n_frames: int, repeats: int) -> dict:
    """The four per-frame rates on the first ``n_frames`` frames."""
    renderer = Renderer(samples=0)
    poser = SequencePoser(body, seq, mesh, {"output": rotations})
    scene = SequenceScene(renderer, poser)
    camera = plan_cameras(poser).wide(*SIZE)
    out = np.empty((SIZE[1], SIZE[0], 3), dtype=np.uint8)
    posed = [p for p, _ in zip(poser.chunks(), range((n_frames + CHUNK - 1) // CHUNK), strict=False)]
    frames = [(p, k) for p in posed for k in range(len(p.object_vertices))][:n_frames]

    def upload() -> None:
        for p, k in frames:
            scene.update(p, k)
            scene.show("output")

    def upload_render() -> None:
        for p, k in frames:
            scene.update(p, k)
            scene.show("output")
            renderer.render(camera, out=out)

    def upload_draw() -> None:
        for p, k in frames:
            scene.update(p, k)
            scene.show("output")
            renderer.draw(camera)
            renderer.sync(*SIZE)

    def render_only() -> None:  # the readback waits for the rasteriser: an honest draw time
        for _ in frames:
            renderer.render(camera, out=out)

    def end_to_end() -> None:
        count = 0
        for p in poser.chunks():
            for k in range(len(p.object_vertices)):
                scene.update(p, k)
                scene.show("output")
                renderer.render(camera, out=out)
                count += 1
                if count == n_frames:
                    return

    rates = {
        "upload_frames_per_s": best_rate(upload, len(frames), repeats),
        "upload_draw_frames_per_s": best_rate(upload_draw, len(frames), repeats),
        "draw_readback_frames_per_s": best_rate(render_only, len(frames), repeats),
        "render_readback_frames_per_s": best_rate(upload_render, len(frames), repeats),
        "end_to_end_frames_per_s": best_rate(end_to_end, n_frames, repeats),
    }
    msaa = Renderer(samples=4)
    scene_msaa = SequenceScene(msaa, poser)
    scene_msaa.update(*frames[0])
    scene_msaa.show("output")
    rates["render_readback_msaa4_frames_per_s"] = best_rate(
        lambda: [msaa.render(camera, out=out) for _ in range(20)], 20, max(1, repeats - 1)
    )
    msaa.release()
    renderer.release()
    return {k: round(v, 1) for k, v in rates.items()}


def _workflow_previews(body, seq, mesh, flat, gt, failed, tmp: Path, repeats: int) -> dict[str, float]:
    """{"WxH": best seconds of an MP4 + contact sheet} at 480 x 360 and at the workflow's default size."""
    preview = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())["preview"]
    sizes = [(480, 360), (int(preview["width"]), int(preview["height"]))]
    walls: dict[str, list[float]] = {f"{w}x{h}": [] for w, h in sizes}
    for _ in range(repeats):
        for w, h in sizes:  # alternating, so both sizes see the same machine
            t0 = time.perf_counter()
            render_preview(body, seq, mesh, flat, gt, tmp / "w.mp4", tmp / "w.png", failed, (w, h))
            walls[f"{w}x{h}"].append(time.perf_counter() - t0)
    return {k: round(min(v), 3) for k, v in walls.items()}


def run(quick: bool = False) -> dict:
    import trimesh

    torch.set_grad_enabled(False)
    start = time.perf_counter()
    body = AnnyBody(dtype=torch.float32)
    construct = time.perf_counter() - start
    seq, flat, gt = make_demo_sequence(body, n_frames=300)
    mesh = trimesh.creation.box(extents=2 * BOX_HALF)
    start = time.perf_counter()
    ctx = gl_context()
    context_s = time.perf_counter() - start
    n_frames, repeats = (120, 2) if quick else (300, 3)
    rates = _frame_rates(body, seq, mesh, gt, n_frames, repeats)
    failed = np.zeros(seq.n_frames, dtype=bool)
    failed[150:160] = True
    walls: dict[str, list[float]] = {"mp4": [], "preview": [], "sheet": []}
    with tempfile.TemporaryDirectory(prefix="grip_bench_render_") as tmp:
        for _ in range(1 if quick else 2):
            t0 = time.perf_counter()
            video = render_video(body, seq, mesh, gt, Path(tmp) / "single.mp4", SIZE, view="wide")
            walls["mp4"].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            preview = render_preview(body, seq, mesh, flat, gt, Path(tmp) / "preview.mp4", None, failed, SIZE)
            walls["preview"].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            sheet = render_preview(body, seq, mesh, flat, gt, None, Path(tmp) / "sheet.png", failed, SIZE)
            walls["sheet"].append(time.perf_counter() - t0)
        mp4_bytes = (Path(tmp) / "single.mp4").stat().st_size
        previews = _workflow_previews(body, seq, mesh, flat, gt, failed, Path(tmp), 1 if quick else 2)
    best = {k: round(min(v), 3) for k, v in walls.items()}
    return {
        "benchmark": "render",
        "quick": quick,
        "renderer": ctx.info["GL_RENDERER"],
        "cpu_count": os.cpu_count(),
        "size": list(SIZE),
        "frames_measured": n_frames,
        "frames_per_s": rates["render_readback_frames_per_s"],
        "frames_per_s_meaning": "upload + draw + readback per frame, posing excluded; end_to_end includes it",
        **rates,
        "target_frames_per_s": TARGET_FPS,
        "mp4_300_frames_s": best["mp4"],
        "mp4_frames": video["frames"],
        "mp4_bytes": mp4_bytes,
        "preview_mp4_300_frames_s": best["preview"],
        "preview_mp4_breakdown_s": {k: preview[f"mp4_{k}_s"] for k in ("pose", "draw", "encode")},
        "contact_sheet_s": best["sheet"],
        "workflow_preview_s": previews,
        "contact_sheet_keyframes": sheet["keyframes"],
        "target_mp4_300_frames_s": TARGET_MP4_S,
        "gl_context_s": round(context_s, 3),
        "anny_construction_s": round(construct, 3),
    }
