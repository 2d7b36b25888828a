"""Paired bootstrap over test sequences: how sure is a difference between two methods' pooled scores?

Both methods were scored on the same sequences, so a draw resamples SEQUENCES (with replacement) and
pools each method's per-sequence values over the same draw with the table's weights (``HAND_WEIGHTS``:
frames for vertex errors, contacts for CC). The difference A - B of the full sample is the point
estimate; the 2.5 and 97.5 percentiles of the drawn differences are its 95 % interval. An interval
that holds 0 means 25 sequences cannot tell the two apart (a single training seed adds its own spread,
which this does not measure).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

DRAWS = 10_000
DIFFERENCE_COLUMNS = [("MPVPE (mm)", "mpvpe_mm", "frames"), ("CC (mm)", "cc_mm", "cc_contacts")]


@dataclass(frozen=True)
class Difference:
    """A - B of a pooled score (lower is better for errors) and its 95 % interval."""

    value: float
    low: float
    high: float

    def cell(self, fmt: str = "{:+.2f}") -> str:
        return f"{fmt.format(self.value)} [{fmt.format(self.low)}, {fmt.format(self.high)}]"


def _values(results: list[dict[str, Any]], side: str, key: str, weight: str) -> tuple[np.ndarray, np.ndarray]:
    """(n,) values and weights of ``key`` of one hand over sequences (missing: weight 0)."""
    values, weights = np.zeros(len(results)), np.zeros(len(results))
    for i, result in enumerate(results):
        hand = result["hands"][side]
        value = hand.get(key)
        if value is not None and np.isfinite(value) and hand.get(weight):
            values[i], weights[i] = value, hand[weight]
    return values, weights


def paired_bootstrap(
    a: list[dict[str, Any]],
    b: list[dict[str, Any]],
    side: str,
    key: str,
    weight: str,
    draws: int = DRAWS,
    seed: int = 0,
) -> Difference | None:
    """A - B of the pooled ``key`` of hand ``side`` (weighted by ``weight``) over per-sequence results of the
    same sequences, with a paired bootstrap interval; None where either method has no value."""
    ids_a, ids_b = [r["sequence"] for r in a], [r["sequence"] for r in b]
    if ids_a != ids_b:
        raise ValueError("a paired bootstrap needs both methods' results on the same sequences, in order")
    (va, wa), (vb, wb) = _values(a, side, key, weight), _values(b, side, key, weight)
    if not wa.sum() or not wb.sum():
        return None
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, len(a), size=(draws, len(a)))
    counts = np.zeros((draws, len(a)))
    np.add.at(counts, (np.arange(draws)[:, None], picks), 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        pooled_a = (counts * wa * va).sum(1) / (counts * wa).sum(1)
        pooled_b = (counts * wb * vb).sum(1) / (counts * wb).sum(1)
    drawn = pooled_a - pooled_b
    drawn = drawn[np.isfinite(drawn)]  # draws without any sequence that has the score
    value = float((wa * va).sum() / wa.sum() - (wb * vb).sum() / wb.sum())
    low, high = np.percentile(drawn, [2.5, 97.5])
    return Difference(value, float(low), float(high))


def average_runs(runs: list[list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """Per-sequence results of one method trained with several seeds -> one list whose per-hand scores are
    the seeds' means (None where a seed has none); counts (the weights) are the first run's, and must agree
    (they come from the ground truth)."""
    if not runs:
        raise ValueError("average_runs needs at least one run")
    first = runs[0]
    for run in runs[1:]:
        if [r["sequence"] for r in run] != [r["sequence"] for r in first]:
            raise ValueError("the runs to average must hold the same sequences, in order")
    out = []
    for i, result in enumerate(first):
        hands = {}
        for side, hand in result["hands"].items():
            merged = dict(hand)
            for _, key, weight in DIFFERENCE_COLUMNS:
                values = [run[i]["hands"][side].get(key) for run in runs]
                if any(run[i]["hands"][side].get(weight) != hand.get(weight) for run in runs):
                    raise ValueError(f"{result['sequence']} {side}: the runs disagree on '{weight}'")
                merged[key] = None if any(v is None for v in values) else float(np.mean(values))
            hands[side] = merged
        out.append({"sequence": result["sequence"], "hands": hands})
    return out


def difference_table(per_sequence: dict[str, list[dict[str, Any]]], pairs: list[tuple[str, str, str]]) -> str:
    """Markdown: one line per (label, A, B) pair, each column's A - B [95 % interval] for right / left."""
    header = [
        "A - B",
        *[f"{name} right" for name, _, _ in DIFFERENCE_COLUMNS],
        *[f"{name} left" for name, _, _ in DIFFERENCE_COLUMNS],
    ]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for label, a, b in pairs:
        cells = []
        for side in ("right", "left"):
            for _, key, weight in DIFFERENCE_COLUMNS:
                difference = paired_bootstrap(per_sequence[a], per_sequence[b], side, key, weight)
                cells.append("-" if difference is None else difference.cell())
        lines.append("| " + " | ".join([label, *cells]) + " |")
    return "\n".join(lines)
