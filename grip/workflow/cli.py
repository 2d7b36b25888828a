"""The workflow's commands: ``grip demo`` (the embedded demo, ``grip.demo``), ``grip clean-mesh`` (an object mesh,
given or named by a canonical sequence file), ``grip table`` (the sequence table) and ``grip prepare`` (the
pipeline's input). ``clean-mesh`` is here, not in ``grip.mesh``: ``--from-sequence`` reads a sequence file
(``grip.data``, a higher layer than ``grip.mesh``) through ``grip.workflow.dataset``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    """Register ``grip demo``, ``grip clean-mesh``, ``grip table`` and ``grip prepare``."""
    p = sub.add_parser("demo", help="run the embedded demo (body model, sequence file, hand fast path, figure)")
    p.add_argument("--out", default="results/demo/demo", help="output folder")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("clean-mesh", help="clean an object mesh (pymeshlab): repair, merge parts, orient, scale")
    p.add_argument("src", nargs="?", default=None, help="input mesh (OBJ, STL, PLY, OFF)")
    p.add_argument("--from-sequence", default=None, help="clean the object mesh this canonical sequence file names")
    p.add_argument(
        "--mesh-root",
        action="append",
        metavar="FOLDER",
        help="with --from-sequence: the mesh the file names must lie in one of these folders (repeatable; a "
        "dataset's root and source.mesh_root); a path elsewhere is refused",
    )
    p.add_argument("--out", required=True, help="output PLY")
    p.add_argument("--report", default=None, help="JSON report (default: next to --out)")
    p.add_argument("--scale", type=float, default=1.0, help="scale after unit conversion (e.g. the URDF scale)")
    p.add_argument("--units", default="m", choices=["m", "cm", "mm"], help="units of the input file")
    p.add_argument("--face-budget", type=int, default=None, help="decimate to at most this many faces")
    p.add_argument("--max-hole-edges", type=int, default=100, help="close holes up to this boundary size")
    p.add_argument("--no-merge", action="store_true", help="keep overlapping parts separate")
    p.add_argument(
        "--allow-open",
        action="store_true",
        help="write a mesh still not watertight after every repair (marked open) instead of failing",
    )
    p.add_argument("--max-faces", type=int, default=None, help="refuse meshes with more faces (default 1000000)")
    p.add_argument("--max-bytes", type=int, default=None, help="refuse files larger than this (default 200000000)")
    p.set_defaults(func=cmd_clean_mesh)

    p = sub.add_parser("table", help="list a workflow config's sequences (id, object, source) without reading motion")
    p.add_argument("--configfile", type=Path, required=True, help="workflow config (config/config.yaml)")
    p.set_defaults(func=cmd_table)

    p = sub.add_parser("prepare", help="prepare a canonical sequence as pipeline input (input hands, cleaned mesh)")
    p.add_argument("src", type=Path, help="canonical sequence file")
    p.add_argument("--out", type=Path, required=True, help="output sequence file")
    p.add_argument("--mesh", type=Path, required=True, help="the cleaned object mesh")
    p.add_argument(
        "--input-hands",
        default="flat",
        choices=["flat", "mean", "keep"],
        help="fingers the pipeline starts from: flat, the model's mean hand, or the file's own",
    )
    p.add_argument("--smplx-dir", default=None, help="SMPL-X model folder (SMPL-X sequences only)")
    p.set_defaults(func=cmd_prepare)


def cmd_demo(args: argparse.Namespace) -> int:
    from grip.demo import run_demo

    summary = run_demo(args.out)
    print(json.dumps(summary, indent=2))
    return 0


def cmd_clean_mesh(args: argparse.Namespace) -> int:
    from grip.data.sequence import SequenceFormatError
    from grip.mesh import CleanConfig, MeshError, clean_mesh

    limits = {key: value for key in ("max_faces", "max_bytes") if (value := getattr(args, key)) is not None}
    config = CleanConfig(
        scale=args.scale,
        units=args.units,
        face_budget=args.face_budget,
        max_hole_edges=args.max_hole_edges,
        merge_parts=not args.no_merge,
        allow_open=args.allow_open,
        **limits,
    )
    report_path = args.report or str(Path(args.out).with_suffix(".json"))
    try:
        if args.from_sequence:
            from grip.data.adapters.base import check_inside
            from grip.workflow.dataset import raw_object_mesh

            args.src = raw_object_mesh(args.from_sequence)
            if args.mesh_root:
                check_inside(Path(args.src), args.mesh_root, Path(args.from_sequence), "object/mesh")
        if args.src is None:
            print(f"grip {args.command}: error: give a mesh file or --from-sequence", file=sys.stderr)
            return 2
        report = clean_mesh(args.src, args.out, report_path, config)
    except (MeshError, SequenceFormatError) as exc:
        print(f"grip {args.command}: error: {exc}", file=sys.stderr)
        return 2
    summary = {k: report[k] for k in ("watertight", "open", "volume_m3", "warnings") if k in report}
    print(json.dumps({"out": args.out, "report": report_path, **summary}, indent=2))
    return 0


def cmd_table(args: argparse.Namespace) -> int:
    import yaml

    from grip.workflow.dataset import DatasetConfigError, sequence_table

    config = yaml.safe_load(args.configfile.read_text())
    try:
        table = sequence_table(config)
    except DatasetConfigError as exc:
        print(f"grip {args.command}: error: {exc}", file=sys.stderr)
        return 2
    for entry in table.values():
        print(f"{entry.sequence_id}\t{entry.object_id}\t{entry.split or ''}\t{entry.source}")
    return 0


def cmd_prepare(args: argparse.Namespace) -> int:
    from grip.data.sequence import SequenceFormatError
    from grip.workflow.dataset import prepare_input

    try:
        out = prepare_input(args.src, args.out, args.mesh, args.input_hands, args.smplx_dir)
    except (SequenceFormatError, OSError, ValueError) as exc:
        print(f"grip {args.command}: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({"out": str(out)}))
    return 0
