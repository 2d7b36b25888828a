"""Previews of a sequence: side-by-side MP4 (input hands vs upgraded hands) and a contact sheet PNG.

``render_preview`` is the entry point. Per frame the body is skinned on the CPU in
batches ahead of rendering (the body without its hands: those are the hand
surfaces of the fast path, ``HandPoser.surfaces``, coloured input blue and
upgraded pink), the meshes' GPU buffers are updated in place, each half of the
frame is drawn into a reused framebuffer and read straight into the frame, labels
are pasted from small cached bitmaps, and the frame is piped to ffmpeg (libx264,
yuv420p) without further copies.

Layout of a video frame (``size`` = whole frame, rounded down to even): left half
input hands, right half upgraded hands, each a close-up that follows the active
hand(s) and the object, with a static wide view of the whole body inset in its top
right corner; the frame number and the phase label bottom right; frames flagged in
``failed`` framed in red and tagged "FAILED". The contact sheet has one column per
keyframe (first frame of approach, grasp, manipulation, release; else evenly
spaced) and three rows: wide view, input close-up, upgraded close-up (4x MSAA).
"""

from __future__ import annotations

import logging
import os
import time
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import torch

from grip.data.sequence import PHASES, Sequence
from grip.render.scene import (
    CLOSE_ELEVATION,
    COLORS,
    WIDE_ELEVATION,
    Camera,
    Renderer,
    RenderError,
    fit_camera,
    smooth_boxes,
    view_direction,
)

log = logging.getLogger(__name__)

KEY_PHASES = ("approach", "grasp", "manipulation", "release")
CHUNK = 64  # frames posed per batch
FAIL_RED = (220, 20, 20)
SIDES = ("input", "output")
SIDE_LABELS = {"input": "input hands", "output": "upgraded hands"}
HAND_COLORS = {"input": COLORS["input_hand"], "output": COLORS["output_hand"]}


# -- inputs ---------------------------------------------------------------------------------


def load_object_mesh(mesh, name: str = "object mesh"):
    """A trimesh.Trimesh from a Trimesh or a file path; ``RenderError`` naming the file if missing or empty."""
    import trimesh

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


def even_size(size: tuple[int, int]) -> tuple[int, int]:
    """(W, H) rounded down to even numbers (libx264 with yuv420p needs them), at least 16 x 16."""
    w, h = (max(16, int(s) - int(s) % 2) for s in size)
    return w, h


def keyframes(phase: np.ndarray | None, n_frames: int, count: int = 4) -> list[int]:
    """First frame of each of approach, grasp, manipulation, release present in ``phase`` (T,);
    without any of them, ``count`` evenly spaced frames."""
    if phase is not None:
        phase = np.asarray(phase)
        present = [phase == PHASES.index(p) for p in KEY_PHASES]
        found = [int(np.flatnonzero(on)[0]) for on in present if on.any()]
        if found:
            return found
    count = max(1, min(count, n_frames))
    return sorted({round(float(x)) for x in np.linspace(0, n_frames - 1, count)})


def body_faces_without_hands(body) -> np.ndarray:
    """(F', 3) the body's faces less the ones its two hand surfaces draw."""
    hand_faces = []
    for hand in body.hands:
        own = hand.surface_faces[(hand.surface_faces < len(hand.surface_vertices)).all(1)]
        hand_faces.append(np.sort(hand.surface_vertices[own], axis=1))
    hand_faces = np.concatenate(hand_faces)
    faces = np.asarray(body.faces, dtype=np.int64)
    n = int(faces.max()) + 1
    key = lambda f: (f[:, 0] * n + f[:, 1]) * n + f[:, 2]  # noqa: E731
    return faces[~np.isin(key(np.sort(faces, axis=1)), key(hand_faces))]


# -- posing ---------------------------------------------------------------------------------

POSE_THREADS = 1  # torch threads while posing: small batched ops; more threads mostly wait on a busy CPU


@contextmanager
def torch_threads(n: int):
    """Run the block with ``n`` torch intra-op threads (restored afterwards)."""
    before = torch.get_num_threads()
    if n == before:
        yield
        return
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


@dataclass
class Posed:
    """Frames ``start .. start + B`` ready to draw.

    Attributes:
        body: side -> (B, V, 3) full-body vertices (both sides share one array when the
            rotations differ only in the fingers).
        hands: side -> [(B, Vh + 1, 3) left, right] closed hand surfaces.
        object_vertices, object_normals: (B, Vo, 3).
    """

    start: int
    body: dict[str, np.ndarray]
    hands: dict[str, list[np.ndarray]]
    object_vertices: np.ndarray
    object_normals: np.ndarray


class BodySkinner:
    """Whole-body LBS on the CPU, batched: the model's rig and skinning weights (``BodyModel.rig``,
    ``skinned_points``, the same ingredients as the hand fast path) with one sparse (V, J) product
    per batch. Matches ``body.forward`` to float32 rounding and is several times faster on a CPU."""

    def __init__(self, body, shape: torch.Tensor, n_vertices: int) -> None:
        import scipy.sparse

        self.body = body
        self.rig = body.rig(shape)
        points = body.skinned_points(shape, np.arange(n_vertices))
        weights = points.dense_weights(self.rig.n_joints).double().numpy()
        self.weights = scipy.sparse.csr_matrix(weights.astype(np.float32))
        self.weights.eliminate_zeros()
        self.rest = points.rest.float().numpy()  # (V, 3)
        self.posedirs = None if points.posedirs is None else points.posedirs.float()  # (V, 3, P)
        self.n_vertices = n_vertices

    def __call__(self, rotations: torch.Tensor, translation: torch.Tensor) -> np.ndarray:
        """(B, J, 3, 3), (B, 3) -> (B, V, 3) float32 posed vertices."""
        with torch.no_grad(), torch_threads(POSE_THREADS):
            frames = self.rig.forward(rotations.double(), translation.double())
            transforms = self.rig.skinning_transforms(frames).float().numpy()  # (B, J, 3, 4)
            feature = self.body.pose_feature(rotations) if self.posedirs is not None else None
        batch, n_joints = transforms.shape[:2]
        flat = np.ascontiguousarray(transforms.transpose(1, 0, 2, 3).reshape(n_joints, batch * 12))
        blended = (self.weights @ flat).reshape(self.n_vertices, batch, 3, 4)
        rest = self.rest[:, None, :]  # (V, 1, 3)
        if feature is not None:
            offsets = (self.posedirs @ feature.float().T).permute(0, 2, 1).numpy()  # (V, B, 3)
            rest = rest + offsets
        out = blended[..., 3] + blended[..., 0] * rest[..., 0:1] + blended[..., 1] * rest[..., 1:2]
        out += blended[..., 2] * rest[..., 2:3]
        return np.ascontiguousarray(out.transpose(1, 0, 2))


class SequencePoser:
    """Batched posing of one sequence (body, both sides' hands, object) on the CPU."""

    def __init__(self, body, seq: Sequence, mesh, rotations: dict[str, np.ndarray]) -> None:
        import trimesh

        self.body = body
        self.seq = seq
        self.shape = torch.as_tensor(np.asarray(seq.shape), dtype=body.dtype)
        self.poser = body.hand_poser(self.shape)
        self.rotations = rotations
        self.translation = np.asarray(seq.root_transl, dtype=np.float32)
        fingers = body.finger_joint_index().reshape(-1).numpy()
        others = np.setdiff1d(np.arange(body.n_joints), fingers)
        self.shared_body = len(rotations) > 1 and np.array_equal(
            rotations["input"][:, others], rotations["output"][:, others]
        )
        try:
            shaded = trimesh.graph.smooth_shade(mesh, angle=np.radians(30))
        except Exception:  # odd meshes: plain vertex normals
            shaded = mesh
        self.object_faces = np.asarray(shaded.faces)
        self.object_rest = np.asarray(shaded.vertices, dtype=np.float64)
        self.object_rest_normals = np.asarray(shaded.vertex_normals, dtype=np.float64)
        self.object_corners = np.asarray(mesh.bounding_box.vertices, dtype=np.float64)
        n_vertices = getattr(body, "n_vertices", None)
        if n_vertices is None:
            with torch.no_grad():
                side = next(iter(rotations))
                n_vertices = int(body.forward(self.shape, *self._torch(side, slice(0, 1))).vertices.shape[1])
        self.n_body_vertices = int(n_vertices)
        self.skinner = BodySkinner(body, self.shape, self.n_body_vertices)

    def _torch(self, side: str, index) -> tuple[torch.Tensor, torch.Tensor]:
        rot = torch.as_tensor(self.rotations[side][index], dtype=self.body.dtype)
        return rot, torch.as_tensor(self.translation[index], dtype=self.body.dtype)

    def hands(self, side: str, index) -> list[np.ndarray]:
        """[(B, Vh + 1, 3) left, right] hand surfaces of frames ``index`` (a slice or an index array)."""
        with torch.no_grad(), torch_threads(POSE_THREADS):
            return [s.float().numpy() for s in self.poser.surfaces(*self._torch(side, index))]

    def body_vertices(self, side: str, index) -> np.ndarray:
        """(B, V, 3) float32 full body of frames ``index``."""
        return self.skinner(*self._torch(side, index))

    def object_pose(self, index) -> tuple[np.ndarray, np.ndarray]:
        """(B, Vo, 3) vertices and normals of the object in frames ``index``."""
        rot = np.asarray(self.seq.object_rotation[index], dtype=np.float64)
        transl = np.asarray(self.seq.object_transl[index], dtype=np.float64)
        verts = np.einsum("bij,vj->bvi", rot, self.object_rest) + transl[:, None]
        normals = np.einsum("bij,vj->bvi", rot, self.object_rest_normals)
        return verts.astype(np.float32), normals.astype(np.float32)

    def object_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(T, 3) lo and hi of the object's oriented bounding-box corners in the world."""
        corners = np.einsum("tij,cj->tci", self.seq.object_rotation, self.object_corners)
        corners = corners + np.asarray(self.seq.object_transl)[:, None]
        return corners.min(1), corners.max(1)

    def chunks(self, frames: list[int] | None = None, chunk: int = CHUNK):
        """Yield ``Posed`` batches over all frames in order (or over the listed frames, one by one)."""
        spans = [(s, min(s + chunk, self.seq.n_frames)) for s in range(0, self.seq.n_frames, chunk)]
        if frames is not None:
            spans = [(f, f + 1) for f in frames]
        for start, stop in spans:
            index = slice(start, stop)
            bodies, hands = {}, {}
            for side in self.rotations:
                if side == "output" and self.shared_body:
                    bodies[side] = bodies["input"]
                else:
                    bodies[side] = self.body_vertices(side, index)
                hands[side] = self.hands(side, index)
            verts, normals = self.object_pose(index)
            yield Posed(start, bodies, hands, verts, normals)


# -- cameras --------------------------------------------------------------------------------


@dataclass
class CameraPlan:
    """Where the two views look: a static wide box and smoothed per-frame close-up boxes.

    Attributes:
        wide_lo, wide_hi: (3,) body and object over the whole sequence.
        close_lo, close_hi: (T, 3) active hands and object per frame, smoothed.
        wide_direction, close_direction: (3,) unit vectors from the subject to the camera.
        active: indices (into HANDS) of the hands the close-up follows.
    """

    wide_lo: np.ndarray
    wide_hi: np.ndarray
    close_lo: np.ndarray
    close_hi: np.ndarray
    wide_direction: np.ndarray
    close_direction: np.ndarray
    active: tuple[int, ...]

    def wide(self, width: int, height: int) -> Camera:
        """The static camera on the whole sequence, for an image of that size."""
        return fit_camera(self.wide_lo, self.wide_hi, self.wide_direction, width, height, margin=1.08)

    def close(self, frame: int, width: int, height: int) -> Camera:
        """The close-up camera of ``frame``, for an image of that size."""
        return fit_camera(self.close_lo[frame], self.close_hi[frame], self.close_direction, width, height, margin=1.2)


def active_hands(seq: Sequence, hand_lo: np.ndarray, hand_hi: np.ndarray, obj_lo, obj_hi) -> tuple[int, ...]:
    """Hands to follow: those in contact (``seq.contact``) at some frame, else those whose box comes
    within 10 cm of the object's, else the nearest. hand_lo/hi (T, 2, 3), obj_lo/hi (T, 3)."""
    if seq.contact is not None and np.asarray(seq.contact).any():
        return tuple(int(h) for h in np.flatnonzero(np.asarray(seq.contact).any(0)))
    gap = np.maximum(np.maximum(hand_lo - obj_hi[:, None], obj_lo[:, None] - hand_hi), 0.0)
    closest = np.linalg.norm(gap, axis=-1).min(0)  # (2,)
    near = np.flatnonzero(closest < 0.1)
    return tuple(int(h) for h in near) if len(near) else (int(np.argmin(closest)),)


def plan_cameras(poser: SequencePoser, smooth_s: float = 0.25, wide_samples: int = 32) -> CameraPlan:
    """Boxes and directions of the wide and close-up views (hand surfaces of every frame, the body at
    up to ``wide_samples`` evenly spaced frames)."""
    seq = poser.seq
    n = seq.n_frames
    lo = np.full((n, 2, 3), np.inf)
    hi = np.full((n, 2, 3), -np.inf)
    for start in range(0, n, 4 * CHUNK):
        stop = min(start + 4 * CHUNK, n)
        for side in poser.rotations:
            for h, surf in enumerate(poser.hands(side, slice(start, stop))):
                lo[start:stop, h] = np.minimum(lo[start:stop, h], surf.min(1))
                hi[start:stop, h] = np.maximum(hi[start:stop, h], surf.max(1))
    obj_lo, obj_hi = poser.object_box()
    active = active_hands(seq, lo, hi, obj_lo, obj_hi)
    close_lo = np.minimum(lo[:, list(active)].min(1), obj_lo)
    close_hi = np.maximum(hi[:, list(active)].max(1), obj_hi)
    close_lo, close_hi = smooth_boxes(close_lo, close_hi, smooth_s * seq.fps)
    sample = np.unique(np.linspace(0, n - 1, min(n, wide_samples)).round().astype(int))
    body_points = np.concatenate([poser.body_vertices(side, sample).reshape(-1, 3) for side in poser.rotations])
    wide_lo = np.minimum(body_points.min(0), np.minimum(obj_lo.min(0), lo.min((0, 1))))
    wide_hi = np.maximum(body_points.max(0), np.maximum(obj_hi.max(0), hi.max((0, 1))))
    facing = 0.5 * (obj_lo + obj_hi).mean(0) - body_points.mean(0)  # the object is in front of the body
    azimuth = {(0,): -1.0, (1,): 1.0}.get(active, 0.0)  # turn towards the one active hand
    return CameraPlan(
        wide_lo=wide_lo,
        wide_hi=wide_hi,
        close_lo=close_lo,
        close_hi=close_hi,
        wide_direction=view_direction(facing, 25.0 * azimuth, WIDE_ELEVATION),
        close_direction=view_direction(facing, 40.0 * azimuth, CLOSE_ELEVATION),
        active=active,
    )


# -- the scene on the GPU -------------------------------------------------------------------


def _check_hand_colors(poser: SequencePoser, hand_colors: dict) -> dict[str, list[np.ndarray]]:
    """Validated {side: [left (T, Vl + 1, 3), right (T, Vr + 1, 3)] float32} per-vertex hand colours."""
    out = {}
    for side, colors in hand_colors.items():
        if side not in poser.rotations:
            raise RenderError(f"{side}_hand_colors: this preview has no {side} hands")
        if len(colors) != 2:
            raise RenderError(f"{side}_hand_colors: expected one array per hand (left, right), got {len(colors)}")
        out[side] = []
        for hand, c in zip(poser.body.hands, colors, strict=True):
            c = np.asarray(c, dtype=np.float32)
            expect = (poser.seq.n_frames, len(hand.surface_vertices) + 1, 3)
            if c.shape != expect:
                raise RenderError(f"{side}_hand_colors[{hand.side}] has shape {c.shape}, expected {expect}")
            out[side].append(c)
    return out


class SequenceScene:
    """One renderer's meshes for a sequence: body without hands, both sides' hands, object.

    ``hand_colors``: optional {side: [left, right]}, (T, Vh + 1, 3) per-vertex colours of that
    side's hand surfaces per frame (e.g. ``distance_colors`` of their distances to the object,
    penetration in red); without them each side has its one colour.
    """

    def __init__(self, renderer: Renderer, poser: SequencePoser, hand_colors: dict | None = None) -> None:
        body = poser.body
        self.renderer = renderer
        self.poser = poser
        self.hand_colors = _check_hand_colors(poser, hand_colors or {})
        self.body_mesh = renderer.add_mesh(
            body_faces_without_hands(body), poser.n_body_vertices, COLORS["body"], "body"
        )
        self.hand_meshes = {
            side: [
                renderer.add_mesh(h.surface_faces, len(h.surface_vertices) + 1, HAND_COLORS[side], f"{side} {h.side}")
                for h in body.hands
            ]
            for side in poser.rotations
        }
        self.object_mesh = renderer.add_mesh(
            poser.object_faces, len(poser.object_rest), COLORS["object"], "object " + poser.seq.object_id
        )
        self._body_source = None
        self.labels = dict(SIDE_LABELS)  # what each side's hands are, e.g. "ground-truth hands"

    def update(self, posed: Posed, k: int) -> None:
        """Upload frame ``posed.start + k``: every side's hands and the object (the body per ``show``)."""
        self._posed, self._k = posed, k
        self._body_source = None
        for side, meshes in self.hand_meshes.items():
            colors = self.hand_colors.get(side)
            for h, (mesh, surf) in enumerate(zip(meshes, posed.hands[side], strict=True)):
                mesh.set_vertices(surf[k])
                if colors is not None:
                    mesh.set_color(colors[h][posed.start + k])
        self.object_mesh.set_vertices(posed.object_vertices[k], posed.object_normals[k])

    def show(self, side: str) -> None:
        """Make ``side``'s hands (and body) the visible ones."""
        body = self._posed.body[side]
        if self._body_source is not body:
            self.body_mesh.set_vertices(body[self._k])
            self._body_source = body
        for s, meshes in self.hand_meshes.items():
            for mesh in meshes:
                mesh.visible = s == side


# -- labels ---------------------------------------------------------------------------------


@lru_cache(maxsize=8)
def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow without FreeType: the fixed bitmap font
        return ImageFont.load_default()


@lru_cache(maxsize=512)
def _label_bitmap(text: str, font_size: int, fg: tuple, bg: tuple) -> np.ndarray:
    """(h, w, 3) uint8 text on a filled box."""
    from PIL import Image, ImageDraw

    font = _font(font_size)
    left, top, right, bottom = font.getbbox(text)
    pad = max(2, font_size // 4)
    img = Image.new("RGB", (right - left + 2 * pad, bottom - top + 2 * pad), bg)
    ImageDraw.Draw(img).text((pad - left, pad - top), text, font=font, fill=fg)
    return np.asarray(img)


def paste_label(
    frame: np.ndarray, text: str, x: int, y: int, font_size: int, fg=(255, 255, 255), bg=(40, 40, 40), anchor="lt"
) -> None:
    """Draw ``text`` on a box into frame (H, W, 3) at (x, y); anchor "lt" / "rt" / "lb" / "rb" / "mb"."""
    bitmap = _label_bitmap(text, font_size, tuple(fg), tuple(bg))
    h, w = bitmap.shape[:2]
    x0 = {"l": x, "r": x - w, "m": x - w // 2}[anchor[0]]
    y0 = y if anchor[1] == "t" else y - h
    x0, y0 = max(0, min(x0, frame.shape[1] - w)), max(0, min(y0, frame.shape[0] - h))
    frame[y0 : y0 + h, x0 : x0 + w] = bitmap[: frame.shape[0] - y0, : frame.shape[1] - x0]


def _rgb255(color) -> tuple[int, int, int]:
    return tuple(round(255 * float(c)) for c in color)


def red_border(frame: np.ndarray, width: int) -> None:
    """Paint a ``width``-pixel red frame around (H, W, 3) ``frame`` in place."""
    frame[:width], frame[-width:], frame[:, :width], frame[:, -width:] = FAIL_RED, FAIL_RED, FAIL_RED, FAIL_RED


def _phase_name(seq: Sequence, t: int) -> str:
    return PHASES[int(seq.phase[t])] if seq.phase is not None else ""


# -- video ----------------------------------------------------------------------------------


class VideoWriter:
    """Frames (H, W, 3) uint8 piped to ffmpeg (imageio-ffmpeg): libx264, yuv420p.

    A context manager: the video is written under a temporary name and renamed when the
    block ends cleanly; after an error the partial file is removed.
    """

    def __init__(self, path: str | Path, size: tuple[int, int], fps: float, quality: float = 6.0) -> None:
        import imageio_ffmpeg

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.partial = self.path.with_name(f".{self.path.stem}.tmp-{os.getpid()}{self.path.suffix or '.mp4'}")
        self.size = size
        self.frames = 0
        self._gen = imageio_ffmpeg.write_frames(
            str(self.partial),
            size,
            fps=float(fps),
            codec="libx264",
            pix_fmt_out="yuv420p",
            quality=quality,
            macro_block_size=2,
            output_params=["-preset", "veryfast"],
        )
        self._gen.send(None)

    def write(self, frame: np.ndarray) -> None:
        """Send one contiguous (H, W, 3) uint8 frame (in the pipe when this returns: reuse the array)."""
        if frame.shape != (self.size[1], self.size[0], 3):
            raise RenderError(f"{self.path}: frame has shape {frame.shape}, expected {(self.size[1], self.size[0], 3)}")
        self._gen.send(frame)
        self.frames += 1

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self._gen.close()  # waits for ffmpeg to finish the file
        if exc_type is None and self.frames > 0:
            os.replace(self.partial, self.path)
        else:
            self.partial.unlink(missing_ok=True)
            if exc_type is None:
                raise RenderError(f"{self.path}: no frames to write")


def _progress(total: int, desc: str, progress: bool | None):
    from tqdm.auto import tqdm

    disable = (total < 150) if progress is None else not progress
    return tqdm(total=total, desc=desc, unit="frame", disable=disable, leave=False)


def inset_size(half_width: int, height: int) -> tuple[int, int]:
    """(w, h) of the wide-view inset in a half of width ``half_width``: portrait, even."""
    return max(16, int(0.28 * half_width)) // 2 * 2, max(16, int(0.4 * height)) // 2 * 2


def _compose_side_by_side(
    scene: SequenceScene, plan: CameraPlan, seq: Sequence, t: int, frame: np.ndarray, failed: bool, inset: bool
) -> None:
    """Draw frame ``t`` into (H, W, 3) ``frame``: input | upgraded halves, labels, failure border."""
    renderer = scene.renderer
    height, width = frame.shape[:2]
    half = width // 2
    font = max(11, height // 32)
    iw, ih = inset_size(half, height)
    for i, side in enumerate(SIDES):
        scene.show(side)
        x0, x1 = i * half, (i + 1) * half if i == 0 else width
        renderer.render(plan.close(t, x1 - x0, height), out=frame[:, x0:x1])
        if inset:  # the whole body, top right of the half
            region = frame[:ih, x1 - iw : x1]
            renderer.render(plan.wide(iw, ih), out=region)
            region[-1:], region[:, :1] = 150, 150
        paste_label(frame, scene.labels[side], x0 + 6, 6, font, bg=_rgb255(HAND_COLORS[side]))
    frame[:, half - 1 : half + 1] = 60
    text = f"frame {t} / {seq.n_frames - 1}" + (f"  {_phase_name(seq, t)}" if seq.phase is not None else "")
    paste_label(frame, text, width - 6, height - 6, font, anchor="rb")
    if failed:
        red_border(frame, max(4, height // 80))
        paste_label(frame, "FAILED", 10, height - 10, font, bg=FAIL_RED, anchor="lb")


def write_preview_video(
    scene: SequenceScene,
    plan: CameraPlan,
    out_mp4: str | Path,
    size: tuple[int, int],
    failed: np.ndarray,
    inset: bool = True,
    progress: bool | None = None,
) -> dict:
    """The side-by-side MP4 of every frame; returns counts and timings."""
    seq = scene.poser.seq
    width, height = even_size(size)
    frame = np.empty((height, width, 3), dtype=np.uint8)
    seconds = {"pose": 0.0, "draw": 0.0, "encode": 0.0}
    writer = VideoWriter(out_mp4, (width, height), seq.fps)
    with writer, _progress(seq.n_frames, f"preview {seq.sequence_id}", progress) as bar:
        chunks = scene.poser.chunks()
        while True:
            t0 = time.perf_counter()
            posed = next(chunks, None)
            seconds["pose"] += time.perf_counter() - t0
            if posed is None:
                break
            for k in range(len(posed.object_vertices)):
                t = posed.start + k
                t0 = time.perf_counter()
                scene.update(posed, k)
                _compose_side_by_side(scene, plan, seq, t, frame, bool(failed[t]), inset)
                t1 = time.perf_counter()
                writer.write(frame)
                seconds["draw"] += t1 - t0
                seconds["encode"] += time.perf_counter() - t1
                bar.update()
        t0 = time.perf_counter()
    seconds["encode"] += time.perf_counter() - t0  # ffmpeg finishing the file
    return {"frames": writer.frames, "size": [width, height], **{f"{k}_s": round(v, 3) for k, v in seconds.items()}}


# -- contact sheet --------------------------------------------------------------------------

SHEET_ROWS = (("wide", "output"), ("close", "input"), ("close", "output"))
SHEET_ROW_LABELS = ("wide ({output})", "close-up: {input}", "close-up: {output}")


def sheet_layout(n_keyframes: int, size: tuple[int, int]) -> tuple[tuple[int, int], int, tuple[int, int]]:
    """((cell W, cell H), title height, (sheet W, sheet H)) of a contact sheet for frame ``size``."""
    cw, ch = even_size((size[0] // 2, size[1] // 2))
    title = max(11, size[1] // 32) * 2
    return (cw, ch), title, (n_keyframes * cw, title + len(SHEET_ROWS) * ch)


def write_contact_sheet(
    scene: SequenceScene,
    plan: CameraPlan,
    out_png: str | Path,
    size: tuple[int, int],
    failed: np.ndarray,
    frames: list[int] | None = None,
    samples: int = 4,
) -> dict:
    """A PNG grid: one column per keyframe, rows wide view / input close-up / upgraded close-up."""
    from PIL import Image

    seq = scene.poser.seq
    frames = keyframes(seq.phase, seq.n_frames) if frames is None else list(frames)
    (cw, ch), title, (sw, sh) = sheet_layout(len(frames), size)
    font = max(11, size[1] // 32)
    sheet = np.full((sh, sw, 3), 255, dtype=np.uint8)
    paste_label(sheet, f"{seq.sequence_id}: object {seq.object_id}", 4, title // 2, font, (0, 0, 0), (255, 255, 255))
    names = {side: label.removesuffix(" hands") for side, label in scene.labels.items()}
    legend = f"{names['input']}: blue   {names['output']}: pink"
    paste_label(sheet, legend, sw - 4, title // 2, font, (0, 0, 0), (255, 255, 255), "rt")
    for col, posed in enumerate(scene.poser.chunks(frames=frames)):
        t = posed.start
        scene.update(posed, 0)
        for row, (view, side) in enumerate(SHEET_ROWS):
            scene.show(side)
            cell = sheet[title + row * ch : title + (row + 1) * ch, col * cw : (col + 1) * cw]
            camera = plan.wide(cw, ch) if view == "wide" else plan.close(t, cw, ch)
            scene.renderer.render(camera, out=cell, samples=samples)
            if failed[t]:
                red_border(cell, 3)
            cell[:, -1:], cell[-1:] = 200, 200
            if col == 0:
                paste_label(cell, SHEET_ROW_LABELS[row].format(**names), 4, ch - 4, font, anchor="lb")
        phase = f" {_phase_name(seq, t)}" if seq.phase is not None else ""
        paste_label(sheet[title:], f"frame {t}{phase}", col * cw + 4, 4, font)
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(sheet).save(out_png)
    return {"keyframes": frames, "sheet_size": [sw, sh]}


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
            result |= {"png": str(out_png), **write_contact_sheet(scene, plan, out_png, size, mask)}
            result["png_s"] = round(time.perf_counter() - t0, 3)
    finally:
        renderer.release()
    result["total_s"] = round(time.perf_counter() - start, 3)
    log.info("preview of %s: %s", seq.sequence_id, result)
    return result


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
        with writer, _progress(seq.n_frames, f"video {seq.sequence_id}", progress) as bar:
            for posed in scene.poser.chunks():
                for k in range(len(posed.object_vertices)):
                    t = posed.start + k
                    scene.update(posed, k)
                    scene.show("output")
                    renderer.render(wide if view == "wide" else plan.close(t, width, height), out=frame)
                    text = f"frame {t}" + (f"  {_phase_name(seq, t)}" if seq.phase is not None else "")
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
