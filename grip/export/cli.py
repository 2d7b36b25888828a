"""``grip export``: an upgraded sequence in its source format, next to (never over) the raw data."""

from __future__ import annotations

import argparse
import json
import sys


def register(sub: argparse._SubParsersAction) -> None:
    """Register ``grip export``."""
    p = sub.add_parser("export", help="write an upgraded sequence in its source format, next to the raw data")
    p.add_argument("sequence", help="upgraded canonical sequence file (.h5)")
    p.add_argument("--format", default="hdf5", choices=["grab", "intercap", "generic", "hdf5"])
    p.add_argument("--out", required=True, help="output file (intercap: the segment folder for res_1/res_2.pkl)")
    p.add_argument("--source", default=None, help="the raw dataset file (default: from the sequence's provenance)")
    p.add_argument("--smplx-dir", default=None, help="SMPL-X model folder (grab, intercap: the hand PCA basis)")
    p.set_defaults(func=cmd_export)


def cmd_export(args: argparse.Namespace) -> int:
    from grip.body.smplx_backend import SmplxModelError
    from grip.data.sequence import SequenceFormatError
    from grip.export import ExportError, export_sequence

    try:
        out = export_sequence(args.sequence, args.format, args.out, source=args.source, smplx_dir=args.smplx_dir)
    except (ExportError, SequenceFormatError, SmplxModelError) as exc:
        print(f"grip {args.command}: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({"out": str(out), "format": args.format}, indent=2))
    return 0
