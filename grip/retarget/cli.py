"""``grip retarget-body`` and ``grip retarget-hands`` (``grip.retarget.stages``); the parsers import no torch."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    """Register ``grip retarget-body`` and ``grip retarget-hands``."""
    p = sub.add_parser(
        "retarget-body",
        help="fit Anny to an SMPL-X sequence (the shipped weights' body), errors per joint and at the wrists",
        description="Fit Anny's phenotype (once) and pose (per frame) to the joints of an SMPL-X sequence, wrists, "
        "arms and hand bases weighed most; the object and the input fingers are carried over. Writes the Anny "
        "sequence; the fit's errors (per joint, wrist position and orientation) are in its provenance and printed.",
    )
    p.add_argument("sequence", type=Path, help="canonical SMPL-X sequence file (.h5)")
    p.add_argument("--out", type=Path, required=True, help="the Anny sequence file (.h5)")
    p.add_argument("--smplx-dir", default=None, help="SMPL-X model folder (SMPLX_{NEUTRAL,MALE,FEMALE}.npz)")
    p.set_defaults(func=cmd_retarget_body)

    q = sub.add_parser(
        "retarget-hands",
        help="map fingers generated on Anny back onto the SMPL-X sequence's hands, contact measured before and after",
        description="Solve the SMPL-X finger rotations whose joints and fingertips match the generated Anny "
        "fingers in the hand's frame (scaled by finger length, within the model's joint limits). Writes the "
        "SMPL-X sequence with the mapped fingers and a JSON report: the body fit, the mapping's fingertip error "
        "(mm), and each hand's penetration, depth and contact ratio on Anny's hands and on the mapped ones.",
    )
    q.add_argument("generated", type=Path, help="the Anny sequence with the generated hands (.h5)")
    q.add_argument("--source", type=Path, required=True, help="the SMPL-X sequence it was retargeted from (.h5)")
    q.add_argument("--mesh", type=Path, required=True, help="the cleaned object mesh")
    q.add_argument("--out", type=Path, required=True, help="the SMPL-X sequence with the mapped fingers (.h5)")
    q.add_argument("--report", type=Path, required=True, help="the JSON report")
    q.add_argument("--smplx-dir", default=None, help="SMPL-X model folder (SMPLX_{NEUTRAL,MALE,FEMALE}.npz)")
    q.set_defaults(func=cmd_retarget_hands)


def cmd_retarget_body(args: argparse.Namespace) -> int:
    from grip.body.smplx_backend import SmplxModelError
    from grip.data.sequence import SequenceFormatError
    from grip.retarget.stages import retarget_body_file

    try:
        summary = retarget_body_file(args.sequence, args.out, args.smplx_dir)
    except (SequenceFormatError, SmplxModelError, ValueError) as exc:
        print(f"grip retarget-body: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({"out": str(args.out), **summary}))
    return 0


def cmd_retarget_hands(args: argparse.Namespace) -> int:
    from grip.body.smplx_backend import SmplxModelError
    from grip.data.sequence import SequenceFormatError
    from grip.retarget.stages import retarget_hands_file

    try:
        summary = retarget_hands_file(args.generated, args.source, args.mesh, args.out, args.report, args.smplx_dir)
    except (SequenceFormatError, SmplxModelError, ValueError) as exc:
        print(f"grip retarget-hands: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({"out": str(args.out), "hand_map": summary["hand_map"]}))
    return 0
