"""MP4 writing (libx264, yuv420p through imageio-ffmpeg) and the side-by-side preview video.

Layout of a preview frame (``size`` = whole frame, rounded down to even, ``even_size``): left half
input hands, right half upgraded hands, each a close-up that follows the active hand(s) and the
object, with a static wide view of the whole body inset in its top right corner (``inset_size``);
the frame number and the phase label bottom right; frames flagged in ``failed`` framed in red and
tagged "FAILED". Each half is drawn into a reused framebuffer and read straight into the frame,
and the frame is piped to ffmpeg without further copies.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import imageio_ffmpeg
import numpy as np
from tqdm.auto import tqdm

from grip.data.sequence import Sequence
from grip.files import partial_path
from grip.render.cameras import CameraPlan
from grip.render.labels import FAIL_RED, paste_label, phase_name, red_border
from grip.render.posing import HAND_COLORS, SequenceScene
from grip.render.scene import RenderError

SIDES = ("input", "output")


def even_size(size: tuple[int, int]) -> tuple[int, int]:
    """(W, H) rounded down to even numbers (libx264 with yuv420p needs them), at least 16 x 16."""
    w, h = (max(16, int(s) - int(s) % 2) for s in size)
    return w, h


# The encoder shares the two cores with the renderer: one reference frame, no B-frames and the cheapest
# motion search took x264's CPU time from 5.5 to 3.2 s for about 1.5x the file size (a 188-frame 1920x720 preview).
X264_PARAMS = "ref=1:bframes=0:me=dia:subme=1"


class VideoWriter:
    """Frames (H, W, 3) uint8 piped to ffmpeg (imageio-ffmpeg): libx264, yuv420p.

    A context manager: the video is written under a temporary name and renamed when the
    block ends cleanly; after an error the partial file is removed.
    """

    def __init__(self, path: str | Path, size: tuple[int, int], fps: float, quality: float = 6.0) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.partial = partial_path(self.path if self.path.suffix else self.path.with_suffix(".mp4"))  # ffmpeg reads it
        self.size = size
        self.frames = 0
        try:  # fail at once, naming the file, where ffmpeg could not write (a read-only folder)
            self.partial.touch()
        except OSError as exc:
            raise OSError(exc.errno, exc.strerror or str(exc), str(self.path)) from exc
        self._gen = imageio_ffmpeg.write_frames(
            str(self.partial),
            size,
            fps=float(fps),
            codec="libx264",
            pix_fmt_out="yuv420p",
            quality=quality,
            macro_block_size=2,
            output_params=["-preset", "veryfast", "-x264-params", X264_PARAMS],
        )
        self._gen.send(None)

    def write(self, frame: np.ndarray) -> None:
        """Send one contiguous (H, W, 3) uint8 frame (in the pipe when this returns: reuse the array)."""
        if frame.shape != (self.size[1], self.size[0], 3):
            raise RenderError(f"{self.path}: frame has shape {frame.shape}, expected {(self.size[1], self.size[0], 3)}")
        try:
            self._gen.send(frame)
        except OSError as exc:  # imageio's message holds ffmpeg's whole command and log: keep its first line
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise RenderError(f"{self.path}: ffmpeg stopped taking frames ({first})") from exc
        self.frames += 1

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        done = False
        try:
            self._gen.close()  # waits for ffmpeg to finish the file (its exit status is not checked by imageio)
            if exc_type is None:
                if self.frames == 0:
                    raise RenderError(f"{self.path}: no frames to write")
                problem = mp4_problem(self.partial)
                if problem is not None:
                    raise RenderError(f"{self.path}: ffmpeg did not finish the video ({problem}; a full disk?)")
                os.replace(self.partial, self.path)
                done = True
        finally:
            if not done and os.path.lexists(self.partial):  # (unlink fails on a read-only folder, even for nothing)
                self.partial.unlink()


def mp4_problem(path: Path) -> str | None:
    """Why ``path`` is not a finished MP4 (its top-level boxes must tile the file and hold ``moov`` and
    ``mdat``: ffmpeg writes ``moov`` last, so a write that failed leaves it out), or None."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        return f"unreadable: {exc}"
    at, boxes = 0, set()
    while at + 8 <= len(data):
        size, kind = int.from_bytes(data[at : at + 4], "big"), data[at + 4 : at + 8]
        if size == 1 and at + 16 <= len(data):  # a 64-bit size follows the type
            size = int.from_bytes(data[at + 8 : at + 16], "big")
        if size < 8 or at + size > len(data):
            return f"box {kind!r} at byte {at} runs past the end of the {len(data)}-byte file"
        boxes.add(kind)
        at += size
    if at != len(data):
        return f"{len(data) - at} stray bytes at the end"
    missing = {b"moov", b"mdat"} - boxes
    return f"no {b', '.join(sorted(missing)).decode()} box" if missing else None


def progress_bar(total: int, desc: str, progress: bool | None):
    """A tqdm bar over ``total`` frames; ``progress`` None: shown for 150 frames or more."""
    disable = (total < 150) if progress is None else not progress
    return tqdm(total=total, desc=desc, unit="frame", disable=disable, leave=False)


def inset_size(half_width: int, height: int) -> tuple[int, int]:
    """(w, h) of the wide-view inset in a half of width ``half_width``: portrait, even."""
    return max(16, int(0.28 * half_width)) // 2 * 2, max(16, int(0.4 * height)) // 2 * 2


def _rgb255(color) -> tuple[int, int, int]:
    return tuple(round(255 * float(c)) for c in color)


def _compose_side_by_side(
    scene: SequenceScene, plan: CameraPlan, seq: Sequence, t: int, frame: np.ndarray, failed: bool, inset: bool
) -> None:
    """Draw frame ``t`` into (H, W, 3) ``frame``: input | upgraded halves, labels, failure border."""
    renderer = scene.renderer
    height, width = frame.shape[:2]
    half = width // 2
    font = max(11, height // 32)
    iw, ih = inset_size(half, height)
    spans = [(0, half), (half, width)]
    renderer.begin(width, height)  # one image, one readback: every view drawn into its region
    for side, (x0, x1) in zip(SIDES, spans, strict=True):
        scene.show(side)
        renderer.draw_view(plan.close(t, x1 - x0, height), left=x0)
        if inset:  # the whole body, top right of the half
            scene.show(side, coarse=True)
            renderer.draw_view(plan.wide(iw, ih), left=x1 - iw, clear=True)
    renderer.read(width, height, out=frame)
    for side, (x0, x1) in zip(SIDES, spans, strict=True):
        if inset:
            region = frame[:ih, x1 - iw : x1]
            region[-1:], region[:, :1] = 150, 150
        paste_label(frame, scene.labels[side], x0 + 6, 6, font, bg=_rgb255(HAND_COLORS[side]))
    frame[:, half - 1 : half + 1] = 60
    text = f"frame {t} / {seq.n_frames - 1}" + (f"  {phase_name(seq, t)}" if seq.phase is not None else "")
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
    with writer, progress_bar(seq.n_frames, f"preview {seq.sequence_id}", progress) as bar:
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
