"""``grip table`` and ``grip prepare``: the workflow's sequence table and input preparation."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def add_parsers(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("table", help="list a workflow config's sequences (id, object, source) without reading motion")
    p.add_argument("--configfile", type=Path, required=True, help="workflow config (config/config.yaml)")
    p.set_defaults(func=cmd_table)

    p = sub.add_parser("prepare", help="prepare a canonical sequence as pipeline input (input hands, cleaned mesh)")
    p.add_argument("src", type=Path, help="canonical sequence file")
    p.add_argument("--out", type=Path, required=True, help="output sequence file")
    p.add_argument("--mesh", type=Path, required=True, help="the cleaned object mesh")
    p.add_argument("--input-hands", default="flat", choices=["flat", "mean", "keep"],
                   help="fingers the pipeline starts from: flat, the model's mean hand, or the file's own")  # fmt: skip
    p.add_argument("--smplx-dir", default=None, help="SMPL-X model folder (SMPL-X sequences only)")
    p.set_defaults(func=cmd_prepare)


def cmd_table(args: argparse.Namespace) -> int:
    import yaml

    from grip.dataset import DatasetConfigError, sequence_table

    config = yaml.safe_load(args.configfile.read_text())
    try:
        table = sequence_table(config)
    except DatasetConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for entry in table.values():
        print(f"{entry.sequence_id}\t{entry.object_id}\t{entry.split or ''}\t{entry.source}")
    return 0


def cmd_prepare(args: argparse.Namespace) -> int:
    from grip.data.sequence import SequenceFormatError
    from grip.dataset import prepare_input

    try:
        out = prepare_input(args.src, args.out, args.mesh, args.input_hands, args.smplx_dir)
    except (SequenceFormatError, OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({"out": str(out)}))
    return 0
