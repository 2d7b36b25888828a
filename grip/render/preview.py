"""Previews of a sequence: side-by-side MP4 (input hands vs upgraded hands) and a contact sheet PNG.

``render_preview`` is the entry point, ``render_video`` the single-view MP4; this module checks the
inputs and puts the pieces together. Per frame the body is skinned on the CPU in batches ahead of
rendering (``grip.body.skinning``: the body without its hands, those are the hand surfaces of the
fast path, ``HandPoser.surfaces``, coloured input blue and upgraded pink), the meshes' GPU buffers
are updated in place (``grip.render.posing``), each half of the frame is drawn into a reused
framebuffer and read straight into the frame, labels are pasted from small cached bitmaps
(``grip.render.labels``), and the frame is piped to ffmpeg (libx264, yuv420p) without further
copies (``grip.render.video``).

Layout of a video frame (``size`` = whole frame, rounded down to even): left half input hands,
right half upgraded hands, each a close-up that follows the active hand(s) and the object
(``grip.render.cameras``), with a static wide view of the whole body inset in its top right
corner; the frame number and the phase label bottom right; frames flagged in ``failed`` framed in
red and tagged "FAILED". The contact sheet (``grip.render.sheet``) has one column per keyframe
(first frame of approach, grasp, manipulation, release; else evenly spaced) and three rows: wide
view, input close-up, upgraded close-up (4x MSAA).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
import torch
import trimesh

from grip.body import load_body_model
from grip.data.sequence import Sequence, SequenceFormatError, read_sequence
from grip.geometry.rotations import axis_angle_to_matrix
from grip.render.cameras import CameraPlan, plan_cameras
from grip.render.labels import paste_label, phase_name, red_border
from grip.render.posing import SequencePoser, SequenceScene
from grip.render.scene import COLORS, Renderer, RenderError
from grip.render.sheet import write_contact_sheet
from grip.render.video import VideoWriter, even_size, progress_bar, write_preview_video

log = logging.getLogger(__name__)


# -- inputs ---------------------------------------------------------------------------------


def load_object_mesh(mesh, name: str = "object mesh"):
    """A trimesh.Trimesh from a Trimesh or a file path; ``RenderError`` naming the file if missing or empty."""
    if isinstance(mesh, str | Path):
        path = Path(mesh)
        if not path.is_file():
            raise RenderError(f"{name} file {path} does not exist")
        try:
            loaded = trimesh.load(path, force="mesh", process=False)
        except Exception as exc:
            raise RenderError(f"{name} file {path} could not be read: {exc}") from exc
        name = f"{name} file {path}"
        mesh = loaded
    if not isinstance(mesh, trimesh.Trimesh):
        raise RenderError(f"{name}: expected a trimesh.Trimesh or a path, got {type(mesh).__name__}")
    if len(mesh.faces) == 0 or len(mesh.vertices) == 0:
        raise RenderError(f"{name} is empty ({len(mesh.vertices)} vertices, {len(mesh.faces)} faces)")
    if not np.isfinite(mesh.vertices).all():
        raise RenderError(f"{name} has non-finite vertices")
    return mesh


def object_mesh_path(seq: Sequence, sequence_file: str | Path) -> Path:
    """The object mesh file of ``seq`` (its ``object_mesh`` is relative to the sequence file's folder)."""
    path = Path(seq.object_mesh)
    return path if path.is_absolute() else Path(sequence_file).parent / path


def _check_rotations(seq: Sequence, rotations, field: str, n_joints: int) -> np.ndarray:
    """(T, J, 3, 3) float32 or ``RenderError`` naming ``field``."""
    if rotations is None:
        raise RenderError(f"sequence {seq.sequence_id!r}: {field} is missing")
    r = np.asarray(rotations.detach().cpu() if isinstance(rotations, torch.Tensor) else rotations, dtype=np.float32)
    if r.ndim != 4 or r.shape[1:] != (n_joints, 3, 3):
        raise RenderError(f"sequence {seq.sequence_id!r}: {field} has shape {r.shape}, expected (T, {n_joints}, 3, 3)")
    if r.shape[0] != seq.n_frames:
        raise RenderError(
            f"sequence {seq.sequence_id!r}: {field} has {r.shape[0]} frames, the sequence has {seq.n_frames}"
        )
    if not np.isfinite(r).all():
        raise RenderError(f"sequence {seq.sequence_id!r}: {field} has non-finite values")
    return r


def check_sequence(seq: Sequence) -> None:
    """``RenderError`` for a sequence that cannot be rendered (zero frames, per-frame fields that disagree)."""
    n = seq.n_frames
    if n == 0:
        raise RenderError(f"sequence {seq.sequence_id!r}: field 'root_transl' has zero frames; nothing to render")
    for field in ("object_rotation", "object_transl", "phase"):
        value = getattr(seq, field)
        if value is not None and len(value) != n:
            raise RenderError(f"sequence {seq.sequence_id!r}: field {field!r} has {len(value)} frames, expected {n}")


def _check_failed(seq: Sequence, failed) -> np.ndarray:
    if failed is None:
        return np.zeros(seq.n_frames, dtype=bool)
    mask = np.asarray(failed, dtype=bool).reshape(-1)
    if mask.shape != (seq.n_frames,):
        raise RenderError(
            f"sequence {seq.sequence_id!r}: failed has shape {np.shape(failed)}, expected ({seq.n_frames},)"
        )
    return mask


# -- entry points ---------------------------------------------------------------------------


def prepare(
    body,
    seq: Sequence,
    mesh,
    rotations: dict[str, object],
    renderer: Renderer | None = None,
    fields: dict[str, str] | None = None,
    hand_colors: dict | None = None,
) -> tuple[SequenceScene, CameraPlan]:
    """Validate and build (SequenceScene, CameraPlan) for ``rotations`` {side: (T, J, 3, 3)};
    ``fields`` names each side's argument in error messages; ``hand_colors`` as in ``SequenceScene``."""
    check_sequence(seq)
    fields = fields or {side: f"{side}_rotations" for side in rotations}
    rot = {side: _check_rotations(seq, r, fields[side], body.n_joints) for side, r in rotations.items()}
    name = "object mesh" if isinstance(mesh, str | Path) else f"object mesh {seq.object_mesh!r}"
    mesh = load_object_mesh(mesh, name)
    poser = SequencePoser(body, seq, mesh, rot)
    scene = SequenceScene(renderer or Renderer(), poser, hand_colors)
    return scene, plan_cameras(poser)


def render_preview(
    body,
    seq: Sequence,
    mesh,
    input_rotations,
    output_rotations,
    out_mp4: str | Path | None,
    out_png: str | Path | None,
    failed=None,
    size: tuple[int, int] = (640, 480),
    inset: bool = True,
    progress: bool | None = None,
    output_hand_colors: list[np.ndarray] | None = None,
    output_label: str = "upgraded hands",
    sheet_frames: list[int] | None = None,
) -> dict:
    """Side-by-side MP4 (input vs upgraded hands) and contact sheet PNG of one sequence.

    Args:
        body: the sequence's BodyModel; seq: the sequence; mesh: the object (trimesh.Trimesh
            or a mesh file path).
        input_rotations, output_rotations: (T, J, 3, 3) the input and upgraded joint rotations.
        out_mp4, out_png: where to write (None: skip that output).
        failed: optional (T,) bool, frames to frame in red (e.g. physics or penetration failures).
        size: (W, H) of a video frame (rounded down to even); contact-sheet cells are half of it.
        inset: draw the wide view in a corner of each half; progress: tqdm bar (None: long renders).
        output_hand_colors: optional [left (T, Vh + 1, 3), right] per-vertex colours of the upgraded
            hands (e.g. ``distance_colors``: penetration red, contact green); default all pink.
        output_label: what the right-hand side shows (e.g. "ground-truth hands").
        sheet_frames: the contact sheet's columns (default: ``grip.render.sheet.keyframes``).
    Returns: frame counts, keyframes, sizes and timings (s).
    """
    start = time.perf_counter()
    check_sequence(seq)
    mask = _check_failed(seq, failed)
    renderer = Renderer()
    try:
        rotations = {"input": input_rotations, "output": output_rotations}
        colors = None if output_hand_colors is None else {"output": output_hand_colors}
        scene, plan = prepare(body, seq, mesh, rotations, renderer, hand_colors=colors)
        scene.labels["output"] = output_label
        result: dict = {
            "frames": seq.n_frames,
            "failed_frames": int(mask.sum()),
            "active_hands": list(plan.active),
            "setup_s": round(time.perf_counter() - start, 3),
        }
        if out_mp4 is not None:
            t0 = time.perf_counter()
            video = write_preview_video(scene, plan, out_mp4, size, mask, inset, progress)
            result |= {"mp4": str(out_mp4), "mp4_size": video.pop("size"), "mp4_s": round(time.perf_counter() - t0, 3)}
            result |= {f"mp4_{k}": v for k, v in video.items() if k != "frames"}
        if out_png is not None:
            t0 = time.perf_counter()
            result |= {"png": str(out_png), **write_contact_sheet(scene, plan, out_png, size, mask, sheet_frames)}
            result["png_s"] = round(time.perf_counter() - t0, 3)
    finally:
        renderer.release()
    result["total_s"] = round(time.perf_counter() - start, 3)
    log.info("preview of %s: %s", seq.sequence_id, result)
    return result


def render_file(
    sequence_file: str | Path,
    out_png: str | Path | None,
    out_mp4: str | Path | None = None,
    upgraded_file: str | Path | None = None,
    mesh: str | Path | None = None,
    size: tuple[int, int] = (640, 480),
    model_dir: str | Path | None = None,
    body=None,
    sheet_frames: list[int] | None = None,
) -> dict:
    """``render_preview`` of a sequence file: its input hands against those of ``upgraded_file`` (default: the
    file's own ground-truth fingers). ``mesh`` defaults to the file's ``object/mesh``; ``body`` to the file's
    body model (``model_dir``: SMPL-X files); ``sheet_frames`` the sheet's columns (default: its keyframes).
    ``SequenceFormatError`` when neither hands are there."""
    seq = read_sequence(sequence_file)
    body = body or load_body_model(seq.body_model, model_dir=model_dir, gender=seq.gender)
    rotations = seq.joint_rotations(body.dtype)
    if upgraded_file:
        output, label = read_sequence(upgraded_file).joint_rotations(body.dtype), "upgraded hands"
    elif seq.hands_gt is not None:
        gt = axis_angle_to_matrix(torch.as_tensor(seq.hands_gt, dtype=body.dtype))
        output, label = body.set_fingers(rotations, gt), "ground-truth hands"
    else:
        raise SequenceFormatError(sequence_file, "hands_gt/finger_rotvec", "absent: pass an upgraded file")
    mesh = mesh or object_mesh_path(seq, sequence_file)
    return render_preview(
        body, seq, mesh, rotations, output, out_mp4, out_png, size=size, output_label=label, sheet_frames=sheet_frames
    )


def render_video(
    body,
    seq: Sequence,
    mesh,
    rotations,
    out_mp4: str | Path,
    size: tuple[int, int] = (640, 480),
    view: str = "wide",
    hand_color: tuple[float, float, float] = COLORS["output_hand"],
    failed=None,
    progress: bool | None = None,
) -> dict:
    """Single-view MP4 of one set of rotations (T, J, 3, 3): ``view`` "wide" (static) or "close" (follows)."""
    if view not in ("wide", "close"):
        raise RenderError(f"view must be 'wide' or 'close', got {view!r}")
    start = time.perf_counter()
    check_sequence(seq)
    mask = _check_failed(seq, failed)
    renderer = Renderer()
    try:
        scene, plan = prepare(body, seq, mesh, {"output": rotations}, renderer, {"output": "rotations"})
        for hand_mesh in scene.hand_meshes["output"]:
            hand_mesh.set_color(hand_color)
        width, height = even_size(size)
        frame = np.empty((height, width, 3), dtype=np.uint8)
        wide = plan.wide(width, height)
        font = max(11, height // 32)
        writer = VideoWriter(out_mp4, (width, height), seq.fps)
        with writer, progress_bar(seq.n_frames, f"video {seq.sequence_id}", progress) as bar:
            for posed in scene.poser.chunks():
                for k in range(len(posed.object_vertices)):
                    t = posed.start + k
                    scene.update(posed, k)
                    scene.show("output")
                    renderer.render(wide if view == "wide" else plan.close(t, width, height), out=frame)
                    text = f"frame {t}" + (f"  {phase_name(seq, t)}" if seq.phase is not None else "")
                    paste_label(frame, text, width - 6, height - 6, font, anchor="rb")
                    if mask[t]:
                        red_border(frame, max(4, height // 80))
                    writer.write(frame)
                    bar.update()
    finally:
        renderer.release()
    return {
        "frames": seq.n_frames,
        "mp4": str(out_mp4),
        "size": [width, height],
        "total_s": round(time.perf_counter() - start, 3),
    }
