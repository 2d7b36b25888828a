"""Why does ground truth fail the old physics reading? Frame by frame, with a table of causes and a contact sheet.

The old reading (grip before the calibration): every third contact frame, rigid static hands, the object 0.2 kg,
friction 1, simulated in world coordinates, nothing but the hands static. Each ground-truth frame it fails (under
the 5-step rule, and separately under the 1 s hold) is given the first cause that explains it:

1. ``rests on its support``: the object is on its table (a supported frame, ``grip.physics.frames``), which the
   old check left out; the column "passes with the support" reads it again with the support present;
2. ``needs compliant pads``: a carried frame that fails with rigid hands in the object's frame and holds with
   the calibrated soft pads (``grip`` protocol): a rigid static hand cannot squeeze;
3. ``flips with the simulation's frame``: a carried frame that holds with rigid hands once simulated in the
   object's frame: the old outcome hung on float-level differences;
4. ``two-handed carry``, ``thin object`` (smallest extent under 3 cm), ``starts in overlap`` (a hand vertex more
   than 2 mm inside the object), ``other``: carried frames that fail the calibrated reading too.

    .venv/bin/python scripts/physics_diagnosis.py --out DIR [--synth SYNTH_DIR] [--max-frames N]

Without ``--synth`` the shipped demo dataset is read; with it, ``SYNTH_DIR/sequences/test/*.h5``. Writes
``DIR/diagnosis.md``, ``DIR/diagnosis.json`` and ``DIR/failing_frames.png`` (a contact sheet of failing frames).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np
from tqdm import tqdm

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.physics import demo_items, synth_items  # noqa: E402
from grip.body import load_body_model  # noqa: E402
from grip.data.input_hands import with_input_hands  # noqa: E402
from grip.data.posing import HandPosing, contact_mask, signed_distances  # noqa: E402
from grip.mesh.cleaned import distance_for_mesh, load_clean_mesh  # noqa: E402
from grip.physics.frames import select_frames  # noqa: E402
from grip.physics.protocols import protocol_config  # noqa: E402
from grip.physics.sequence import SequencePhysics, plan_frames  # noqa: E402
from grip.physics.stability import PhysicsConfig  # noqa: E402

CAUSES = (
    "rests on its support",
    "needs compliant pads",
    "flips with the simulation's frame",
    "two-handed carry",
    "thin object",
    "starts in overlap",
    "other",
)
THIN = 0.03  # m
DEEP = 0.002  # m


def old_reading(physics: SequencePhysics, seq, hands, sd, t: int):
    """The old check of frame t: world coordinates, no support (``physics`` holds the rigid config)."""
    meshes = physics.static_meshes(hands.surfaces[t], sd[t])
    rotation, transl = seq.object_rotation[t].astype(np.float64), seq.object_transl[t].astype(np.float64)
    return physics.checker.check(meshes, rotation, transl, (0.0, 0.0, -1.0))


def diagnose(body, seq, mesh_path: Path, max_frames: int) -> list[dict]:
    """One row per old-checked frame of the ground truth: kind, readings, cause of each failure."""
    mesh, distance = load_clean_mesh(mesh_path), distance_for_mesh(mesh_path)
    gt = with_input_hands(seq, body, "gt")
    hands = HandPosing(body, gt.shape)(gt)
    sd = signed_distances(distance, gt, hands.surfaces)
    contact, _ = contact_mask(gt.contact, sd[:, :, :-1])
    plan = plan_frames(gt, mesh, contact.any(axis=1))
    thin = float(np.min(mesh.extents)) < THIN
    rows = []
    with (
        SequencePhysics(body, gt.shape, mesh, PhysicsConfig()) as rigid,
        SequencePhysics(body, gt.shape, mesh, protocol_config("grip")) as soft,
    ):
        for t in select_frames(contact.any(axis=1), 3, max_frames):
            t = int(t)
            old = old_reading(rigid, gt, hands, sd, t)
            row = {"sequence": gt.sequence_id, "frame": t, "old_rule": bool(old.rule_stable)}
            row["old_hold"] = bool(old.hold_stable)
            supported = bool(plan.kinds.supported[t])
            row["kind"] = "supported" if supported else "carried"
            if supported:
                new = soft.check(gt, hands, sd, np.array([t]), on_support=True)
                row |= {"new_rule": bool(new.rule_stable[0]), "new_hold": bool(new.hold_stable[0])}
            else:
                rigid_local = rigid.check(gt, hands, sd, np.array([t]))
                new = soft.check(gt, hands, sd, np.array([t]))
                row |= {"new_rule": bool(new.rule_stable[0]), "new_hold": bool(new.hold_stable[0])}
                row |= {"rigid_local_rule": bool(rigid_local.rule_stable[0])}
                row["rigid_local_hold"] = bool(rigid_local.hold_stable[0])
            extras = {"two": bool(contact[t].all()), "thin": thin, "deep": bool(sd[t].min() < -DEEP)}
            for reading in ("rule", "hold"):
                row[f"cause_{reading}"] = None if row[f"old_{reading}"] else cause(row, reading, extras)
            rows.append(row)
    return rows


def cause(row: dict, reading: str, extras: dict) -> str:
    """The first cause of ``CAUSES`` that explains a failed old ``reading`` ("rule" or "hold")."""
    if row["kind"] == "supported":
        return CAUSES[0]
    if row[f"new_{reading}"]:
        return CAUSES[2] if row[f"rigid_local_{reading}"] else CAUSES[1]
    if extras["two"]:
        return CAUSES[3]
    if extras["thin"]:
        return CAUSES[4]
    return CAUSES[5] if extras["deep"] else CAUSES[6]


def table(rows: list[dict]) -> str:
    """Markdown: per cause, the failing frames under the rule and the hold, and how many the new reading passes."""
    n = len(rows)
    lines = [
        f"{n} ground-truth contact frames checked by the old reading; it failed {sum(not r['old_rule'] for r in rows)}"
        f" under the rule and {sum(not r['old_hold'] for r in rows)} under the hold.",
        "",
        "| cause | rule: frames | rule: share of failures | rule: pass now | hold: frames | hold: share of failures"
        " | hold: pass now |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in CAUSES:
        cells = []
        for reading in ("rule", "hold"):
            hit = [r for r in rows if r[f"cause_{reading}"] == name]
            failed = sum(not r[f"old_{reading}"] for r in rows)
            share = f"{len(hit) / failed:.0%}" if failed else "-"
            cells += [str(len(hit)), share, str(sum(r[f"new_{reading}"] for r in hit))]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def contact_sheet(body, items: dict, rows: list[dict], out_png: Path, count: int = 4) -> None:
    """A contact sheet of up to ``count`` failing frames (one per cause first), flat vs ground-truth hands."""
    from grip.render.preview import prepare
    from grip.render.sheet import write_contact_sheet

    failing = [r for r in rows if r["cause_hold"]]
    picked, seen = [], set()
    for r in failing:
        if r["cause_hold"] not in seen:
            picked.append(r)
            seen.add(r["cause_hold"])
    picked = (picked + [r for r in failing if r not in picked])[:count]
    if not picked:
        return
    by_seq = Counter(r["sequence"] for r in picked).most_common(1)[0][0]  # one sequence: one scene
    frames = [r["frame"] for r in rows if r["sequence"] == by_seq and r["cause_hold"]][:count]
    seq, mesh_path = items[by_seq]
    gt, flat = with_input_hands(seq, body, "gt"), with_input_hands(seq, body, "flat")
    import torch

    rotations = {"input": flat.joint_rotations(torch.float32), "output": gt.joint_rotations(torch.float32)}
    scene, plan = prepare(body, gt, mesh_path, rotations)
    scene.labels["output"] = "ground-truth hands"
    try:
        failed = np.zeros(gt.n_frames, bool)
        failed[frames] = True
        write_contact_sheet(scene, plan, out_png, (960, 720), failed, frames=frames)
    finally:
        scene.renderer.release()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--synth", type=Path, default=None, help="a grip synth folder: its sequences/test/*.h5")
    parser.add_argument("--max-frames", type=int, default=24, help="old-reading frames per sequence (one in 3)")
    args = parser.parse_args(argv)
    body = load_body_model("anny")
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        items = synth_items(args.synth) if args.synth else demo_items(Path(tmp))
        rows = []
        for seq, mesh_path in tqdm(items, desc="diagnosis", unit="seq"):
            rows += diagnose(body, seq, mesh_path, args.max_frames)
        (args.out / "diagnosis.json").write_text(json.dumps(rows, indent=1))
        (args.out / "diagnosis.md").write_text(table(rows) + "\n")
        contact_sheet(body, {s.sequence_id: (s, m) for s, m in items}, rows, args.out / "failing_frames.png")
    print(table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
