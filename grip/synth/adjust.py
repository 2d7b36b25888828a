"""Finger adjustments while holding: fingers that lift off, tap or loosen while the object stays held.

A job may ask for one adjustment (``SynthConfig.finger_adjustments``: kind -> share of the jobs). It is
laid on the composed fingers (``grip.synth.motion.compose``) inside the carried hold, between the
``lifted`` and ``untilted`` keys, on one grasping hand, and only on its spare fingers: pads in contact
that the grasp type does not need (``spare_fingers``: without them the type's contacts still hold), so
every held frame keeps its type's contacts. Each moving finger loses flexion at its three joints
(``JOINT_SCALE`` of ``amount``, proximal to distal) along a min-jerk profile (``profile``) and comes
back to the grasp. Kinds:

- ``lift``: one spare finger lifts clearly off the surface (0.35-0.6 rad) and comes back;
- ``tap``: one spare finger lifts a little (0.25-0.45 rad) twice, tapping the surface;
- ``slide``: one spare finger (not the thumb) spreads sideways at its knuckle by 0.12-0.25 rad, either way,
  its pad sliding along the surface, and comes back;
- ``loosen``: the spare fingers that can leave together (little finger first) open slightly (0.04-0.1 rad)
  and close again.

The written-frame gates find the frames where the fingers change from the files alone
(``grip.synth.gates.finger_change_frames``) and require the 1 s hold on each.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from grip.body.base import HANDS
from grip.geometry.trajectory import min_jerk
from grip.synth.grasp_types import grasp_type

ADJUSTMENTS = {  # kind -> (amount range in rad, cycles, every spare finger, the angle it moves: 0 flexion, 2 spread)
    "lift": ((0.35, 0.6), 1, False, 0),
    "tap": ((0.25, 0.45), 2, False, 0),
    "loosen": ((0.04, 0.1), 1, True, 0),
    "slide": ((0.12, 0.25), 1, False, 2),
}
JOINT_SCALE = (1.0, 0.7, 0.5)  # flexion taken off each joint of a moving finger, proximal to distal, x amount
MIN_WINDOW_S = 0.5  # s of carried hold an adjustment needs
RAMP_SHARE = 0.35  # of a cycle spent moving away, the same coming back; the rest is spent away


@dataclass(frozen=True)
class FingerAdjustment:
    """One adjustment: which hand's which fingers (``grip.body.base.FINGERS`` indices) lose how much flexion
    (rad, at the proximal joint; ``axis`` 2: how much spread at the knuckle, signed) over frames ``start`` ..
    ``start + length - 1`` in ``cycles`` excursions."""

    kind: str
    side: str
    fingers: tuple[int, ...]
    amount: float
    start: int
    length: int
    cycles: int
    axis: int = 0

    def describe(self) -> str:
        names = ("thumb", "index", "middle", "ring", "little")
        fingers = "+".join(names[f] for f in self.fingers)
        return (
            f"{self.kind}: {self.side} {fingers}, {self.amount:.2f} rad, frames {self.start}-"
            f"{self.start + self.length - 1}, {self.cycles} x"
        )


def spare_fingers(kind: str, pads: np.ndarray, palm: bool, min_fingers: int) -> list[int]:
    """Fingers whose pads touch in a grasp of type ``kind`` (pads (5,) bool, palm contact) and whose lifting
    alone keeps the type's contacts (``GraspType.contact_ok``)."""
    t = grasp_type(kind)
    pads = np.asarray(pads, dtype=bool)
    out = []
    for f in np.flatnonzero(pads):
        without = pads.copy()
        without[f] = False
        if t.contact_ok(without, palm, min_fingers):
            out.append(int(f))
    return out


def draw_adjustment(
    name: str, grasps: dict, window: tuple[int, int], fps: float, min_fingers: int, rng: np.random.Generator
) -> FingerAdjustment | None:
    """An adjustment of kind ``name`` on one of ``grasps`` (side -> ``GraspCandidate``) within frames
    ``window`` (first, last); None when no grasping hand has a spare finger or the window is under
    ``MIN_WINDOW_S``. ``loosen`` moves the spare fingers that can leave together, little finger first."""
    (low, high), cycles, every, axis = ADJUSTMENTS[name]
    first, last = window
    span = last - first + 1
    if span < MIN_WINDOW_S * fps:
        return None
    options = {}
    for side, g in sorted(grasps.items()):
        spare = spare_fingers(g.kind, g.fingers_in_contact, g.palm_in_contact, min_fingers)
        if every:
            spare = _spare_together(g, spare, min_fingers)
        if axis == 2:  # a knuckle's spread: the fingers, not the thumb
            spare = [f for f in spare if f != 0]
        if spare:
            options[side] = spare
    if not options:
        return None
    side = sorted(options)[int(rng.integers(len(options)))]
    spare = options[side]
    fingers = tuple(spare) if every else (spare[int(rng.integers(len(spare)))],)
    length = round(rng.uniform(0.6, 0.9) * span)
    start = first + int(rng.integers(span - length + 1))
    amount = float(rng.uniform(low, high)) * (float(rng.choice([-1.0, 1.0])) if axis == 2 else 1.0)
    return FingerAdjustment(name, side, fingers, amount, start, length, cycles, axis)


def _spare_together(grasp, spare: list[int], min_fingers: int) -> list[int]:
    """The most of ``spare`` that can leave ``grasp`` together, from the little finger towards the index."""
    pads = np.asarray(grasp.fingers_in_contact, dtype=bool).copy()
    out: list[int] = []
    for f in sorted(spare, reverse=True):
        pads[f] = False
        if not grasp_type(grasp.kind).contact_ok(pads, grasp.palm_in_contact, min_fingers):
            break
        out.insert(0, f)
    return out


def profile(adjustment: FingerAdjustment, n_frames: int) -> np.ndarray:
    """(T,) share of ``amount`` taken off at each frame: 0 outside the adjustment, min-jerk ramps to 1 and back
    in each cycle."""
    out = np.zeros(n_frames)
    edges = np.linspace(0, adjustment.length, adjustment.cycles + 1).round().astype(int) + adjustment.start
    for a, b in itertools.pairwise(edges):
        s = (np.arange(a, b) - a) / max(b - a - 1, 1)  # 0 .. 1 across the cycle
        up = np.clip(s / RAMP_SHARE, 0.0, 1.0)
        down = np.clip((1.0 - s) / RAMP_SHARE, 0.0, 1.0)
        out[a:b] = min_jerk(np.minimum(up, down))
    return out


def apply_adjustment(angles: np.ndarray, adjustment: FingerAdjustment, limits: np.ndarray) -> np.ndarray:
    """(T, 2, 15, 3) finger angles (``HANDS`` order) with the adjustment laid on: flexion taken off each joint of
    the moving fingers (``JOINT_SCALE``), or the knuckle's spread changed (``axis`` 2); never past the body's
    ``limits`` (2, 15, 3, 2) [min, max] (a joint already past one stays where it is)."""
    out = angles.copy()
    h = HANDS.index(adjustment.side)
    share = profile(adjustment, len(angles))
    moves = [(k, -scale) for k, scale in enumerate(JOINT_SCALE)] if adjustment.axis == 0 else [(0, 1.0)]
    for f in adjustment.fingers:
        for k, sign in moves:
            j, a = 3 * f + k, adjustment.axis
            low = np.minimum(angles[:, h, j, a], limits[h, j, a, 0])
            high = np.maximum(angles[:, h, j, a], limits[h, j, a, 1])
            out[:, h, j, a] = np.clip(angles[:, h, j, a] + sign * adjustment.amount * share, low, high)
    return out


@dataclass(frozen=True)
class AdjustmentRequest:
    """What a job asks ``compose`` for: an adjustment ``kind``, the grasp gates' ``min_fingers`` and the
    generator its details are drawn from (its own, so the rest of the composition is unchanged)."""

    kind: str
    min_fingers: int
    rng: np.random.Generator
