"""The shipped demo dataset (data/demo/, generic format): it validates, has the mix the demo promises,
and every sequence still passes the synth engine's own gates, read again from the shipped files."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from grip.data.adapters import get_adapter
from grip.synth.gates import check_sequence, grasping_hands, held_frames

DEMO = Path(__file__).resolve().parents[1] / "data" / "demo"


@pytest.fixture(scope="module")
def demo():
    adapter = get_adapter("generic")
    entries = adapter.list_sequences(DEMO)
    return [(entry, adapter.read(entry)) for entry in entries]


def test_the_demo_is_small_and_has_six_sequences_of_every_kind(demo, anny):
    size = sum(p.stat().st_size for p in DEMO.rglob("*") if p.is_file())
    assert size < 3 << 20
    assert len(demo) == 6
    assert Counter(e.split for e, _ in demo) == {"train": 4, "validation": 1, "test": 1}
    hands = Counter("+".join(("left", "right")[h] for h in grasping_hands(s, held_frames(s))) for _, s in demo)
    assert hands["left"] >= 1 and hands["right"] >= 1 and hands["left+right"] >= 1
    assert "box_large" in {e.object_id for e, _ in demo}  # a large object, held with both hands
    flat = anny.flat_hand().double().numpy()  # (2, 15, 3, 3)
    for entry, seq in demo:
        assert seq.fps == 30.0 and seq.n_frames > 100 and seq.hands_gt is not None and seq.contact is not None
        assert seq.body_model == "anny" and (DEMO / "meshes" / f"{entry.object_id}.ply").is_file()
        fingers = _finger_rotations(anny, seq)
        assert np.abs(fingers - flat).max() < 1e-5  # the input hands are flat: what the demo upgrades


def _finger_rotations(body, seq) -> np.ndarray:
    """(T, 2, 15, 3, 3) the input fingers of ``seq`` (its ``pose``)."""
    import torch

    rot = seq.joint_rotations(torch.float64)
    return body.get_fingers(rot).double().numpy()


# The two-handed carry of the large object and the test object by default (about 10 s each); the rest slow.
FAST = ("box_large", "random_009")
SEQUENCES = sorted(p.stem for p in DEMO.glob("*.npz"))


@pytest.mark.parametrize(
    "sequence_id", [s if s.startswith(FAST) else pytest.param(s, marks=pytest.mark.slow) for s in SEQUENCES]
)
def test_every_shipped_sequence_passes_the_engines_gates(demo, sequence_id):
    """Depth, volume and contact on every held frame, the rule and the hold on carried frames (the gates
    keep 1 of 8 carried frames as slack; the shipped files hold on 8 of 8, so one frame that reads otherwise
    on another CPU's float results does not flip the outcome)."""
    seq = next(s for e, s in demo if e.id == sequence_id)
    reading = check_sequence(seq, seq.object_mesh)
    assert reading.ok, reading.failures
    assert reading.depth_mm < 5.0 and reading.volume_cm3 < 1.0 and reading.carried_checked == 8
