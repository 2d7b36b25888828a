"""``grip predict`` and ``grip predict-stage``: upgrade sequence files with GRIP's hands (CNet, RNet, ANet)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from grip.inference import DEFAULT_MIRROR, DEFAULT_WEIGHTS, MIRROR_MODES, WEIGHTS_DIR
from grip.paths import PACKAGE_DIR

if TYPE_CHECKING:
    from grip.models.verify import WeightsCheck

DESCRIPTION = f"""\
Generate both hands' finger poses for canonical sequence files (body motion + rigid object
motion, flat or mean input hands) and write each upgraded sequence as OUT/<input file name>:
the same file with the predicted fingers in body/pose (and, with --anet, the denoised
arms), hands_gt and everything else kept, the provenance naming the weights (sha256), the
config hash and the source file. Stages: [ANet: arm denoising] -> stage-1 sensors -> CNet
-> proximity recomputed on CNet's hands -> RNet -> contact projection (the fingers smoothed in
time, then moved out of the object; --no-projection: the networks' hands as they are). A
sequence that fails is reported and skipped; the exit status is 1 if any failed.

Packaged weights, in {WEIGHTS_DIR.relative_to(PACKAGE_DIR.parent)}/: cnet.safetensors (the default --cnet),
rnet.safetensors (used when present, unless --no-rnet), anet.safetensors (only with --anet).

Every model file is verified before it is used: against the sha256 that a card.json beside it
lists (the packaged weights' card), else against the content digest its own header holds (what
`grip train` writes). A file that fails, or that nothing can verify, stops the run naming the
expected and the actual hash, unless --allow-unverified-weights: then it is used with a warning
and the provenance says predict_weights_verified=false."""
ALLOW_HELP = (
    "use model files that do not match their card.json sha256 or header digest, or that nothing can verify "
    "(a warning; the provenance records weights_verified false)"
)


def register(sub: argparse._SubParsersAction) -> None:
    """Register this package's commands: ``grip predict`` and ``grip predict-stage``."""
    _add_predict(sub)
    _add_predict_stage(sub)


def _add_predict_stage(sub: argparse._SubParsersAction) -> None:
    """``grip predict-stage anet|cnet|rnet`` (``grip.inference.stages``)."""
    p = sub.add_parser("predict-stage", help="one pipeline stage, file to file (anet, cnet or rnet): the workflow's")
    p.add_argument("stage", choices=["anet", "cnet", "rnet"])
    p.add_argument("sequence", type=Path, help="canonical sequence file (its hands / arms are the stage's input)")
    p.add_argument("--out", type=Path, required=True, help="output sequence file")
    p.add_argument("--shards", type=Path, default=None, help="cnet: the sequence's stage-1 sensor shard folder")
    p.add_argument("--mesh", type=Path, default=None, help="anet, rnet: the cleaned object mesh")
    for kind in ("anet", "cnet", "rnet"):
        p.add_argument(f"--{kind}", type=Path, default=None, help=f"{kind.upper()} model file")
    p.add_argument("--batch", type=int, default=1024)
    p.add_argument("--smplx-dir", type=Path, default=None, help="SMPL-X model folder (weights trained for SMPL-X only)")
    p.add_argument("--allow-unverified-weights", action="store_true", help=ALLOW_HELP)
    _add_projection_options(p, "rnet: ")
    _add_mirror_option(p, "cnet, rnet: ")
    p.set_defaults(func=run_stage)


def _add_projection_options(p: argparse.ArgumentParser, prefix: str = "") -> None:
    """The contact projection's options (``grip.inference.projection.ProjectionConfig``)."""
    p.add_argument(
        "--no-projection",
        action="store_true",
        help=f"{prefix}the networks' hands as they are (no smoothing, no contact projection)",
    )
    p.add_argument(
        "--smooth-sigma",
        type=float,
        default=None,
        metavar="FRAMES",
        help="the fingers' temporal smoothing, a Gaussian's standard deviation in frames (default 3; 0: none)",
    )
    p.add_argument(
        "--projection-margin-mm",
        type=float,
        default=None,
        metavar="MM",
        help="finger depth inside the object left alone by the projection (default 1 mm)",
    )


def _add_mirror_option(p: argparse.ArgumentParser, prefix: str = "") -> None:
    """``--mirror`` (``Pipeline``'s ``mirror``)."""
    p.add_argument(
        "--mirror",
        choices=MIRROR_MODES,
        default=DEFAULT_MIRROR,
        help=f"{prefix}left: the left hand from a second pass on the mirror-image scene (the network's right "
        f"hand, mirrored back); average: both hands the mean of both passes; none: one pass (default {DEFAULT_MIRROR})",
    )


def _projection_config(args: argparse.Namespace):
    """The ``ProjectionConfig`` the options name, or None with ``--no-projection``."""
    from grip.inference.projection import ProjectionConfig

    if args.no_projection:
        return None
    given = {"smooth_sigma": args.smooth_sigma, "margin_mm": args.projection_margin_mm}
    return ProjectionConfig(**{k: v for k, v in given.items() if v is not None})


def _add_predict(sub: argparse._SubParsersAction) -> None:
    """``grip predict``."""
    p = sub.add_parser(
        "predict",
        help="generate both hands' finger poses for sequence files (CNet, RNet, optional ANet arm denoising)",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("sequences", nargs="+", type=Path, metavar="SEQUENCE_H5", help="canonical sequence files")
    p.add_argument("--out", type=Path, required=True, help="output folder for the upgraded sequence files")
    p.add_argument("--cnet", type=Path, default=None, help="CNet model file (default: the packaged weights)")
    p.add_argument("--rnet", type=Path, default=None, help="RNet model file (default: the packaged weights if present)")
    p.add_argument("--no-rnet", action="store_true", help="CNet's hands only (the 'w/o RNet' result)")
    p.add_argument(
        "--anet",
        nargs="?",
        const="default",
        default=None,
        metavar="PATH",
        help="denoise the arms with ANet first (PATH; without it the packaged weights)",
    )
    p.add_argument(
        "--mesh",
        type=Path,
        default=None,
        help="cleaned object mesh for every sequence (default: each file's object/mesh)",
    )
    p.add_argument("--batch", type=int, default=1024, help="frames per CNet / RNet batch")
    p.add_argument("--device", default="cpu", help="where the networks run: cpu, cuda or cuda:N (sensors: CPU)")
    p.add_argument(
        "--bf16",
        action="store_true",
        help="run the networks in bfloat16 (faster on CPUs with AMX and on GPUs; about 3 significant digits)",
    )
    p.add_argument(
        "--stream",
        action="store_true",
        help="run frame by frame as a stream (same outputs, measures the per-frame rate)",
    )
    p.add_argument("--smplx-dir", default=None, help="SMPL-X model folder (weights trained for SMPL-X only)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--allow-unverified-weights", action="store_true", help=ALLOW_HELP)
    _add_projection_options(p)
    _add_mirror_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import torch

    from grip.inference import Pipeline, body_for_weights, predict_many, resolve_weights
    from grip.models.verify import verify_weights

    allow = args.allow_unverified_weights
    try:
        cnet = resolve_weights("cnet", args.cnet)
        rnet = None if args.no_rnet else resolve_weights("rnet", args.rnet, required=args.rnet is not None)
        anet = None if args.anet is None else resolve_weights("anet", None if args.anet == "default" else args.anet)
        for path in (cnet, rnet, anet):  # before any header is read: a tampered file fails on its hash
            if path is not None:
                _warn_unverified("grip predict", verify_weights(path, allow_unverified=allow))
        body = body_for_weights(cnet, args.smplx_dir)
        dtype = torch.bfloat16 if args.bf16 else torch.float32
        pipeline = Pipeline.from_files(
            cnet,
            rnet,
            anet,
            body=body,
            device=args.device,
            batch_size=args.batch,
            dtype=dtype,
            allow_unverified=allow,
            projection=_projection_config(args),
            mirror=args.mirror,
        )
    except (ValueError, OSError, RuntimeError) as exc:  # missing or wrong model files, spec mismatches, no CUDA
        print(f"grip predict: {exc}", file=sys.stderr)
        return 2
    if rnet is None and not args.no_rnet:
        print(f"grip predict: no RNet weights ({DEFAULT_WEIGHTS['rnet']} absent): CNet's hands only", file=sys.stderr)
    report = predict_many(
        pipeline,
        args.sequences,
        args.out,
        args.mesh,
        stream=args.stream,
        progress=not args.no_progress,
        smplx_dir=args.smplx_dir,
    )
    for path, error in report.failed.items():
        print(f"FAIL  {path}: {error}", file=sys.stderr)
    summary = {
        "written": len(report.written),
        "failed": report.failed,
        "frames": report.frames,
        "frames_per_s": round(report.frames_per_s, 1),
        "seconds_per_stage": {k: round(v, 3) for k, v in report.timings.items()},
        "weights": {k: str(v) for k, v in (("cnet", cnet), ("rnet", rnet), ("anet", anet)) if v is not None},
        "weights_verified": pipeline.weights_verified,
        "out": str(args.out),
    }
    print(json.dumps(summary, indent=1))
    return 1 if report.failed else 0


def run_stage(args: argparse.Namespace) -> int:
    """``grip predict-stage``: one stage of ``grip.inference.stages``, file to file."""
    needs = {"cnet": ("shards", "cnet"), "rnet": ("mesh", "rnet"), "anet": ("mesh", "anet")}[args.stage]
    missing = [f"--{name}" for name in needs if getattr(args, name) is None]
    if missing:
        print(f"grip {args.command} {args.stage}: error: needs {' and '.join(missing)}", file=sys.stderr)
        return 2
    from grip.data.sequence import SequenceFormatError
    from grip.inference.stages import run_anet, run_cnet, run_rnet
    from grip.models.verify import verify_weights

    allow = args.allow_unverified_weights
    try:
        _warn_unverified("grip predict-stage", verify_weights(getattr(args, args.stage), allow_unverified=allow))
        if args.stage == "cnet":
            out = run_cnet(
                args.sequence, args.shards, args.cnet, args.out, args.batch, allow, args.smplx_dir, args.mirror
            )
        elif args.stage == "rnet":
            projection = _projection_config(args)
            out = run_rnet(
                args.sequence,
                args.mesh,
                args.rnet,
                args.out,
                args.batch,
                allow,
                args.smplx_dir,
                projection,
                args.mirror,
            )
        else:
            out = run_anet(args.sequence, args.mesh, args.anet, args.out, allow, args.smplx_dir)
    except (SequenceFormatError, ValueError, OSError, KeyError) as exc:
        print(f"grip {args.command}: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({"stage": args.stage, "out": str(out)}))
    return 0


def _warn_unverified(command: str, check: WeightsCheck) -> None:
    """One stderr line for a model file used unverified (``--allow-unverified-weights``)."""
    if not check.verified:
        print(f"{command}: warning: using UNVERIFIED weights: {check.problem}", file=sys.stderr)
