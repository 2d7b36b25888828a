"""The ``grip`` command line: one subcommand per pipeline stage (as they are built)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _add_body_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", default="anny", choices=["anny", "smplx"], help="body-model backend")
    p.add_argument("--smplx-dir", default=None, help="folder with SMPLX_{NEUTRAL,MALE,FEMALE}.npz (SMPL-X only)")
    p.add_argument("--gender", default="neutral", choices=["neutral", "male", "female"])


def cmd_demo(args: argparse.Namespace) -> int:
    from grip.demo import run_demo

    summary = run_demo(args.out)
    print(json.dumps(summary, indent=2))
    return 0


def cmd_body_info(args: argparse.Namespace) -> int:
    import torch
    import trimesh

    from grip.body import HANDS, load_body_model

    body = load_body_model(args.model, model_dir=args.smplx_dir, gender=args.gender, dtype=torch.float64)
    rot = body.identity_rotations(1)
    poser = body.hand_poser()
    surfaces = poser.surfaces(rot, torch.zeros(1, 3, dtype=body.dtype))
    info = {"model": body.name, "joints": body.n_joints, "shape_dim": body.shape_dim, "hands": {}}
    for side, hand, verts in zip(HANDS, body.hands, surfaces, strict=True):
        mesh = trimesh.Trimesh(verts[0].numpy(), hand.surface_faces, process=False)
        info["hands"][side] = {
            "wrist_joint": body.joint_names[hand.wrist],
            "finger_joints": [body.joint_names[j] for j in hand.finger_joints],
            "samples": len(hand.sample_vertices),
            "surface_vertices": len(hand.surface_vertices),
            "watertight": bool(mesh.is_watertight),
            "volume_cm3": round(float(mesh.volume) * 1e6, 1),
        }
    print(json.dumps(info, indent=2))
    return 0


def cmd_body_assets(args: argparse.Namespace) -> int:
    from grip.body import hands
    from grip.body.anny_backend import ASSET_PATH, AnnyBody

    body = AnnyBody(assets=None)
    out = Path(args.out) if args.out else ASSET_PATH
    hands.save_assets(out, body.model_id, body.n_vertices, body.build_hand_assets())
    print(f"wrote {out}")
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    from grip.data.sequence import SequenceFormatError, read_sequence

    failed = 0
    for path in args.files:
        try:
            seq = read_sequence(path)
            print(f"ok    {path}: {seq.n_frames} frames at {seq.fps:g} fps, {seq.body_model}, object {seq.object_id}")
        except SequenceFormatError as exc:
            failed += 1
            print(f"FAIL  {exc}", file=sys.stderr)
    return 1 if failed else 0


def build_parser() -> argparse.ArgumentParser:
    from grip import __version__

    parser = argparse.ArgumentParser(prog="grip", description=__doc__)
    parser.add_argument("--version", action="version", version=f"grip {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="<stage>")

    p = sub.add_parser("demo", help="run the embedded demo (body model, sequence file, hand fast path, figure)")
    p.add_argument("--out", default="results/demo/demo", help="output folder")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("body-info", help="describe a body model's hands (joints, samples, closed surfaces)")
    _add_body_args(p)
    p.set_defaults(func=cmd_body_info)

    p = sub.add_parser("body-assets", help="regenerate the versioned Anny hand-asset file")
    p.add_argument("--out", default=None, help="output JSON (default: the packaged asset)")
    p.set_defaults(func=cmd_body_assets)

    p = sub.add_parser("validate", help="validate canonical sequence files (schema v1)")
    p.add_argument("files", nargs="+", help="sequence .h5 files")
    p.set_defaults(func=cmd_validate)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
