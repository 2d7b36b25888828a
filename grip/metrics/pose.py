"""Hand-pose metrics on arrays: vertex/joint errors, contact consistency, smoothness, grasp/release timing.

Inputs are metres (positions), signed distances in metres (negative inside the object), booleans per
frame and hand; hands are ordered (left, right) on axis 1. Results are per hand, shape (2,), in mm,
mm/s, mm/s^2, mm/s^3 or frames.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.optimize import linear_sum_assignment

from grip.metrics.config import DEFAULT_CONFIG, MetricConfig

MM = 1000.0


def _points(x: np.ndarray) -> np.ndarray:
    """A float64 (T, 2, N, 3) array, or ValueError."""
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 4 or x.shape[1] != 2 or x.shape[3] != 3:
        raise ValueError(f"expected (T, 2, N, 3) points, got {x.shape}")
    return x


def _pair(pred: np.ndarray, gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both as float64 (T, 2, N, 3) arrays of the same shape, or ValueError."""
    pred, gt = _points(pred), _points(gt)
    if pred.shape != gt.shape:
        raise ValueError(f"prediction {pred.shape} and ground truth {gt.shape} differ in shape")
    return pred, gt


def _mean_per_hand(values: np.ndarray) -> np.ndarray:
    """(T, 2, ...) -> (2,) mean over every axis but the hand axis."""
    return np.moveaxis(values, 1, 0).reshape(2, -1).mean(axis=1)


def mpvpe(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Mean per-vertex position error (2,) in mm of hand vertices (T, 2, V, 3) in metres."""
    pred, gt = _pair(pred, gt)
    return MM * _mean_per_hand(np.linalg.norm(pred - gt, axis=-1))


def mpjpe(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Mean per-joint position error (2,) in mm of joints (T, 2, J, 3), J = 16 = wrist then 15 finger joints.

    The wrist (index 0) is excluded: only the finger joints are scored.
    """
    pred, gt = _pair(pred, gt)
    if pred.shape[2] < 2:
        raise ValueError(f"joints must be the wrist then finger joints, got {pred.shape[2]} joints")
    return mpvpe(pred[:, :, 1:], gt[:, :, 1:])


class ContactConsistency(NamedTuple):
    """Vertex error on ground-truth contact vertices: ``error`` (2,) mm, NaN where a hand has none;
    ``n_contact`` (2,) int, the number of (frame, vertex) contacts averaged over (to weight means)."""

    error: np.ndarray
    n_contact: np.ndarray


def contact_consistency(
    pred: np.ndarray, gt: np.ndarray, gt_signed_distance: np.ndarray, config: MetricConfig = DEFAULT_CONFIG
) -> ContactConsistency:
    """CC: the mean vertex error (mm) over the frames and vertices in contact in the ground truth.

    Args:
        pred, gt: (T, 2, V, 3) hand vertices in metres.
        gt_signed_distance: (T, 2, V) ground-truth signed distances to the object (m, negative inside);
            a vertex is in contact where it is < ``config.contact_threshold``.
    Returns:
        ``ContactConsistency(error (2,) mm, n_contact (2,))``; ``error`` is NaN for a hand with no contact vertex.
    """
    pred, gt = _pair(pred, gt)
    sd = np.asarray(gt_signed_distance, dtype=np.float64)
    if sd.shape != pred.shape[:3]:
        raise ValueError(f"signed distances {sd.shape} do not match vertices {pred.shape[:3]}")
    contact = np.moveaxis(sd < config.contact_threshold, 1, 0).reshape(2, -1)
    error = np.moveaxis(np.linalg.norm(pred - gt, axis=-1), 1, 0).reshape(2, -1)
    count = contact.sum(axis=1)
    total = np.where(contact, error, 0.0).sum(axis=1)
    mean = np.divide(MM * total, count, out=np.full(2, np.nan), where=count > 0)
    return ContactConsistency(mean, count)


def _derivative(positions: np.ndarray, order: int, fps: float) -> np.ndarray:
    """(T, 2, N, 3) -> (T - order, 2, N, 3) finite-difference derivative of ``order`` in m/s^order."""
    if positions.shape[0] <= order:
        raise ValueError(f"an order-{order} derivative needs more than {order} frames, got {positions.shape[0]}")
    if fps <= 0:
        raise ValueError(f"fps must be positive, got {fps}")
    return np.diff(positions, n=order, axis=0) * fps**order


def velocity_error(pred: np.ndarray, gt: np.ndarray, fps: float) -> np.ndarray:
    """(2,) mean norm (mm/s) of the difference of predicted and ground-truth velocities of (T, 2, N, 3) points."""
    pred, gt = _pair(pred, gt)
    return MM * _mean_per_hand(np.linalg.norm(_derivative(pred, 1, fps) - _derivative(gt, 1, fps), axis=-1))


def acceleration_error(pred: np.ndarray, gt: np.ndarray, fps: float) -> np.ndarray:
    """(2,) mean norm (mm/s^2) of the difference of second differences of (T, 2, N, 3) points."""
    pred, gt = _pair(pred, gt)
    return MM * _mean_per_hand(np.linalg.norm(_derivative(pred, 2, fps) - _derivative(gt, 2, fps), axis=-1))


def jitter(positions: np.ndarray, fps: float) -> np.ndarray:
    """(2,) mean norm (mm/s^3) of the third difference (jerk) of predicted (T, 2, N, 3) points; T >= 4."""
    return MM * _mean_per_hand(np.linalg.norm(_derivative(_points(positions), 3, fps), axis=-1))


def finger_steps(fingers: np.ndarray) -> np.ndarray:
    """(T, 2, 15, 3, 3) finger rotations -> (T - 1, 2) degrees: per hand, the largest rotation of one finger joint
    from each frame to the next (what a viewer sees as flicker when it is large)."""
    fingers = np.asarray(fingers, dtype=np.float64)
    relative = np.einsum("thjab,thjac->thjbc", fingers[:-1], fingers[1:])  # R_t^T R_(t+1)
    cosine = np.clip((np.trace(relative, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    return np.degrees(np.arccos(cosine)).max(axis=-1) if len(relative) else np.zeros((0, 2))


def contact_runs(contact: np.ndarray, min_run_length: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Runs of True in a (T,) boolean: (R,) start frames and (R,) end frames (exclusive), runs >= min_run_length."""
    padded = np.concatenate([[False], np.asarray(contact, dtype=bool), [False]])
    change = np.flatnonzero(padded[1:] != padded[:-1])
    starts, ends = change[0::2], change[1::2]
    keep = ends - starts >= min_run_length
    return starts[keep], ends[keep]


def contact_events(contact: np.ndarray, min_run_length: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Grasp onsets (first frame in contact) and releases (first frame out of contact) of a (T,) boolean.

    Runs shorter than ``min_run_length`` are ignored. A run already in contact at frame 0 has no observed
    onset and one still in contact at the last frame no observed release: those are not events.
    """
    starts, ends = contact_runs(contact, min_run_length)
    return starts[starts > 0], ends[ends < len(contact)]


def _match_events(truth: np.ndarray, pred: np.ndarray, window: int) -> tuple[np.ndarray, int, int]:
    """One-to-one matching of event frames, minimal total |difference|, pairs further apart than ``window`` dropped.

    Returns the (M,) absolute frame differences of the matched pairs, the number of unmatched ground-truth
    events (missed) and of unmatched predicted events (extra).
    """
    if truth.size == 0 or pred.size == 0:
        return np.zeros(0), int(truth.size), int(pred.size)
    gap = np.abs(truth[:, None] - pred[None, :]).astype(np.float64)
    big = (window + 1.0) * (truth.size + pred.size + 1)  # any in-window match beats any out-of-window one
    rows, cols = linear_sum_assignment(np.where(gap <= window, gap, big))
    kept = gap[rows, cols] <= window
    return gap[rows, cols][kept], int(truth.size - kept.sum()), int(pred.size - kept.sum())


@dataclass(frozen=True)
class TimingError:
    """Grasp/release timing per hand, all (2,).

    ``grasp_error`` / ``release_error``: mean absolute frame difference of matched events (NaN when none
    matched); ``n_*``: ground-truth events; ``missed_*``: ground-truth events with no predicted one within
    the window; ``extra_*``: predicted events matched to no ground-truth one.
    """

    grasp_error: np.ndarray
    release_error: np.ndarray
    n_grasps: np.ndarray
    missed_grasps: np.ndarray
    extra_grasps: np.ndarray
    n_releases: np.ndarray
    missed_releases: np.ndarray
    extra_releases: np.ndarray


def timing_error(
    pred_contact: np.ndarray, gt_contact: np.ndarray, config: MetricConfig = DEFAULT_CONFIG
) -> TimingError:
    """Grasp (onset) and release (offset) timing error in frames of per-frame contact booleans (T, 2).

    Events come from ``contact_events`` (runs shorter than ``config.min_run_length`` ignored); each hand's
    ground-truth events are matched one-to-one to predicted ones (minimal total frame difference, at most
    ``config.timing_window`` apart); unmatched ones are counted as missed / extra, never dropped silently.
    """
    pred, gt = np.asarray(pred_contact, dtype=bool), np.asarray(gt_contact, dtype=bool)
    if pred.shape != gt.shape or pred.ndim != 2 or pred.shape[1] != 2:
        raise ValueError(f"expected two (T, 2) boolean arrays, got {pred.shape} and {gt.shape}")
    fields: dict[str, list] = {name: [] for name in TimingError.__dataclass_fields__}
    for hand in range(2):
        truth = contact_events(gt[:, hand], config.min_run_length)
        guess = contact_events(pred[:, hand], config.min_run_length)
        for kind, t, p in (("grasp", truth[0], guess[0]), ("release", truth[1], guess[1])):
            gaps, missed, extra = _match_events(t, p, config.timing_window)
            fields[f"{kind}_error"].append(gaps.mean() if gaps.size else np.nan)
            fields[f"n_{kind}s"].append(t.size)
            fields[f"missed_{kind}s"].append(missed)
            fields[f"extra_{kind}s"].append(extra)
    return TimingError(**{name: np.array(values) for name, values in fields.items()})
