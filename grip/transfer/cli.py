"""``grip transfer``: grasp transfer to another object (``grip.transfer.core``), its parser free of heavy imports."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from grip.inference import DEFAULT_MIRROR, MIRROR_MODES


def register(sub: argparse._SubParsersAction) -> None:
    """Register ``grip transfer``."""
    p = sub.add_parser(
        "transfer",
        help="grasp transfer: a sequence's body motion with another object of about the same size",
        description="Replace a sequence's object by another cleaned mesh (scaled to the same bounding-box "
        "diagonal, centred where the old one was, on the same rigid motion), generate the hands for it "
        "(stage-1 sensors, CNet, RNet, the contact projection) and score them without ground truth (penetration, "
        "contact ratio, physics). Writes the new mesh, the upgraded sequence and a JSON summary.",
    )
    p.add_argument("sequence", type=Path, help="canonical sequence file (.h5), e.g. the workflow's prepared input")
    p.add_argument("--mesh", type=Path, required=True, help="the sequence's own cleaned object mesh")
    p.add_argument("--object", type=Path, required=True, help="the new object's cleaned mesh (PLY)")
    p.add_argument("--object-id", required=True, help="the new object's id")
    p.add_argument("--out", type=Path, required=True, help="output sequence file (.h5)")
    p.add_argument("--out-mesh", type=Path, default=None, help="the placed mesh (default: --out with .ply)")
    p.add_argument("--summary", type=Path, default=None, help="JSON summary (default: --out with .json)")
    p.add_argument("--cnet", type=Path, default=None, help="CNet model file (default: the packaged weights)")
    p.add_argument("--rnet", type=Path, default=None, help="RNet model file (default: the packaged weights)")
    p.add_argument("--every", type=int, default=3, help="physics: every N-th contact frame")
    p.add_argument("--max-frames", type=int, default=40, help="physics: at most this many frames")
    p.add_argument("--smplx-dir", default=None, help="SMPL-X model folder (weights trained for SMPL-X only)")
    p.add_argument(
        "--allow-unverified-weights",
        action="store_true",
        help="use weights that do not match their card's (or header's) sha256; recorded in provenance",
    )
    p.add_argument(
        "--no-projection", action="store_true", help="the networks' hands as they are (no contact projection)"
    )
    p.add_argument(
        "--mirror",
        choices=MIRROR_MODES,
        default=DEFAULT_MIRROR,
        help=f"as grip predict's --mirror (default {DEFAULT_MIRROR})",
    )
    p.set_defaults(func=cmd_transfer)


def cmd_transfer(args: argparse.Namespace) -> int:
    from grip.data.adapters.base import check_sequence_id
    from grip.files import atomic_path
    from grip.inference import Pipeline, body_for_weights, resolve_weights
    from grip.inference.projection import ProjectionConfig
    from grip.transfer.core import run_transfer

    try:
        object_id = check_sequence_id(args.object_id, "--object-id")
        cnet, rnet = resolve_weights("cnet", args.cnet), resolve_weights("rnet", args.rnet)
        pipeline = Pipeline.from_files(
            cnet,
            rnet,
            body=body_for_weights(cnet, args.smplx_dir),
            allow_unverified=args.allow_unverified_weights,
            projection=None if args.no_projection else ProjectionConfig(),
            mirror=args.mirror,
        )
        out_mesh = args.out_mesh or args.out.with_suffix(".ply")
        summary = run_transfer(
            args.sequence, args.mesh, args.object, object_id, args.out, out_mesh, pipeline, args.every, args.max_frames
        )
    except (ValueError, OSError, RuntimeError) as exc:
        print(f"grip transfer: error: {exc}", file=sys.stderr)
        return 2
    path = args.summary or args.out.with_suffix(".json")
    with atomic_path(path) as partial:
        partial.write_text(json.dumps(summary, indent=1) + "\n")
    keys = ("sequence", "from_object", "to_object", "scale", "seconds")
    print(json.dumps({k: summary[k] for k in keys} | {"physics_rule": summary["physics"]["rule_stable_share"]}))
    return 0
