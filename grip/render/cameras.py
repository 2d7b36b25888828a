"""Where a preview's two views look: a static wide view of the whole sequence and a close-up that follows.

``plan_cameras`` boxes the hand surfaces of every frame, the object and the body (at up to 32
evenly spaced frames) and returns a ``CameraPlan``: the wide view frames body and object over
the whole sequence; the close-up frames the active hand(s) (``active_hands``) and the object per
frame, smoothed over time (``grip.render.scene.smooth_boxes``), from a fixed direction turned
towards the one active hand.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grip.data.sequence import Sequence
from grip.render.posing import CHUNK, SequencePoser
from grip.render.scene import CLOSE_ELEVATION, WIDE_ELEVATION, Camera, fit_camera, smooth_boxes, view_direction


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
