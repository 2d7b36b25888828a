"""``grip train cnet|rnet|anet``: train a network on feature shards (``grip sensors``), wrapping ``grip.train``."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

NETWORKS = {  # kind -> (name, config class in grip.models, help)
    "cnet": ("CNet", "CNetConfig", "CNet (consistency network): both hands at t and t+1 from body motion and sensors"),
    "rnet": ("RNet", "RNetConfig", "RNet (refinement network): CNet's hands refined with the recomputed proximity"),
    "anet": ("ANet", "ANetConfig", "ANet (arm denoising): shoulders and elbows from noisy arm motion"),
}
RNET_INPUTS_MARKER = "grip_rnet_inputs.json"

DESCRIPTION = """\
Train {name} on a shard folder written by `grip sensors`. Writes into --out: model.safetensors
(the best weights so far: `grip predict --{kind} OUT/model.safetensors`), train_state.safetensors
(everything to --resume), log.csv and curves.png.

Splits (sequence ids of the shard folder), first that applies:
  --train-ids / --val-ids      explicit ids;
  --train-split FILE           a JSON or YAML mapping split -> list of ids ("train", and "val" or
                               "validation"; other splits, e.g. "test", are ignored);
  otherwise                    each sequence's split: a "split" attribute in the shard index, else
                               provenance["split"] of the sequence file the shard names as its
                               source (files from `grip synth` carry it).

--config YAML: optional sections `train:` (grip.train.TrainConfig fields: lr, batch_size,
max_epochs, plateau_*, early_stop_patience, seed, arm_noise, mirror_share: the share of training
windows mirrored left <-> right, loss: {{...}}) and `model:` (the fields of grip.models.{config});
--epochs, --batch, --device and --seed override them.{extra}"""

RNET_EXTRA = """

RNet first needs its inputs: CNet (--cnet) over every frame of the training and validation
sequences plus ground truth with perturbed fingers, each with the proximity recomputed on those
hands (grip.train.rnet_inputs_from_cnet), written to --rnet-inputs (default OUT/rnet_inputs)
and reused by later runs made from the same CNet file and shards."""


def register(sub: argparse._SubParsersAction) -> None:
    """Register this package's command: ``grip train cnet|rnet|anet``."""
    p = sub.add_parser(
        "train",
        help="train CNet, RNet or ANet on feature shards (grip sensors)",
        description="Train one of GRIP's networks on feature shards (see each one's --help).",
    )
    networks = p.add_subparsers(dest="network", required=True, metavar="<network>")
    for kind, (name, config, help_text) in NETWORKS.items():
        extra = RNET_EXTRA if kind == "rnet" else ""
        description = DESCRIPTION.format(name=name, kind=kind, config=config, extra=extra)
        q = networks.add_parser(
            kind, help=help_text, description=description, formatter_class=argparse.RawDescriptionHelpFormatter
        )
        _add_common(q)
        if kind == "rnet":
            q.add_argument("--cnet", type=Path, required=True, help="the trained CNet model file")
            q.add_argument(
                "--allow-unverified-weights",
                action="store_true",
                help="use a --cnet that matches neither its card.json sha256 nor its header digest",
            )
            q.add_argument("--rnet-inputs", type=Path, default=None, help="RNet input folder (default OUT/rnet_inputs)")
            q.add_argument("--perturbed", type=int, default=1, help="perturbed ground-truth copies per sequence")
            q.add_argument("--noise-std", type=float, default=0.3, help="finger perturbation std (rad, axis-angle)")
        q.set_defaults(func=run, network=kind)


def _add_common(q: argparse.ArgumentParser) -> None:
    q.add_argument("--shards", type=Path, required=True, help="shard folder (grip sensors)")
    q.add_argument("--out", type=Path, required=True, help="run folder")
    q.add_argument("--train-split", type=Path, default=None, metavar="FILE", help="JSON/YAML: split -> sequence ids")
    q.add_argument("--train-ids", nargs="+", default=None, help="training sequence ids")
    q.add_argument("--val-ids", nargs="+", default=None, help="validation sequence ids")
    q.add_argument("--epochs", type=int, default=None, help="at most this many epochs (default 200)")
    q.add_argument("--batch", type=int, default=None, help="batch size (default 256)")
    q.add_argument("--device", default=None, help="cpu, cuda or cuda:N (default cpu)")
    q.add_argument("--seed", type=int, default=None, help="seed of initial weights, order and noise (default 0)")
    q.add_argument("--resume", action="store_true", help="continue the run stored in --out")
    q.add_argument("--config", type=Path, default=None, help="YAML with `train:` and `model:` sections")
    q.add_argument("--half", action="store_true", help="store model.safetensors as float16")
    q.add_argument("--model", default="anny", choices=["anny", "smplx"], help="body model of the shards")
    q.add_argument("--smplx-dir", default=None, help="SMPL-X model folder (SMPL-X only)")
    q.add_argument("--gender", default="neutral", choices=["neutral", "male", "female"], help="SMPL-X only")
    q.add_argument("--no-progress", action="store_true", help="no progress bars")


# -- configs ---------------------------------------------------------------------------------------------


def load_configs(args: argparse.Namespace, model_cls: type) -> tuple[Any, Any]:
    """(TrainConfig, model config) from ``--config`` with the command-line overrides."""
    from grip.data.splits import read_split_mapping
    from grip.models.config import from_json
    from grip.train import TrainConfig

    data = read_split_mapping(args.config) if args.config is not None else {}
    unknown = sorted(set(data) - {"train", "model"})
    if unknown:
        raise ValueError(f"{args.config}: unknown sections {unknown} (expected 'train' and 'model')")
    train = from_json(TrainConfig, data.get("train") or {}, f"{args.config}: train")
    overrides = {"max_epochs": args.epochs, "batch_size": args.batch, "device": args.device, "seed": args.seed}
    overrides["half_weights"] = True if args.half else None
    train = dataclasses.replace(train, **{k: v for k, v in overrides.items() if v is not None})
    model = from_json(model_cls, data.get("model") or {}, f"{args.config}: model")
    return train, model


# -- running ----------------------------------------------------------------------------------------------


def rnet_inputs_folder(args: argparse.Namespace, body, ids: list[str]) -> Path:
    """RNet's input folder: made from ``--cnet`` unless a folder made from the same CNet file and shards exists."""
    from grip.files import sha256_file
    from grip.models import load_model
    from grip.models.verify import verify_weights
    from grip.train import rnet_inputs_from_cnet, sensor_config_from_shards

    folder = args.rnet_inputs or args.out / "rnet_inputs"
    made_from = {
        "cnet_sha256": sha256_file(args.cnet),
        "shards": str(Path(args.shards).resolve()),
        "sequences": sorted(ids),
        "perturbed": args.perturbed,
        "noise_std": args.noise_std,
    }
    marker = folder / RNET_INPUTS_MARKER
    if (folder / "index.json").is_file():
        stored = json.loads(marker.read_text()) if marker.is_file() else None
        if stored != made_from:
            raise ValueError(f"{folder}: holds RNet inputs made otherwise ({stored}); remove it or pass --rnet-inputs")
        return folder
    check = verify_weights(args.cnet, allow_unverified=args.allow_unverified_weights)
    if not check.verified:
        print(f"grip train rnet: warning: {check.problem}; used anyway (--allow-unverified-weights)", file=sys.stderr)
    cnet = load_model(args.cnet, body, sensor_config_from_shards(args.shards), kind="cnet")
    rnet_inputs_from_cnet(
        cnet,
        args.shards,
        folder,
        body,
        sequences=ids,
        n_perturbed=args.perturbed,
        noise_std=args.noise_std,
        progress=not args.no_progress,
    )
    marker.write_text(json.dumps(made_from, indent=1))
    return folder


def run(args: argparse.Namespace) -> int:
    from grip.body import load_body_model
    from grip.data.splits import resolve_splits
    from grip.models import ANetConfig, CNetConfig, RNetConfig
    from grip.train import train_anet, train_cnet, train_rnet

    model_cls = {"cnet": CNetConfig, "rnet": RNetConfig, "anet": ANetConfig}[args.network]
    trainer = {"cnet": train_cnet, "rnet": train_rnet, "anet": train_anet}[args.network]
    try:
        train_ids, val_ids = resolve_splits(args.shards, args.train_split, args.train_ids, args.val_ids)
        config, model_config = load_configs(args, model_cls)
        body = load_body_model(args.model, model_dir=args.smplx_dir, gender=args.gender)
        data = rnet_inputs_folder(args, body, train_ids + val_ids) if args.network == "rnet" else args.shards
        result = trainer(
            data,
            args.out,
            config,
            train_ids,
            val_ids,
            body,
            model_config,
            progress=not args.no_progress,
            resume=args.resume,
        )
    except FileExistsError as exc:  # a stored run in --out
        print(f"grip train {args.network}: {exc} (here: --resume)", file=sys.stderr)
        return 2
    except (ValueError, OSError, RuntimeError) as exc:  # bad ids, configs, files, spec mismatches, CUDA absent
        print(f"grip train {args.network}: {exc}", file=sys.stderr)
        return 2
    summary = {k: str(v) if isinstance(v, Path) else v for k, v in vars(result).items()}
    print(json.dumps({"network": args.network, "train": len(train_ids), "val": len(val_ids), **summary}, indent=1))
    return 0
