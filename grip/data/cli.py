"""``grip ingest`` and ``grip validate``: dataset files to canonical sequence files (the adapters), and their check."""

from __future__ import annotations

import argparse
import json
import sys


def register(sub: argparse._SubParsersAction) -> None:
    """Register ``grip ingest`` and ``grip validate``."""
    p = sub.add_parser("ingest", help="convert a dataset (generic, GRAB, InterCap, MoGaze, BEHAVE) to canonical files")
    p.add_argument("--adapter", required=True, choices=["generic", "grab", "intercap", "mogaze", "behave", "skeleton"])
    p.add_argument(
        "--option",
        action="append",
        metavar="KEY=VALUE",
        help="an adapter option (repeatable), e.g. mesh_dir=/data/mogaze/meshes",
    )
    p.add_argument("--root", required=True, help="the dataset's root folder")
    p.add_argument("--out", default=None, help="output folder for <sequence id>.h5 files")
    p.add_argument(
        "--mesh-root",
        action="append",
        metavar="FOLDER",
        help="a folder outside --root that object meshes named by the data files may be in (repeatable); "
        "a mesh path elsewhere is refused",
    )
    p.add_argument("--smplx-dir", default=None, help="SMPL-X model folder (GRAB, InterCap: hand PCA basis)")
    p.add_argument(
        "--units",
        default="m",
        choices=["m", "cm", "mm"],
        help="units of the adapter's translations (body root, object), converted to metres (default m); "
        "the object mesh is converted by `grip clean-mesh --units`",
    )
    p.add_argument(
        "--up-axis",
        default="z",
        choices=["z", "y", "-y"],
        help="the up axis of the adapter's world, rotated to +z (default z; a y-up SMPL-X body needs --smplx-dir "
        "or GRIP_SMPLX_DIR for its rest pelvis). Every sequence is checked: likely mm, cm or y-up data is warned "
        "about with the fix",
    )
    p.add_argument("--only", nargs="*", default=None, help="sequence ids to convert (default: all)")
    p.add_argument("--list", action="store_true", help="only list the sequences (id, object, subject, split, path)")
    p.set_defaults(func=cmd_ingest)

    p = sub.add_parser("validate", help="validate canonical sequence files (schema v1)")
    p.add_argument("files", nargs="+", help="sequence .h5 files")
    p.set_defaults(func=cmd_validate)


def cmd_ingest(args: argparse.Namespace) -> int:
    import yaml
    from tqdm import tqdm

    from grip.body.smplx_backend import SmplxModelError
    from grip.data.adapters import get_adapter, sequence_path
    from grip.data.sequence import SequenceFormatError, write_sequence
    from grip.files import portable_path

    options = {"smplx_dir": args.smplx_dir} if args.adapter in ("grab", "intercap", "behave") else {}
    for item in args.option or []:
        key, _, value = item.partition("=")
        options[key] = yaml.safe_load(value)
    adapter = get_adapter(args.adapter, **options)
    entries = adapter.list_sequences(args.root)
    if args.only:
        entries = [e for e in entries if e.id in set(args.only)]
    if not args.list and not args.out:
        print(f"grip {args.command}: error: --out is required unless --list is given", file=sys.stderr)
        return 2
    if args.list:
        for e in entries:
            print(f"{e.id}\t{e.object_id or ''}\t{e.subject or ''}\t{e.split or ''}\t{e.path}")
        return 0
    mesh_roots = [args.root, *(args.mesh_root or [])]
    failed = {}
    for entry in tqdm(entries, desc=f"ingest {args.adapter}", unit="seq"):
        try:
            seq = adapter.read(
                entry, units=args.units, up_axis=args.up_axis, smplx_dir=args.smplx_dir, mesh_roots=mesh_roots
            )
            out = sequence_path(args.out, entry.id)
            seq.object_mesh = portable_path(seq.object_mesh, out.parent)  # relative to the file when in the checkout
            write_sequence(seq, out)
        except (SequenceFormatError, SmplxModelError, ValueError, OSError) as exc:
            failed[entry.id] = str(exc)
            print(f"FAIL  {exc}", file=sys.stderr)
    print(json.dumps({"sequences": len(entries), "written": len(entries) - len(failed), "failed": failed}, indent=2))
    return 1 if failed else 0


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
