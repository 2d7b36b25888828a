"""``grip synth``: generate a synthetic dataset from a YAML config (see ``config/synth/``)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    """Register ``grip synth``."""
    p = sub.add_parser(
        "synth",
        help="generate synthetic sequences with ground-truth hands (Anny + pybullet_data objects) and a dataset card",
        description="Generate GRAB-like sequences: an Anny subject at a table grasps, moves and releases real "
        "pybullet_data objects (or your own meshes) with one or both hands. Writes sequences/<split>/<id>.h5, "
        "meshes/, grasp_library/ and card.json / card.md into --out.",
    )
    p.add_argument("config", type=Path, help="YAML synth config (keys of grip.synth.config.SynthConfig)")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--workers", type=int, default=None, help="processes (default: the config's, 2)")
    p.add_argument("--sequences", type=int, default=None, help="override the number of sequences")
    p.add_argument("--seed", type=int, default=None, help="override the seed")
    p.add_argument(
        "--meshes",
        type=Path,
        default=None,
        help="a folder of your own object meshes (.obj .ply .stl .off .glb; ids: the file stems), used as the "
        "config's own_object_folder: cleaned as the workflow cleans meshes; alone (no objects in the config) "
        "only these are used",
    )
    p.add_argument("--mesh-units", choices=("m", "cm", "mm"), default=None, help="units of --meshes' files")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--fresh", action="store_true", help="ignore progress/ of an earlier run and start again")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from grip.synth.config import SynthConfigError, load_config
    from grip.synth.engine import generate

    try:
        folder = None if args.meshes is None else str(args.meshes.resolve())
        config = load_config(
            args.config,
            workers=args.workers,
            sequences=args.sequences,
            seed=args.seed,
            own_object_folder=folder,
            own_object_units=args.mesh_units,
        )
    except SynthConfigError as exc:
        raise SystemExit(f"grip synth: {exc}") from None
    card = generate(config, args.out, progress=not args.no_progress, resume=not args.fresh)
    keys = ("sequences", "frames", "generation_seconds", "frames_per_second_generated")
    print(json.dumps({k: card[k] for k in keys} | {"failed": len(card["failed_sequences"])}, indent=1))
    return 0
