"""``grip check-physics``: the physics stage on one sequence (``grip.physics.sequence``), its parser free of heavy
imports; also the stage helpers the evaluation commands share (``stage_inputs``, ``cli_error``)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    """Register ``grip check-physics``."""
    p = sub.add_parser(
        "check-physics",
        help="physics stability of one sequence's hands at its contact frames",
        description="Simulate the object (dynamic) held by both hands (static, one mesh per bone) at the "
        "subsampled contact frames of a sequence; write a JSON summary and per-frame readings.",
    )
    p.add_argument("sequence", type=Path, help="canonical sequence file (.h5); its `pose` hands are checked")
    p.add_argument("--mesh", type=Path, required=True, help="cleaned object mesh (PLY)")
    p.add_argument("--out", type=Path, required=True, help="summary JSON")
    p.add_argument("--frames-npz", type=Path, default=None, help="per-frame readings (default: --out with .npz)")
    p.add_argument("--every", type=int, default=3, help="check every N-th contact frame")
    p.add_argument("--max-frames", type=int, default=40, help="at most this many frames, evenly spaced")
    p.add_argument(
        "--gravity-world",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="gravity along world -z (default); --no-gravity-world: along the object's own -z",
    )
    p.add_argument("--mass", type=float, default=None, help="object mass in kg (default: PhysicsConfig's 0.2)")
    p.add_argument("--friction", type=float, default=None, help="Coulomb friction (default: PhysicsConfig's 1.0)")
    p.add_argument("--smplx-dir", default=None, help="SMPL-X model folder (SMPL-X sequences only)")
    p.set_defaults(func=cmd_check_physics)


def cli_error(command: str, exc: Exception) -> int:
    """Print ``grip <command>: error: <exc>`` to stderr; the exit status 2."""
    print(f"grip {command}: error: {exc}", file=sys.stderr)
    return 2


def stage_inputs(sequence: Path, mesh: Path, smplx_dir: str | None):
    """(sequence, body model, cleaned mesh, distance structure)."""
    from grip.body import load_body_model
    from grip.data.sequence import read_sequence
    from grip.mesh.cleaned import distance_for_mesh, load_clean_mesh

    seq = read_sequence(sequence)
    body = load_body_model(seq.body_model, model_dir=smplx_dir, gender=seq.gender)
    return seq, body, load_clean_mesh(mesh), distance_for_mesh(mesh)


def _physics_config(args: argparse.Namespace):
    from grip.physics.stability import PhysicsConfig

    overrides = {k: v for k, v in (("mass", args.mass), ("friction", args.friction)) if v is not None}
    return PhysicsConfig(**overrides)


def cmd_check_physics(args: argparse.Namespace) -> int:
    import time

    from grip.files import write_json, write_npz
    from grip.physics.sequence import check_sequence_physics

    start = time.perf_counter()
    try:
        seq, body, mesh, distance = stage_inputs(args.sequence, args.mesh, args.smplx_dir)
        summary, arrays = check_sequence_physics(
            body, seq, mesh, distance, _physics_config(args), args.every, args.max_frames, args.gravity_world
        )
    except (ValueError, OSError) as exc:
        return cli_error("check-physics", exc)
    write_npz(args.frames_npz or args.out.with_suffix(".npz"), arrays)
    write_json(args.out, summary)
    keys = ("frames_checked", "rule_stable_share", "hold_stable_share")
    print(json.dumps({k: summary[k] for k in keys} | {"seconds": round(time.perf_counter() - start, 3)}))
    return 0
