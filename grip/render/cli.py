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
    from grip.data.sequence import SequenceFormatError
    from grip.render import RenderError, render_file

    try:
        result = render_file(
            args.sequence,
            args.png,
            args.mp4,
            upgraded_file=args.upgraded,
            mesh=args.mesh,
            size=(args.width, args.height),
            model_dir=args.smplx_dir,
        )
    except (SequenceFormatError, RenderError) as exc:
        print(f"grip {args.command}: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(result, indent=2))
    return 0
