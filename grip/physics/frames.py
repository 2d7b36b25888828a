"""Which frames of a sequence the physics check reads, and why the others are left out.

A hand-object frame is one of three kinds (``FrameKinds``):

- ``carried``: a hand touches the object and the object is off its support (its lowest point more
  than ``LIFT_CLEARANCE`` above or below where it last rested and where it rests next): only the
  hands (and what else is static) can hold it, so these frames are the physics reading;
- ``supported``: a hand touches the object while it rests on its support (grasp onset, release,
  pushing, sliding, tilting): checked with that support surface present and reported apart;
- ``no contact``: no hand touches the object: nothing to check.

Where the object rests comes from the frames without contact: the height of its lowest point on the
nearest such frame before and after (``resting_heights``). An object touched on every frame rests
where its lowest point is lowest. The world is z-up, metres (the canonical sequence's convention).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LIFT_CLEARANCE = 0.005  # m: an object this far from its resting height is off its support


@dataclass(frozen=True)
class FrameKinds:
    """Per-frame kinds of a T-frame sequence.

    Attributes:
        carried: (T,) bool, in contact and off the support.
        supported: (T,) bool, in contact and on the support.
        support_height: (T,) the resting height (m) of the support nearest the object's lowest point.
        lowest: (T,) height (m) of the object's lowest point.
    """

    carried: np.ndarray
    supported: np.ndarray
    support_height: np.ndarray
    lowest: np.ndarray

    @property
    def contact(self) -> np.ndarray:
        """(T,) bool, some hand touches the object."""
        return self.carried | self.supported

    def counts(self) -> dict[str, int]:
        """Frames of each kind."""
        return {
            "frames": len(self.lowest),
            "contact": int(self.contact.sum()),
            "carried": int(self.carried.sum()),
            "supported": int(self.supported.sum()),
            "no_contact": int((~self.contact).sum()),
        }


def lowest_points(hull_vertices: np.ndarray, rotation: np.ndarray, transl: np.ndarray) -> np.ndarray:
    """(T,) height of the object's lowest point: hull vertices (V, 3), poses (T, 3, 3) and (T, 3).

    The lowest point of a mesh is a vertex of its convex hull, so ``hull_vertices`` may be the hull's.
    """
    heights = np.einsum("tj,vj->tv", np.asarray(rotation, dtype=np.float64)[:, 2], np.asarray(hull_vertices))
    return heights.min(axis=1) + np.asarray(transl, dtype=np.float64)[:, 2]


def resting_heights(lowest: np.ndarray, contact: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T,) heights where the object last rested and rests next, from (T,) lowest points and (T,) contact.

    Resting frames are those without contact. Before the first one the next is used, after the last one
    the previous; with no resting frame at all, both are the lowest point's minimum over the sequence.
    """
    lowest, contact = np.asarray(lowest, dtype=np.float64), np.asarray(contact, dtype=bool)
    n = len(lowest)
    free = np.flatnonzero(~contact)
    if len(free) == 0:
        floor = np.full(n, lowest.min() if n else 0.0)
        return floor, floor.copy()
    index = np.arange(n)
    previous = np.maximum.accumulate(np.where(~contact, index, -1))
    following = np.minimum.accumulate(np.where(~contact, index, n)[::-1])[::-1]
    previous = np.where(previous < 0, following, previous)
    following = np.where(following >= n, previous, following)
    return lowest[previous], lowest[following]


def frame_kinds(lowest: np.ndarray, contact: np.ndarray, clearance: float = LIFT_CLEARANCE) -> FrameKinds:
    """Carried and supported frames of (T,) lowest points and (T,) contact (any hand)."""
    lowest, contact = np.asarray(lowest, dtype=np.float64), np.asarray(contact, dtype=bool)
    if lowest.shape != contact.shape or lowest.ndim != 1:
        raise ValueError(f"lowest points and contact must both be (T,), got {lowest.shape} and {contact.shape}")
    before, after = resting_heights(lowest, contact)
    nearer = np.where(np.abs(lowest - before) <= np.abs(lowest - after), before, after)
    on_support = np.abs(lowest - nearer) <= clearance
    return FrameKinds(contact & ~on_support, contact & on_support, nearer, lowest)


def select_frames(mask: np.ndarray, every: int = 3, max_frames: int = 40) -> np.ndarray:
    """(K,) frame indices: the True frames of a (T,) mask, every ``every``-th, at most ``max_frames`` evenly spaced."""
    if every < 1 or max_frames < 0:
        raise ValueError(f"every must be >= 1 and max_frames >= 0, got {every} and {max_frames}")
    return evenly_spaced(np.flatnonzero(np.asarray(mask, dtype=bool))[::every], max_frames)


def evenly_spaced(frames: np.ndarray, count: int) -> np.ndarray:
    """At most ``count`` of the (K,) ``frames``, evenly spaced from the first to the last
    (all when K <= count)."""
    frames = np.asarray(frames)
    if count < 0:
        raise ValueError(f"count must be >= 0, got {count}")
    if len(frames) <= count:
        return frames
    return frames[np.unique(np.round(np.linspace(0, len(frames) - 1, count)).astype(np.int64))]
