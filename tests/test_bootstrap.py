"""The paired bootstrap against truths: shifts it must recover exactly, the table's own pooling, coverage."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from grip.evaluate.bootstrap import average_runs, difference_table, paired_bootstrap
from grip.evaluate.tables import aggregate


def results(values: list[float], frames: list[int], cc: list[float | None] | None = None) -> list[dict]:
    """Per-sequence results of one method: the same scores for both hands (CC with 3 contacts where given)."""
    cc = cc or [None] * len(values)
    out = []
    for i, (v, n, c) in enumerate(zip(values, frames, cc, strict=True)):
        hand = {"mpvpe_mm": v, "frames": n, "cc_mm": c, "cc_contacts": 0 if c is None else 3}
        out.append({"sequence": f"s{i}", "hands": {"right": hand, "left": dict(hand)}})
    return out


@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.tuples(st.floats(0.1, 50.0), st.integers(1, 500)), min_size=2, max_size=12),
    st.floats(-5.0, 5.0),
)
def test_a_constant_shift_is_recovered_exactly_with_a_zero_width_interval(rows, shift):
    values, frames = [v for v, _ in rows], [n for _, n in rows]
    a, b = results(values, frames), results([v + shift for v in values], frames)
    difference = paired_bootstrap(a, b, "right", "mpvpe_mm", "frames", draws=500)
    assert difference.value == pytest.approx(-shift, abs=1e-9)
    assert difference.low == pytest.approx(-shift, abs=1e-9) and difference.high == pytest.approx(-shift, abs=1e-9)


def test_the_point_estimate_is_the_difference_of_the_tables_pooled_values():
    rng = np.random.default_rng(0)
    frames = rng.integers(50, 300, 20).tolist()
    a, b = results(rng.uniform(3, 9, 20).tolist(), frames), results(rng.uniform(3, 9, 20).tolist(), frames)
    difference = paired_bootstrap(a, b, "left", "mpvpe_mm", "frames")
    pooled = aggregate(a)["hands"]["left"]["mpvpe_mm"] - aggregate(b)["hands"]["left"]["mpvpe_mm"]
    assert difference.value == pytest.approx(pooled, rel=1e-12)
    assert difference.low < difference.value < difference.high


def test_the_interval_covers_a_known_mean_difference_about_95_times_in_100():
    """Per-sequence differences drawn around a true mean of 1.0: the 95 % interval should hold it in most runs."""
    covered = 0
    for trial in range(100):
        rng = np.random.default_rng(trial)
        base = rng.uniform(4, 8, 25)
        a = results((base + 1.0 + rng.normal(0, 1.0, 25)).tolist(), [100] * 25)
        difference = paired_bootstrap(a, results(base.tolist(), [100] * 25), "right", "mpvpe_mm", "frames", draws=2000)
        covered += difference.low <= 1.0 <= difference.high
    assert 85 <= covered <= 100  # percentile intervals of 25 samples run a little narrow


def test_missing_scores_and_mismatched_sequences():
    a = results([1.0, 2.0], [10, 10], cc=[None, None])
    assert paired_bootstrap(a, a, "right", "cc_mm", "cc_contacts") is None
    with pytest.raises(ValueError, match="same sequences"):
        paired_bootstrap(a, a[::-1], "right", "mpvpe_mm", "frames")
    table = difference_table({"A": a, "B": a}, [("A - B", "A", "B")])
    assert "| A - B | +0.00 [+0.00, +0.00] | - |" in table


def test_averaging_seeds_averages_each_sequences_scores_and_refuses_mismatches():
    a = results([2.0, 4.0], [10, 30], cc=[1.0, None])
    b = results([4.0, 8.0], [10, 30], cc=[3.0, None])
    mean = average_runs([a, b])
    assert [r["hands"]["right"]["mpvpe_mm"] for r in mean] == [3.0, 6.0]
    assert mean[0]["hands"]["left"]["cc_mm"] == 2.0 and mean[1]["hands"]["left"]["cc_mm"] is None
    assert paired_bootstrap(mean, a, "right", "mpvpe_mm", "frames").value == pytest.approx((3 * 10 + 6 * 30) / 40 - 3.5)
    with pytest.raises(ValueError, match="same sequences"):
        average_runs([a, b[::-1]])
    with pytest.raises(ValueError, match="disagree on 'frames'"):
        average_runs([a, results([2.0, 4.0], [10, 31], cc=[1.0, None])])
