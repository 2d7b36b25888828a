"""Text labels and failure marks painted into rendered frames (H, W, 3) uint8.

Labels are small bitmaps (Pillow's default font on a filled box), cached by text, size and
colours, and pasted into the frame; ``red_border`` frames a failed frame or cell in red.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from grip.data.sequence import PHASES, Sequence

FAIL_RED = (220, 20, 20)


@lru_cache(maxsize=8)
def _font(size: int):
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow without FreeType: the fixed bitmap font
        return ImageFont.load_default()


@lru_cache(maxsize=512)
def _label_bitmap(text: str, font_size: int, fg: tuple, bg: tuple) -> np.ndarray:
    """(h, w, 3) uint8 text on a filled box."""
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


def red_border(frame: np.ndarray, width: int) -> None:
    """Paint a ``width``-pixel red frame around (H, W, 3) ``frame`` in place."""
    frame[:width], frame[-width:], frame[:, :width], frame[:, -width:] = FAIL_RED, FAIL_RED, FAIL_RED, FAIL_RED


def phase_name(seq: Sequence, t: int) -> str:
    """The name of frame ``t``'s phase ("" without phases)."""
    return PHASES[int(seq.phase[t])] if seq.phase is not None else ""
