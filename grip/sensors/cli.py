"""``grip sensors``: precompute the hand sensors of sequences into HDF5 shards (``grip.sensors.precompute``)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    """Register ``grip sensors``."""
    p = sub.add_parser("sensors", help="precompute the hand sensors of sequences into HDF5 shards")
    p.add_argument("sequences", nargs="+", help="canonical sequence files (.h5)")
    p.add_argument("--out", required=True, help="shard folder")
    p.add_argument("--mesh", default=None, help="cleaned object mesh (default: each file's object/mesh)")
    p.add_argument(
        "--hand-input",
        default="mean",
        choices=["flat", "mean", "sequence"],
        help="stage-1 hands: flat, the model's mean hand, or the file's own fingers",
    )
    p.add_argument("--future", type=int, default=10, help="future frames of the future cues")
    p.add_argument("--ambient-points", type=int, default=1024)
    p.add_argument("--ambient-radius", type=float, default=0.2, help="metres")
    p.add_argument("--seed", type=int, default=0, help="seed of the ambient point sample")
    p.add_argument("--max-shard-mb", type=float, default=1024.0)
    p.add_argument("--compression", default="gzip", choices=["lzf", "gzip", "none"])
    p.add_argument("--smplx-dir", default=None, help="SMPL-X model folder (SMPL-X sequences only)")
    p.add_argument(
        "--skip-indexed",
        default=None,
        metavar="FOLDER",
        help="skip sequences already in a shard index under FOLDER (extend a training set)",
    )
    p.set_defaults(func=cmd_sensors)


def cmd_sensors(args: argparse.Namespace) -> int:
    from grip.data.shards import ShardConfig
    from grip.sensors import SensorConfig
    from grip.sensors.precompute import precompute_shards, unindexed

    config = SensorConfig(
        hand_input=args.hand_input,
        n_future=args.future,
        n_ambient=args.ambient_points,
        ambient_radius=args.ambient_radius,
        seed=args.seed,
    )
    shard_config = ShardConfig(max_bytes=int(args.max_shard_mb * 2**20), compression=args.compression)
    paths = [Path(p) for p in args.sequences]
    if args.skip_indexed:
        paths = unindexed(paths, Path(args.skip_indexed))
        if not paths:
            print(json.dumps({"shards": [], "done": 0, "failed": {}, "skipped": len(args.sequences)}, indent=2))
            return 0
    report = precompute_shards(
        paths,
        Path(args.out),
        config,
        Path(args.mesh) if args.mesh else None,
        shard_config,
        smplx_dir=Path(args.smplx_dir) if args.smplx_dir else None,
    )
    print(json.dumps({"shards": report.shards, "done": len(report.done), "failed": report.failed}, indent=2))
    return 1 if report.failed else 0
