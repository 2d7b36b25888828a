"""Synthetic-engine throughput and reach: frames of finished sequences per second, cold object caches.

Three runs of the engine, each into a fresh temporary folder with an empty grip cache (mesh cleaning, distance
grids and V-HACD all computed, as for a new dataset; Anny's own cache is kept), 2 workers:

1. today's engine on a plan over catalogue objects (quick: 10 objects, one sequence each; full: 40 over 20);
2. the same plan with the engine of ``BASELINE`` (the issue's reference commit), checked out in a temporary git
   worktree and run in its own process: ``baseline_frames_per_s`` is measured in the same run, on the same
   machine load, never copied from an older table;
3. today's engine on the same plan with every object replaced by one of ``everyday_shapes`` (cylinders,
   boxes, thin plates, handles, spheres of everyday sizes, written by this module as own meshes; same job
   indices, so the same subjects, hands and motion draws): ``written_share_new_objects`` against
   ``written_share``, and the candidate acceptance of both.

Reported: the rate (and the ratio to the baseline), the acceptance rate of grasp candidates, the accepted
grasps' mean exact penetration volume, the share of candidates past the volume gate that have thumb + 2
fingers in contact, the 1 s hold share over the checked carried frames, and ``grasp_types``: written sequences
per grasp type (the plan is the baseline's, which has no grasp types, so every job is a power grasp).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from grip.paths import cache_dir

BASELINE = "a2ad0d6"
CATALOGUE_QUICK = ("random_001", "random_004", "duck", "box_large", "random_010", "toy_cylinder")
CATALOGUE_QUICK += ("random_020", "jenga", "random_031", "box_small")
GATES = ("candidates", "passed_depth", "passed_volume", "passed_contact", "passed_rule", "passed_hold")


def everyday_shapes(folder: Path) -> dict[str, Path]:
    """Ten everyday objects outside the catalogue as mesh files in ``folder`` (STL, millimetres): a can, a
    bottle, a cereal box, a bar of soap, a dinner plate (thin), a book, a ball, an orange, a coffee mug (a
    cylinder and a torus handle, two overlapping parts the cleaning unites) and a pan with a long handle."""
    import trimesh

    def mug() -> trimesh.Trimesh:
        body = trimesh.creation.cylinder(radius=0.04, height=0.10, sections=48)
        handle = trimesh.creation.torus(major_radius=0.03, minor_radius=0.007)
        handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
        handle.apply_translation([0.055, 0.0, 0.0])
        return trimesh.util.concatenate([body, handle])

    def pan() -> trimesh.Trimesh:
        bowl = trimesh.creation.cylinder(radius=0.09, height=0.04, sections=48)
        handle = trimesh.creation.box(extents=(0.16, 0.025, 0.015))
        handle.apply_translation([0.16, 0.0, 0.01])
        return trimesh.util.concatenate([bowl, handle])

    shapes = {
        "can": trimesh.creation.cylinder(radius=0.033, height=0.12, sections=48),
        "bottle": trimesh.creation.cylinder(radius=0.035, height=0.22, sections=48),
        "cereal_box": trimesh.creation.box(extents=(0.19, 0.07, 0.28)),
        "soap": trimesh.creation.box(extents=(0.09, 0.06, 0.03)),
        "plate": trimesh.creation.cylinder(radius=0.11, height=0.015, sections=64),
        "book": trimesh.creation.box(extents=(0.24, 0.17, 0.03)),
        "ball": trimesh.creation.icosphere(subdivisions=3, radius=0.045),
        "orange": trimesh.creation.icosphere(subdivisions=3, radius=0.037),
        "coffee_mug": mug(),
        "pan": pan(),
    }
    folder.mkdir(parents=True, exist_ok=True)
    out = {}
    for name, mesh in shapes.items():
        mesh.apply_translation([0.0, 0.0, -mesh.bounds[0][2]])  # resting on z = 0
        mesh.apply_scale(1000.0)  # millimetres, as CAD exports come
        out[name] = folder / f"{name}.stl"
        mesh.export(out[name])
    return out


def _plan(quick: bool) -> dict:
    """The plan's settings (the keys the baseline's config knows too): one (quick) or two sequences per object."""
    catalogue = CATALOGUE_QUICK if quick else CATALOGUE_QUICK + tuple(f"random_{i:03d}" for i in range(40, 50))
    return {
        "name": "bench",
        "seed": 11,
        "sequences": len(catalogue) if quick else 2 * len(catalogue),
        "subjects": 3,
        "objects": list(catalogue),
        "test_objects": [],
        "validation_objects": [],
        "workers": 2,
    }


def _generate(config, out: Path) -> dict:
    """The dataset card of one cold run of today's engine."""
    os.environ["GRIP_CACHE_DIR"] = str(out / "cache")
    from grip.synth.engine import generate

    return generate(config, out / "out", progress=True)


def _baseline(plan: dict, tmp: Path) -> dict:
    """The card of ``BASELINE``'s engine on ``config`` (catalogue objects only), in its own worktree and process."""
    root = Path(__file__).resolve().parents[1]
    tree = tmp / "baseline"
    subprocess.run(["git", "-C", str(root), "worktree", "add", "--detach", str(tree), BASELINE], check=True)
    try:
        script = (
            "import json, sys\n"
            "from grip.synth.engine import SynthConfig, generate\n"  # the baseline's home of both
            "config = SynthConfig.from_dict(json.loads(sys.argv[1]))\n"
            "generate(config, sys.argv[2], progress=True)\n"
        )
        env = os.environ | {"PYTHONPATH": str(tree), "GRIP_CACHE_DIR": str(tmp / "baseline_cache")}
        out = tmp / "baseline_out"
        subprocess.run([sys.executable, "-c", script, json.dumps(plan), str(out)], check=True, env=env, cwd=tree)
        return json.loads((out / "card.json").read_text())
    finally:
        subprocess.run(["git", "-C", str(root), "worktree", "remove", "--force", str(tree)], check=False)


def _written_share(card: dict) -> float | None:
    planned = sum(v["planned"] for v in card["per_object"].values())
    return sum(v["written"] for v in card["per_object"].values()) / planned if planned else None


def run(quick: bool = False) -> dict:
    from grip.synth.config import SynthConfig

    for key, sub in (("ANNY_CACHE_DIR", "anny"), ("WARP_CACHE_PATH", "warp")):
        os.environ.setdefault(key, str(cache_dir() / sub))
    with tempfile.TemporaryDirectory() as name:
        tmp = Path(name)
        plan = _plan(quick)
        card = _generate(SynthConfig.from_dict(plan), tmp / "catalogue")
        base = _baseline(plan, tmp)
        shapes = everyday_shapes(tmp / "shapes")
        own = [{"mesh": str(path), "units": "mm", "label": label} for label, path in shapes.items()]
        new = _generate(SynthConfig.from_dict(plan | {"objects": [], "own_objects": own}), tmp / "new")
    gates, new_gates = card["gates"], new["gates"]
    return {
        "benchmark": "synth",
        "quick": quick,
        "sequences": card["sequences"],
        "failed": len(card["failed_sequences"]),
        "frames": card["frames"],
        "seconds": card["generation_seconds"],
        "frames_per_s": card["frames_per_second_generated"],
        "baseline_commit": BASELINE,
        "baseline_frames_per_s": base["frames_per_second_generated"],
        "baseline_sequences": base["sequences"],
        "baseline_frames": base["frames"],
        "baseline_seconds": base["generation_seconds"],
        "speedup": round(card["frames_per_second_generated"] / base["frames_per_second_generated"], 3)
        if base["frames_per_second_generated"]
        else None,
        "acceptance_rate": gates["acceptance_rate"],
        "grasp_types": {k: v["written"] for k, v in card["grasp_types"].items()},
        "mean_penetration_cm3": gates["accepted_volume_cm3"].get("mean"),
        "median_penetration_cm3": gates["accepted_volume_cm3"].get("median"),
        "contact_ok_share": gates["contact_ok_share"],
        "carried_hold_share": card["carried_physics"]["hold_share"],
        "carried_checked_frames": card["carried_physics"]["checked_frames"],
        "written_share": _written_share(card),
        "written_share_new_objects": _written_share(new),
        "acceptance_rate_new_objects": new_gates["acceptance_rate"],
        "catalogue_gates": {k: gates[k] for k in GATES},
        "new_objects_gates": {k: new_gates[k] for k in GATES},
        "new_objects_rejected_by": new["written_gates"]["rejected_by"],
        "frames_per_s_new_objects": new["frames_per_second_generated"],
        "unusable_new_objects": new["unusable_objects"],
        "new_objects_written_planned_accepted_candidates": {
            k: [v["written"], v["planned"], v["accepted"], v["candidates"]] for k, v in new["per_object"].items()
        },
    }
