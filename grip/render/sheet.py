"""The contact sheet PNG of a preview: one column per keyframe, three rows of views (4x MSAA).

Keyframes (``keyframes``) are the first frames of approach, grasp, manipulation and release,
else evenly spaced frames; the rows are the wide view, the input close-up and the upgraded
close-up (``SHEET_ROWS``), each cell a close-up panel of the video frame halved each way (``sheet_layout``).
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from PIL import Image

from grip.data.sequence import PHASES
from grip.files import atomic_write_bytes
from grip.render.cameras import CameraPlan
from grip.render.labels import paste_label, phase_name, red_border
from grip.render.posing import SequenceScene
from grip.render.video import even_size

KEY_PHASES = ("approach", "grasp", "manipulation", "release")
SHEET_ROWS = (("wide", "output"), ("close", "input"), ("close", "output"))
SHEET_ROW_LABELS = ("wide ({output})", "close-up: {input}", "close-up: {output}")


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


def sheet_layout(n_keyframes: int, size: tuple[int, int]) -> tuple[tuple[int, int], int, tuple[int, int]]:
    """((cell W, cell H), title height, (sheet W, sheet H)) of a contact sheet for video frame ``size``: a
    cell is half a close-up panel (W / 2, H) each way, so it has the panel's aspect (480 x 360 at 1920 x 720)."""
    cw, ch = even_size((max(2, size[0] // 4), max(2, size[1] // 2)))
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
        phase = f" {phase_name(seq, t)}" if seq.phase is not None else ""
        paste_label(sheet[title:], f"frame {t}{phase}", col * cw + 4, 4, font)
    encoded = io.BytesIO()
    Image.fromarray(sheet).save(encoded, format="PNG")
    atomic_write_bytes(out_png, encoded.getbuffer())  # a full disk leaves no half-written sheet
    return {"keyframes": frames, "sheet_size": [sw, sh]}
