"""``grip render``: a sequence's side-by-side preview MP4 (input vs upgraded hands) and contact sheet."""

from __future__ import annotations

import argparse
import json
import sys


def register(sub: argparse._SubParsersAction) -> None:
    """Register ``grip render``."""
    p = sub.add_parser("render", help="render a sequence: side-by-side MP4 (input vs upgraded hands), contact sheet")
    p.add_argument("sequence", help="canonical sequence file (.h5) with the input hands")
    p.add_argument("--upgraded", default=None, help="sequence file with the upgraded hands (default: its ground truth)")
    p.add_argument("--mesh", default=None, help="object mesh (default: the file's object/mesh)")
    p.add_argument("--mp4", default=None, help="output MP4")
    p.add_argument("--png", default=None, help="output contact sheet PNG")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--smplx-dir", default=None, help="SMPL-X model folder (SMPL-X sequences only)")
    p.set_defaults(func=cmd_render)


def cmd_render(args: argparse.Namespace) -> int:
    import torch

    from grip.body import load_body_model
    from grip.data.sequence import SequenceFormatError, read_sequence
    from grip.geometry.rotations import axis_angle_to_matrix
    from grip.render import RenderError, object_mesh_path, render_preview

    try:
        seq = read_sequence(args.sequence)
        body = load_body_model(seq.body_model, model_dir=args.smplx_dir, gender=seq.gender)
        rotations = seq.joint_rotations(body.dtype)
        if args.upgraded:
            upgraded = read_sequence(args.upgraded)
            output = upgraded.joint_rotations(body.dtype)
            label = "upgraded hands"
        elif seq.hands_gt is not None:
            gt = axis_angle_to_matrix(torch.as_tensor(seq.hands_gt, dtype=body.dtype))
            output, label = body.set_fingers(rotations, gt), "ground-truth hands"
        else:
            raise SequenceFormatError(args.sequence, "hands_gt/finger_rotvec", "absent: pass --upgraded FILE")
        mesh = args.mesh or object_mesh_path(seq, args.sequence)
        result = render_preview(
            body,
            seq,
            mesh,
            rotations,
            output,
            args.mp4,
            args.png,
            size=(args.width, args.height),
            output_label=label,
        )
    except (SequenceFormatError, RenderError) as exc:
        print(f"grip {args.command}: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(result, indent=2))
    return 0
