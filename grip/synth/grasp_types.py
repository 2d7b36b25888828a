"""Grasp types: what the optimiser aims for and what a grasp's contacts must show to count as that type.

A ``GraspType`` steers the finger optimiser (``grip.synth.grasp.optimise``: which finger pads are
pulled onto the surface, which parts are kept clear of it, how far the palm stands off at placement,
how far the fingers may bend) and states the contacts its grasps must have (``required``: these
pads within the contact threshold; ``clear``: these pads farther than it; ``palm_contact``: the palm
on or off). ``measured_type`` reads the type back from contacts alone, so the dataset card counts what
the written frames show, not what was asked for.

- ``power``: every pad and the palm on the surface (a wrap); thumb + ``GraspConfig.min_fingers`` (2) others
  required.
- ``precision``: a pinch of the thumb and index pads (the middle's too where it reaches) with the palm off the object
  (>= ``PALM_CLEARANCE``) and the ring and little fingers clear of it; placed across the object
  (thumb and fingers on two opposite surface points, ``grip.synth.grasp.place_pinches``), the pads
  aiming 1 mm into the surface (soft pads hold a pinch by that squeeze and friction) and the thumb and
  index pads kept on the placed axis (``GraspConfig.pinch_weight``), so they stay opposed.
- ``flat``: the palm and the four finger pads on the surface with the fingers nearly straight
  (flexion <= 0.35 rad at every finger joint), thumb free: an object held between two open palms
  (two-handed jobs only: a large object, or a small one carried with both hands).

- ``touch``: no grasp: the index pad touches the object's top (a tap) with the other pads and the palm
  off it, the object staying where it is (``motion`` "touch": no physics gate, nothing is held). Placed
  with the index pointing down at a surface point facing up (``grip.synth.grasp.place_touches``);
  one-handed jobs.
- ``push``: no grasp: the palm and >= 2 nearly straight fingers against a side of the object, which the
  hand then slides along the table (``motion`` "push": no physics gate). Placed with the palm facing a
  surface point whose normal is within ``SIDE_TILT`` of horizontal; one-handed jobs. Its contacts read
  as ``flat`` (the same hand shape on the surface: the motion tells them apart).

A job's type is drawn (``draw_type``) by the config's shares among the types that fit its hands:
power fits both, precision, touch and push one hand, flat two.

The pads are in ``grip.body.base.FINGERS`` order (thumb, index, middle, ring, little).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PALM_CLEARANCE = 0.015  # m: a precision grasp's palm is at least this far from the surface
PAD_CLEARANCE = 0.008  # m: pads a type keeps off the surface are pushed at least this far


@dataclass(frozen=True)
class GraspType:
    """One kind of grasp; see the module docstring. Tuples of 5 follow the finger order."""

    name: str
    reach: tuple[float, ...]  # (5,) weight of each pad's pull onto the surface
    palm_reach: float | None  # weight of the palm's pull (None: GraspConfig.palm_weight)
    clear: tuple[bool, ...]  # (5,) pads kept >= PAD_CLEARANCE from the surface, and required off it
    required: tuple[bool, ...]  # (5,) pads that must be within the contact threshold
    min_others: int | None  # at least this many non-thumb pads in contact (None: GraspConfig.min_fingers)
    palm_gap: float | None  # palm-to-surface distance at placement (None: GraspConfig.palm_gap)
    max_flexion: float | None  # rad, upper bound of every finger joint's flexion (None: the body's limit)
    preshape: tuple[float, ...] | None  # (5,) extra flexion of each finger in the start pose
    palm_contact: bool | None  # True: the palm must touch; False: it must not (pushed PALM_CLEARANCE off); None
    placement: str = "palm"  # "palm": the palm faces a surface point; "pinch": thumb and fingers on opposite sides
    squeeze: float | None = None  # m the pads aim into the surface (None: GraspConfig.squeeze)
    cage: bool = True  # the pads are pulled below the centre of mass (GraspConfig.cage_weight)
    hands: tuple[int, ...] = (1, 2)  # the jobs it is drawn for: one-handed, two-handed
    motion: str = "carry"  # "carry": held and lifted; "touch": the object stays; "push": it slides on the table

    @property
    def holds(self) -> bool:
        """Whether its grasps hold the object up (a carry): only those go through the physics gates."""
        return self.motion == "carry"

    def others(self, min_fingers: int) -> int:
        """Non-thumb pads it needs in contact, given ``GraspConfig.min_fingers``."""
        return min_fingers if self.min_others is None else self.min_others

    def contact_ok(self, pads: np.ndarray, palm: np.ndarray, min_fingers: int = 2) -> np.ndarray:
        """(..., 5) pad contacts, (...,) palm contact -> (...,) bool: the contacts this type requires
        (``min_fingers``: ``GraspConfig.min_fingers``, the count of a type that sets none)."""
        pads = np.asarray(pads, dtype=bool)
        palm = np.asarray(palm, dtype=bool)
        ok = pads[..., np.asarray(self.required)].all(-1)
        ok &= pads[..., 1:].sum(-1) >= self.others(min_fingers)
        ok &= ~pads[..., np.asarray(self.clear)].any(-1)
        if self.palm_contact is not None:
            ok &= palm == self.palm_contact
        return ok

    def describe(self, min_fingers: int = 2) -> str:
        """The contacts it requires, in words (for the dataset card)."""
        names = ("thumb", "index", "middle", "ring", "little")
        need = [n for n, r in zip(names, self.required, strict=True) if r]
        off = [n for n, c in zip(names, self.clear, strict=True) if c]
        text = " + ".join(need) if need else "no pad in particular"
        if self.others(min_fingers):
            text += f", >= {self.others(min_fingers)} fingers besides the thumb"
        if off:
            text += f"; {', '.join(off)} off the surface"
        if self.palm_contact is not None:
            text += "; palm on the surface" if self.palm_contact else "; palm off the surface"
        if self.max_flexion is not None:
            text += f"; finger flexion <= {self.max_flexion:g} rad"
        return text


POWER = GraspType(
    name="power",
    reach=(1.0,) * 5,
    palm_reach=None,
    clear=(False,) * 5,
    required=(True, False, False, False, False),
    min_others=None,
    palm_gap=None,
    max_flexion=None,
    preshape=None,
    palm_contact=None,
)
PRECISION = GraspType(
    name="precision",
    reach=(1.0, 1.0, 0.3, 0.0, 0.0),
    palm_reach=0.0,
    clear=(False, False, False, True, True),
    required=(True, True, False, False, False),
    min_others=1,
    palm_gap=0.035,
    max_flexion=None,
    preshape=(-0.2, -0.3, -0.3, 0.6, 0.6),  # index and middle open: 7 cm from the thumb pad
    palm_contact=False,
    placement="pinch",
    squeeze=0.001,
    cage=False,
    hands=(1,),
)
FLAT = GraspType(
    name="flat",
    reach=(0.0, 1.0, 1.0, 1.0, 1.0),
    palm_reach=1.0,
    clear=(False,) * 5,
    required=(False, False, False, False, False),
    min_others=3,
    palm_gap=None,
    max_flexion=0.35,
    preshape=(0.0, -0.15, -0.15, -0.15, -0.15),
    palm_contact=True,
    hands=(2,),
)
TOUCH = GraspType(
    name="touch",
    reach=(0.0, 1.0, 0.0, 0.0, 0.0),
    palm_reach=0.0,
    clear=(True, False, True, True, True),
    required=(False, True, False, False, False),
    min_others=1,
    palm_gap=None,
    max_flexion=None,
    preshape=(0.5, -0.2, 0.9, 0.9, 0.9),  # a pointing hand: the index straight, the others curled
    palm_contact=False,
    placement="touch",
    squeeze=0.0,
    cage=False,
    hands=(1,),
    motion="touch",
)
PUSH = GraspType(
    name="push",
    reach=(0.0, 1.0, 1.0, 1.0, 1.0),
    palm_reach=1.0,
    clear=(False,) * 5,
    required=(False,) * 5,
    min_others=2,
    palm_gap=None,
    max_flexion=0.35,
    preshape=(0.0, -0.15, -0.15, -0.15, -0.15),
    palm_contact=True,
    placement="side",
    squeeze=0.0,
    cage=False,
    hands=(1,),
    motion="push",
)
GRASP_TYPES: dict[str, GraspType] = {t.name: t for t in (POWER, PRECISION, FLAT, TOUCH, PUSH)}


def grasp_type(name: str) -> GraspType:
    """The grasp type called ``name``; ``ValueError`` listing the known ones."""
    if name not in GRASP_TYPES:
        raise ValueError(f"unknown grasp type {name!r}: choose one of {', '.join(GRASP_TYPES)}")
    return GRASP_TYPES[name]


def draw_type(shares: dict[str, float], hands: int, rng: np.random.Generator) -> str:
    """A type name for a job with ``hands`` hands, drawn by ``shares`` among the types that fit it (power
    when none of the shared types does)."""
    fitting = {k: v for k, v in shares.items() if v > 0 and hands in grasp_type(k).hands}
    if not fitting:
        return POWER.name
    names = sorted(fitting)
    weights = np.array([fitting[k] for k in names], dtype=np.float64)
    return names[int(rng.choice(len(names), p=weights / weights.sum()))]


def measured_type(pads: np.ndarray, palm: np.ndarray, flexion: np.ndarray) -> str:
    """The type one grasp's contacts show: (5,) pad contacts, palm contact, (15,) finger flexions (rad).

    The first of flat, precision, power, touch whose contact requirements hold (flexion bound included);
    "other" when none does.
    """
    for kind in (FLAT, PRECISION, POWER, TOUCH):
        if kind.max_flexion is not None and float(np.max(flexion[3:])) > kind.max_flexion + 1e-6:
            continue
        if kind.contact_ok(pads, palm):
            return kind.name
    return "other"
