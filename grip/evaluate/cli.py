"""``grip metrics``, ``grip report``, ``grip evaluate``: the evaluation stages (``register``).

One sequence per call for ``metrics`` (the workflow runs it in parallel); ``report`` gathers a dataset's
results, ``evaluate`` writes the paper's tables on a test split. ``grip check-physics`` is the physics
stage's (``grip.physics.cli``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from grip.physics.cli import cli_error, stage_inputs


def register(sub: argparse._SubParsersAction) -> None:
    """Register the evaluation subcommands: ``metrics``, ``report``, ``evaluate``."""
    p = sub.add_parser(
        "metrics",
        help="hand metrics of one sequence (vs ground truth where there is one)",
        description="Penetration, contact ratio, jitter of the sequence's `pose` hands, and with "
        "ground truth (hands_gt, or --reference) MPVPE, MPJPE, CC, smoothness and timing errors; "
        "per-vertex contact frequencies into an .npz beside the JSON.",
    )
    p.add_argument("sequence", type=Path, help="canonical sequence file (.h5); its `pose` hands are evaluated")
    p.add_argument("--mesh", type=Path, required=True, help="cleaned object mesh (PLY)")
    p.add_argument("--out", type=Path, required=True, help="summary JSON")
    p.add_argument("--npz", type=Path, default=None, help="per-frame and heatmap arrays (default: --out with .npz)")
    p.add_argument("--reference", type=Path, default=None, help="sequence file holding the ground truth (hands_gt)")
    p.add_argument(
        "--input-hands",
        type=Path,
        default=None,
        help="the same sequence with its input hands (the file before upgrading): measured the same way, beside",
    )
    p.add_argument("--smplx-dir", default=None, help="SMPL-X model folder (SMPL-X sequences only)")
    p.set_defaults(func=cmd_metrics)

    p = sub.add_parser("report", help="dataset report: summary table, metric and physics plots, contact heatmaps")
    p.add_argument("--results", type=Path, required=True, help="results/<dataset>: holds metrics/ and physics/")
    p.add_argument("--dataset", required=True, help="dataset name (titles)")
    p.add_argument("--out", type=Path, required=True, help="report folder")
    p.add_argument(
        "--failures",
        type=Path,
        nargs="*",
        default=[],
        help="JSON {sequence: error} files (or with a 'failed' mapping) and log files",
    )
    p.add_argument("--curves", type=Path, nargs="*", default=[], help="training-curve PNGs to include")
    p.add_argument("--smplx-dir", default=None, help="SMPL-X model folder (heatmaps of SMPL-X results)")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser(
        "evaluate",
        help="the paper's tables on a test split with ground truth",
        description="Rows: ground truth, flat and mean input hands, nearest neighbour (--train-shards), "
        "the optimisation baseline (test-time grasp fitting per contact window), CNet, CNet+RNet, "
        "variants; columns per hand: MPVPE, MPJPE, CC, penetration, contact ratio, physics (5-step "
        "rule, 35-step displacement, 1 s hold), runtime; the ablation and future-frames tables from the "
        "variants; and the perturbation benchmark.",
    )
    p.add_argument("--sequences", type=Path, nargs="+", required=True, help="test sequence files with hands_gt")
    p.add_argument("--mesh-dir", type=Path, required=True, help="cleaned meshes (object_mesh's name or <object>.ply)")
    p.add_argument("--cnet", type=Path, required=True, help="CNet model file")
    p.add_argument("--rnet", type=Path, default=None, help="RNet model file (adds the CNet+RNet row)")
    p.add_argument(
        "--anet",
        type=Path,
        default=None,
        help="ANet model file: refines the translation perturbations (else RNet does)",
    )
    p.add_argument(
        "--variant",
        action="append",
        default=[],
        metavar="NAME=CNET_PATH",
        help="an ablation row: another CNet model file (repeatable)",
    )
    p.add_argument("--train-shards", type=Path, default=None, help="training shards (adds the nearest-neighbour row)")
    p.add_argument(
        "--train-split",
        default="train",
        help="the split of --train-shards the nearest neighbour "
        "searches (from each sequence's provenance; '' for every sequence)",
    )
    p.add_argument(
        "--split-file",
        type=Path,
        default=None,
        metavar="FILE",
        help="JSON/YAML split -> sequence ids, read instead of the provenance splits",
    )
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--every", type=int, default=3, help="physics: every N-th carried (and supported) frame")
    p.add_argument("--max-frames", type=int, default=40, help="physics: at most this many carried frames per sequence")
    p.add_argument(
        "--protocol", choices=("grip", "grasptta"), default="grip", help="physics protocol (see grip check-physics)"
    )
    p.add_argument("--no-perturbation", action="store_true", help="skip the perturbation benchmark (needs --rnet)")
    p.add_argument(
        "--no-optimisation",
        action="store_true",
        help="skip the optimisation baseline (TOCH-like test-time grasp fitting; slow)",
    )
    p.add_argument(
        "--refinement-only",
        action="store_true",
        help="only the perturbation and (with --anet) arm benchmarks: no method rows",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the perturbations")
    p.add_argument("--smplx-dir", default=None, help="SMPL-X model folder (SMPL-X sequences only)")
    p.add_argument(
        "--allow-unverified-weights",
        action="store_true",
        help="use model files that match neither their card.json sha256 nor their header digest (otherwise "
        "every file is verified, as in grip predict)",
    )
    p.set_defaults(func=cmd_evaluate)


def input_hand_metrics(evaluator, input_seq, path: Path) -> dict:
    """The metrics of the input hands of ``input_seq`` (same frames and object as the evaluated sequence)."""
    from grip.files import portable_path

    seq = evaluator.seq
    if input_seq.n_frames != seq.n_frames or input_seq.body_model != seq.body_model:
        raise ValueError(
            f"{path}: the input-hands file has {input_seq.n_frames} frames of {input_seq.body_model!r}, "
            f"the sequence {seq.n_frames} of {seq.body_model!r}"
        )
    summary = evaluator.evaluate(on=input_seq).summary
    keys = ("hands", "object_unheld_motion", "contact_source")
    return {"file": portable_path(path)} | {k: summary[k] for k in keys}


def cmd_metrics(args: argparse.Namespace) -> int:
    import time

    from grip.data.sequence import read_sequence
    from grip.evaluate.sequence import HandEvaluator, body_fit_summary
    from grip.files import portable_path, write_json, write_npz

    start = time.perf_counter()
    try:
        seq, body, mesh, distance = stage_inputs(args.sequence, args.mesh, args.smplx_dir)
        reference = read_sequence(args.reference) if args.reference else seq
        if args.reference and reference.hands_gt is None:
            raise ValueError(f"{args.reference}: the reference has no ground-truth hands (hands_gt)")
        evaluator = HandEvaluator(body, seq, mesh, distance, reference)
        result = evaluator.evaluate()
        summary = result.summary | {"reference": portable_path(args.reference) if args.reference else None}
        summary["body_fit"] = body_fit_summary(seq)
        if args.input_hands:
            summary["input_hands"] = input_hand_metrics(evaluator, read_sequence(args.input_hands), args.input_hands)
    except (ValueError, OSError) as exc:
        return cli_error("metrics", exc)
    write_npz(args.npz or args.out.with_suffix(".npz"), result.arrays)
    write_json(args.out, summary)
    print(
        json.dumps(
            {
                "sequence": summary["sequence"],
                "has_ground_truth": summary["has_ground_truth"],
                "seconds": round(time.perf_counter() - start, 3),
            }
        )
    )
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from grip.evaluate.report import write_report

    try:
        written = write_report(args.results, args.dataset, args.out, args.failures, args.curves, args.smplx_dir)
    except (ValueError, OSError) as exc:
        return cli_error("report", exc)
    print(json.dumps({"written": [str(p) for p in written]}, indent=1))
    return 0


OPTIMISATION_ROW = "optimisation (TOCH-like)"


def _variants(specs: list[str]) -> dict[str, Path]:
    """NAME=PATH strings -> {name: path}; ValueError for a malformed one."""
    out = {}
    for spec in specs:
        name, sep, path = spec.partition("=")
        if not sep or not name or not path:
            raise ValueError(f"--variant expects NAME=CNET_PATH, got {spec!r}")
        out[name] = Path(path)
    return out


def cmd_evaluate(args: argparse.Namespace) -> int:
    from grip.body import load_body_model
    from grip.evaluate.baselines import (
        NearestNeighbour,
        anet_refiner,
        ground_truth,
        pipeline_predictors,
        rnet_refiner,
        template_hands,
    )
    from grip.evaluate.tables import EvaluationConfig, load_test_items, run_evaluation

    try:
        variants = _variants(args.variant)
        items = load_test_items(args.sequences, args.mesh_dir)
        first = items[0].seq
        body = load_body_model(first.body_model, model_dir=args.smplx_dir, gender=first.gender)
        methods = {
            "ground truth": ground_truth,
            "input flat": template_hands(body, "flat"),
            "input mean": template_hands(body, "mean"),
        }
        if args.train_shards is not None and not args.refinement_only:
            from grip.data.splits import derived_splits, read_split_mapping

            if not args.train_split:
                splits = None
            elif args.split_file is not None:
                splits = read_split_mapping(args.split_file)
            else:
                splits = derived_splits(args.train_shards)
            if splits is not None and args.train_split not in splits:
                raise ValueError(f"--train-split {args.train_split!r}: the splits are {sorted(splits)}")
            train_ids = splits[args.train_split] if splits is not None else None
            methods["nearest neighbour"] = NearestNeighbour(body, args.train_shards, sequences=train_ids)
        if not args.no_optimisation and not args.refinement_only:
            from grip.evaluate.optimisation import GraspFitter

            methods[OPTIMISATION_ROW] = GraspFitter(body)
        allow = args.allow_unverified_weights
        model_rows = pipeline_predictors(args.cnet, args.rnet, variants, body, allow)
        with_refiner = args.rnet is not None and not args.no_perturbation
        refiner = rnet_refiner(args.cnet, args.rnet, body, allow) if with_refiner else None
        arm_refiner = anet_refiner(args.cnet, args.anet, body, allow) if with_refiner and args.anet else None
        from grip.physics.protocols import protocol_config

        config = EvaluationConfig(
            every=args.every,
            max_frames=args.max_frames,
            seed=args.seed,
            physics=protocol_config(args.protocol),
            protocol=args.protocol,
        )
        from grip.models import read_header

        models = {"CNet": read_header(args.cnet)["config"]}
        models |= {name: read_header(path)["config"] for name, path in variants.items()}
        if args.refinement_only:
            if refiner is None:
                raise ValueError("--refinement-only needs --rnet (and not --no-perturbation)")
            methods, model_rows, models = {}, {}, {}
        written = run_evaluation(body, items, methods | model_rows, refiner, args.out, config, models, arm_refiner)
    except (ValueError, OSError) as exc:  # ModelFileError, SpecMismatchError, MissingWeightsError among them
        return cli_error("evaluate", exc)
    print(json.dumps({"written": [str(p) for p in written]}, indent=1))
    return 0
