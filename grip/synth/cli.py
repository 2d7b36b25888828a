"""``grip synth``: generate a synthetic dataset from a YAML config (see ``config/synth/``)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "synth",
        help="generate synthetic sequences with ground-truth hands (Anny + pybullet_data objects) and a dataset card",
        description="Generate GRAB-like sequences: an Anny subject at a table grasps, moves and releases real "
        "pybullet_data objects with one or both hands. Writes sequences/<split>/<id>.h5, meshes/, grasp_library/ "
        "and card.json / card.md into --out.",
    )
    p.add_argument("config", type=Path, help="YAML synth config (keys of grip.synth.engine.SynthConfig)")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--workers", type=int, default=None, help="processes (default: the config's, 2)")
    p.add_argument("--sequences", type=int, default=None, help="override the number of sequences")
    p.add_argument("--seed", type=int, default=None, help="override the seed")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--fresh", action="store_true", help="ignore progress/ of an earlier run and start again")
    p.set_defaults(func=run)


def load_config(path: Path, **overrides):
    """A ``SynthConfig`` from a YAML file, with non-None ``overrides`` applied (validated)."""
    import dataclasses

    import yaml

    from grip.synth.engine import SynthConfig, SynthConfigError, validate

    if not path.is_file():
        raise SynthConfigError(f"{path}: synth config not found")
    data = yaml.safe_load(path.read_text()) or {}
    if not isinstance(data, dict):
        raise SynthConfigError(f"{path}: a synth config is a mapping of keys to values")
    config = SynthConfig.from_dict(data)
    config = dataclasses.replace(config, **{k: v for k, v in overrides.items() if v is not None})
    validate(config)
    return config


def run(args: argparse.Namespace) -> int:
    from grip.synth.engine import SynthConfigError, generate

    try:
        config = load_config(args.config, workers=args.workers, sequences=args.sequences, seed=args.seed)
    except SynthConfigError as exc:
        raise SystemExit(f"grip synth: {exc}") from None
    card = generate(config, args.out, progress=not args.no_progress, resume=not args.fresh)
    keys = ("sequences", "frames", "generation_seconds", "frames_per_second_generated")
    print(json.dumps({k: card[k] for k in keys} | {"failed": len(card["failed_sequences"])}, indent=1))
    return 0
