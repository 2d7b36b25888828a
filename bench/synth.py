"""Synthetic-engine throughput: frames of finished sequences per second, cold object caches.

Generates a fresh set (quick: 6 sequences over 6 objects; full: 40 over 20) with 2 workers into a
temporary folder, with an empty grip cache (mesh cleaning, distance grids and V-HACD all computed,
as for a new dataset; Anny's own cache is kept). Reports the rate and what was generated: the
acceptance rate of grasp candidates, the accepted grasps' mean exact penetration volume, the share
of candidates past the volume gate that have thumb + 2 fingers in contact, and the 1 s hold share
over the checked carried frames.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from grip.paths import cache_dir


def _config(quick: bool):
    from grip.synth.config import SynthConfig

    small = ("random_001", "random_004", "duck", "box_large", "random_010", "toy_cylinder")
    objects = small if quick else small + tuple(f"random_{i:03d}" for i in range(20, 34))
    return SynthConfig(
        name="bench",
        seed=11,
        sequences=6 if quick else 40,
        subjects=3,
        objects=objects,
        test_objects=(),
        validation_objects=(),
        workers=2,
    )


def run(quick: bool = False) -> dict:
    for key, sub in (("ANNY_CACHE_DIR", "anny"), ("WARP_CACHE_PATH", "warp")):
        os.environ.setdefault(key, str(cache_dir() / sub))
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["GRIP_CACHE_DIR"] = str(Path(tmp) / "cache")
        from grip.synth.engine import generate

        card = generate(_config(quick), Path(tmp) / "out", progress=True)
    gates = card["gates"]
    return {
        "benchmark": "synth",
        "quick": quick,
        "sequences": card["sequences"],
        "failed": len(card["failed_sequences"]),
        "frames": card["frames"],
        "seconds": card["generation_seconds"],
        "frames_per_s": card["frames_per_second_generated"],
        "acceptance_rate": gates["acceptance_rate"],
        "mean_penetration_cm3": gates["accepted_volume_cm3"].get("mean"),
        "median_penetration_cm3": gates["accepted_volume_cm3"].get("median"),
        "contact_ok_share": gates["contact_ok_share"],
        "carried_hold_share": card["carried_physics"]["hold_share"],
        "carried_checked_frames": card["carried_physics"]["checked_frames"],
    }
