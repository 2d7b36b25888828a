"""Quality of hand-object interaction without ground-truth hands: what a real dataset can be measured by.

- ``label_agreement``: against the dataset's own contact labels, the share of labelled frames where the
  hand touches (within ``contact_ratio_threshold``, 5 mm) and the share of unlabelled frames where it touches
  anyway;
- ``unheld_motion``: frames where the object moves although no hand touches it, and how far it travels on
  them (an object that moves by itself means the hands are missing a contact);
- ``contact_slip``: how far the hand's contact points slide over the object's surface between consecutive
  frames of a grasp, in the object's frame (a held object does not slide through the fingers; a hand that
  only brushes past while reaching is not in a grasp).

Hands are ordered (left, right); inputs in metres, outputs in mm, cm and shares.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from grip.metrics.config import DEFAULT_CONFIG, MetricConfig

MOVING = 0.001  # m per frame: the object's lowest speed that counts as moving (3 cm/s at 30 fps)


class LabelAgreement(NamedTuple):
    """Per hand (2,): share of labelled frames touching, share of unlabelled frames touching (NaN: no such frame)."""

    labelled_touching: np.ndarray
    unlabelled_touching: np.ndarray


class UnheldMotion(NamedTuple):
    """Frames where the object moves with no hand touching it, and the distance it travels on them (cm)."""

    frames: int
    travel_cm: float


def label_agreement(touching: np.ndarray, labels: np.ndarray) -> LabelAgreement:
    """(T, 2) bool touching and (T, 2) bool contact labels -> ``LabelAgreement``."""
    touching, labels = np.asarray(touching, dtype=bool), np.asarray(labels, dtype=bool)
    if touching.shape != labels.shape or touching.ndim != 2:
        raise ValueError(f"touching and labels must both be (T, 2), got {touching.shape} and {labels.shape}")
    return LabelAgreement(_share(touching, labels), _share(touching, ~labels))


def unheld_motion(points: np.ndarray, touching_any: np.ndarray, moving: float = MOVING) -> UnheldMotion:
    """(T, P, 3) object points in the world (e.g. its hull vertices posed), (T,) bool any hand touching.

    A step t -> t + 1 counts when neither frame has a touching hand and some point moves more than
    ``moving``; its travel is the largest point displacement of that step.
    """
    points, touching_any = np.asarray(points, dtype=np.float64), np.asarray(touching_any, dtype=bool)
    if points.ndim != 3 or points.shape[-1] != 3 or len(points) != len(touching_any):
        raise ValueError(f"points must be (T, P, 3) and touching (T,), got {points.shape} and {touching_any.shape}")
    if len(points) < 2:
        return UnheldMotion(0, 0.0)
    step = np.linalg.norm(np.diff(points, axis=0), axis=-1).max(axis=1)  # (T - 1,)
    free = ~touching_any[:-1] & ~touching_any[1:]
    counted = free & (step > moving)
    return UnheldMotion(int(counted.sum()), float(step[counted].sum() * 100))


def contact_slip(
    local: np.ndarray, sd: np.ndarray, grasp: np.ndarray | None = None, config: MetricConfig = DEFAULT_CONFIG
) -> np.ndarray:
    """(2,) mean slide (mm per frame) of each hand's contact points over the object during its grasps.

    ``local``: (T, 2, V, 3) hand vertices in the object's frame; ``sd``: (T, 2, V) their signed distances;
    ``grasp``: optional (T, 2) bool, the frames each hand should hold the object (default: all). For each
    pair of consecutive grasp frames, the vertices within ``contact_threshold`` of the surface on both frames
    are the contact points; their mean displacement in the object's frame is that pair's slip. NaN for a
    hand with no such pair.
    """
    local, sd = np.asarray(local, dtype=np.float64), np.asarray(sd, dtype=np.float64)
    if local.shape[:3] != sd.shape or local.shape[1] != 2:
        raise ValueError(f"local must be (T, 2, V, 3) and sd (T, 2, V), got {local.shape} and {sd.shape}")
    grasp = np.ones(sd.shape[:2], bool) if grasp is None else np.asarray(grasp, dtype=bool)
    near = (np.abs(sd) <= config.contact_threshold) & grasp[:, :, None]  # (T, 2, V)
    both = near[:-1] & near[1:]  # (T - 1, 2, V)
    moved = np.linalg.norm(np.diff(local, axis=0), axis=-1)  # (T - 1, 2, V)
    out = np.full(2, np.nan)
    for h in range(2):
        counts = both[:, h].sum(axis=1)
        pairs = counts > 0
        if pairs.any():
            per_pair = (moved[:, h] * both[:, h]).sum(axis=1)[pairs] / counts[pairs]
            out[h] = float(per_pair.mean() * 1000)
    return out


def _share(flags: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(2,) share of True ``flags`` over each column's ``mask`` frames; NaN where the mask is empty."""
    counts = mask.sum(axis=0)
    hits = (flags & mask).sum(axis=0)
    return np.where(counts > 0, hits / np.maximum(counts, 1), np.nan)
