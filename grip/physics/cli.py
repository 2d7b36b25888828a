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
        help="physics stability of one sequence's hands at its carried and supported frames",
        description="Simulate the object (dynamic) held by both hands (static, one mesh per bone) at the "
        "subsampled carried frames of a sequence (a hand touches the object, which is off its support), and at "
        "its supported frames (touched while resting) with the support surface present; frames without contact "
        "are left out. Each run gives three readings: the GRIP paper's rule (< 1 mm after 5 steps), the 35-step "
        "displacement and the 1 s hold (< 2 cm). Writes a JSON summary (protocol, parameters, what was checked "
        "and left out) and per-frame readings.",
    )
    p.add_argument("sequence", type=Path, help="canonical sequence file (.h5); its `pose` hands are checked")
    p.add_argument("--mesh", type=Path, required=True, help="cleaned object mesh (PLY)")
    p.add_argument("--out", type=Path, required=True, help="summary JSON")
    p.add_argument("--frames-npz", type=Path, default=None, help="per-frame readings (default: --out with .npz)")
    p.add_argument("--every", type=int, default=3, help="check every N-th carried (and supported) frame")
    p.add_argument("--max-frames", type=int, default=40, help="at most this many carried frames, evenly spaced")
    p.add_argument(
        "--max-supported",
        type=int,
        default=None,
        help="at most this many supported frames (default: max-frames / 3, rounded up)",
    )
    p.add_argument(
        "--protocol",
        choices=("grip", "grasptta"),
        default="grip",
        help="grip (default): soft finger pads 3000 N/m, 0.2 kg, friction 1, the settings ground truth is "
        "calibrated on; grasptta: GraspTTA's rigid contacts, 1 kg, friction 3, V-HACD at 1,000 voxels",
    )
    p.add_argument(
        "--gravity-world",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="gravity along world -z (default); --no-gravity-world: along the object's own -z",
    )
    p.add_argument("--mass", type=float, default=None, help="object mass in kg (default: the protocol's)")
    p.add_argument("--friction", type=float, default=None, help="Coulomb friction (default: the protocol's)")
    p.add_argument(
        "--input-hands",
        type=Path,
        default=None,
        help="the same sequence with its input hands (the file before upgrading): checked on the same frames, beside",
    )
    p.add_argument(
        "--input-max-frames",
        type=int,
        default=None,
        help="check the input hands on at most this many of the carried frames, evenly spaced (default: all)",
    )
    p.add_argument(
        "--input-max-supported",
        type=int,
        default=None,
        help="... and on at most this many of the supported frames (default: all)",
    )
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
    import dataclasses

    from grip.physics.protocols import protocol_config

    overrides = {k: v for k, v in (("mass", args.mass), ("friction", args.friction)) if v is not None}
    return dataclasses.replace(protocol_config(args.protocol), **overrides)


def cmd_check_physics(args: argparse.Namespace) -> int:
    import time

    from grip.data.sequence import read_sequence
    from grip.files import write_json, write_npz
    from grip.physics.sequence import check_sequence_physics

    start = time.perf_counter()
    for option, value in (
        ("--input-max-frames", args.input_max_frames),
        ("--input-max-supported", args.input_max_supported),
    ):
        if value is not None and value < 0:
            return cli_error("check-physics", ValueError(f"{option} must be >= 0, got {value}"))
    try:
        seq, body, mesh, distance = stage_inputs(args.sequence, args.mesh, args.smplx_dir)
        input_seq = read_sequence(args.input_hands) if args.input_hands else None
        summary, arrays = check_sequence_physics(
            body,
            seq,
            mesh,
            distance,
            _physics_config(args),
            args.every,
            args.max_frames,
            args.gravity_world,
            args.max_supported,
            args.protocol,
            input_seq,
            args.input_max_frames,
            args.input_max_supported,
        )
    except (ValueError, OSError) as exc:
        return cli_error("check-physics", exc)
    write_npz(args.frames_npz or args.out.with_suffix(".npz"), arrays)
    write_json(args.out, summary)
    keys = ("protocol", "frames_checked", "rule_stable_share", "hold_stable_share")
    supported = {"supported_checked": summary["supported"]["frames_checked"]}
    print(json.dumps({k: summary[k] for k in keys} | supported | {"seconds": round(time.perf_counter() - start, 3)}))
    return 0
