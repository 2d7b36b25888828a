"""BVH files (Biovision hierarchy): joint names, world positions per frame and the frame rate (``read_bvh``).

Read with ``bvhio`` (maintained, MIT, pure Python on PyGLM): it parses the hierarchy and the motion, and
poses the joints in world space; grip only copies the positions out. Positions are in the file's units and
world (BVH has no unit; many files are in centimetres, y up): the skeleton adapter's ``units`` / ``up_axis``
say what they are. End sites are not joints and are left out.

Files come from strangers, and bvhio 1.5.4 reads past the end of a truncated file forever (its ``parseLine``
loops on ``readline() == ""``): ``check_complete`` reads the file's structure first (the hierarchy's braces
balanced, a MOTION section, a frame count, a frame time, and as many frame lines of as many numbers as the
channels), so bvhio only ever sees a complete file. A frame rate within 0.01 % of a whole number is that
number (BVH frame times are written with a few digits: 0.0333333 is 30 fps).
"""

from __future__ import annotations

import re
from pathlib import Path

import bvhio
import numpy as np

from grip.data.adapters.base import AdapterError

MAX_BYTES = 1 << 30  # a BVH file larger than this is refused before it is read
_NUMBER = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def check_complete(path: Path) -> None:
    """AdapterError (naming the file and the part) unless the file is a complete BVH (module docstring)."""
    if path.stat().st_size > MAX_BYTES:
        raise AdapterError(path, "<bvh>", f"is larger than {MAX_BYTES} bytes")
    try:
        lines = [line.split() for line in path.read_text(errors="strict").splitlines()]
    except (UnicodeDecodeError, OSError) as exc:
        raise AdapterError(path, "<bvh>", f"is not a text file ({exc})") from exc
    lines = [tokens for tokens in lines if tokens]
    if not lines or lines[0] != ["HIERARCHY"]:
        raise AdapterError(path, "HIERARCHY", "the file must start with HIERARCHY")
    motion = next((k for k, tokens in enumerate(lines) if tokens == ["MOTION"]), None)
    if motion is None:
        raise AdapterError(path, "MOTION", "no MOTION section (a truncated file?)")
    hierarchy = [token for tokens in lines[1:motion] for token in tokens]
    if hierarchy.count("{") != hierarchy.count("}") or hierarchy.count("{") == 0:
        raise AdapterError(path, "HIERARCHY", "its braces do not balance (a truncated file?)")
    channels = sum(int(tokens[1]) for tokens in lines[1:motion] if tokens[0] == "CHANNELS" and tokens[1].isdigit())
    header = lines[motion + 1 : motion + 3]
    if len(header) < 2 or header[0][:1] != ["Frames:"] or header[1][:2] != ["Frame", "Time:"]:
        raise AdapterError(path, "MOTION", "needs 'Frames: N' and 'Frame Time: t' lines")
    if len(header[0]) != 2 or not header[0][1].isdigit() or len(header[1]) != 3 or not _NUMBER.match(header[1][2]):
        raise AdapterError(path, "MOTION", f"unreadable frame count or frame time: {header}")
    frames = lines[motion + 3 :]
    if len(frames) < int(header[0][1]):
        raise AdapterError(path, "MOTION", f"has {len(frames)} frame lines, the header says {header[0][1]}")
    for k, tokens in enumerate(frames[: int(header[0][1])]):
        if len(tokens) != channels or not all(_NUMBER.match(t) for t in tokens):
            raise AdapterError(path, "MOTION", f"frame {k}: expected {channels} numbers, got {len(tokens)} values")


def read_bvh(path: str | Path) -> tuple[tuple[str, ...], np.ndarray, float]:
    """(joint names (K,), world positions (T, K, 3) float64, frames per second); AdapterError naming the file."""
    path = Path(path)
    check_complete(path)
    try:
        container = bvhio.readAsBvh(str(path))
        root = bvhio.convertBvhToHierarchy(container.Root)
    except (SyntaxError, ValueError, IndexError, KeyError, TypeError, AttributeError, OSError) as exc:
        raise AdapterError(path, "<bvh>", f"is not a readable BVH file ({exc})") from exc
    frames = int(container.FrameCount)
    if frames < 1:
        raise AdapterError(path, "Frames", "the motion has no frames")
    if not container.FrameTime or container.FrameTime <= 0:
        raise AdapterError(path, "Frame Time", f"must be > 0, got {container.FrameTime!r}")
    joints = [joint for joint, _, _ in root.layout()]
    positions = np.empty((frames, len(joints), 3))
    for frame in range(frames):
        root.loadPose(frame, recursive=True)
        for k, joint in enumerate(joints):
            positions[frame, k] = tuple(joint.PositionWorld)
    if not np.isfinite(positions).all():
        raise AdapterError(path, "MOTION", "has non-finite values")
    fps = 1.0 / float(container.FrameTime)
    fps = float(round(fps)) if abs(fps - round(fps)) < 1e-4 * fps else fps
    return tuple(joint.Name for joint in joints), positions, fps
