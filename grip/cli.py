"""The ``grip`` command line: one subcommand per pipeline stage (as they are built)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _add_body_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", default="anny", choices=["anny", "smplx"], help="body-model backend")
    p.add_argument("--smplx-dir", default=None, help="folder with SMPLX_{NEUTRAL,MALE,FEMALE}.npz (SMPL-X only)")
    p.add_argument("--gender", default="neutral", choices=["neutral", "male", "female"])


def cmd_demo(args: argparse.Namespace) -> int:
    from grip.demo import run_demo

    summary = run_demo(args.out)
    print(json.dumps(summary, indent=2))
    return 0


def cmd_body_info(args: argparse.Namespace) -> int:
    import torch
    import trimesh

    from grip.body import HANDS, load_body_model

    body = load_body_model(args.model, model_dir=args.smplx_dir, gender=args.gender, dtype=torch.float64)
    rot = body.identity_rotations(1)
    poser = body.hand_poser()
    surfaces = poser.surfaces(rot, torch.zeros(1, 3, dtype=body.dtype))
    info = {"model": body.name, "joints": body.n_joints, "shape_dim": body.shape_dim, "hands": {}}
    for side, hand, verts in zip(HANDS, body.hands, surfaces, strict=True):
        mesh = trimesh.Trimesh(verts[0].numpy(), hand.surface_faces, process=False)
        info["hands"][side] = {
            "wrist_joint": body.joint_names[hand.wrist],
            "finger_joints": [body.joint_names[j] for j in hand.finger_joints],
            "samples": len(hand.sample_vertices),
            "surface_vertices": len(hand.surface_vertices),
            "watertight": bool(mesh.is_watertight),
            "volume_cm3": round(float(mesh.volume) * 1e6, 1),
        }
    print(json.dumps(info, indent=2))
    return 0


def cmd_body_assets(args: argparse.Namespace) -> int:
    from grip.body import hands
    from grip.body.anny_backend import ASSET_PATH, AnnyBody

    body = AnnyBody(assets=None)
    out = Path(args.out) if args.out else ASSET_PATH
    hands.save_assets(out, body.model_id, body.n_vertices, body.build_hand_assets())
    print(f"wrote {out}")
    return 0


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


def cmd_clean_mesh(args: argparse.Namespace) -> int:
    from grip.data.sequence import SequenceFormatError
    from grip.mesh.clean import CleanConfig, clean_mesh
    from grip.mesh.cleaned import MeshError

    config = CleanConfig(scale=args.scale, units=args.units, face_budget=args.face_budget,
                         max_hole_edges=args.max_hole_edges, merge_parts=not args.no_merge)  # fmt: skip
    report_path = args.report or str(Path(args.out).with_suffix(".json"))
    try:
        if args.from_sequence:
            from grip.dataset import raw_object_mesh

            args.src = raw_object_mesh(args.from_sequence)
        if args.src is None:
            print("error: give a mesh file or --from-sequence", file=sys.stderr)
            return 2
        report = clean_mesh(args.src, args.out, report_path, config)
    except (MeshError, SequenceFormatError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    summary = {k: report[k] for k in ("watertight", "volume_m3", "warnings") if k in report}
    print(json.dumps({"out": args.out, "report": report_path, **summary}, indent=2))
    return 0


def cmd_sensors(args: argparse.Namespace) -> int:
    from grip.data.shards import ShardConfig
    from grip.sensors import SensorConfig
    from grip.sensors.precompute import precompute_shards

    config = SensorConfig(hand_input=args.hand_input, n_future=args.future, n_ambient=args.ambient_points,
                          ambient_radius=args.ambient_radius, seed=args.seed)  # fmt: skip
    shard_config = ShardConfig(max_bytes=int(args.max_shard_mb * 2**20), compression=args.compression)
    paths = [Path(p) for p in args.sequences]
    if args.skip_indexed:
        from grip.sensors.precompute import unindexed

        paths = unindexed(paths, Path(args.skip_indexed))
        if not paths:
            print(json.dumps({"shards": [], "done": 0, "failed": {}, "skipped": len(args.sequences)}, indent=2))
            return 0
    report = precompute_shards(paths, Path(args.out), config,
                               Path(args.mesh) if args.mesh else None, shard_config,
                               smplx_dir=Path(args.smplx_dir) if args.smplx_dir else None)  # fmt: skip
    print(json.dumps({"shards": report.shards, "done": len(report.done), "failed": report.failed}, indent=2))
    return 1 if report.failed else 0


def cmd_render(args: argparse.Namespace) -> int:
    import torch

    from grip.body import load_body_model
    from grip.data.sequence import SequenceFormatError, read_sequence
    from grip.geometry.rotations import axis_angle_to_matrix
    from grip.render import RenderError
    from grip.render.preview import object_mesh_path, render_preview

    try:
        seq = read_sequence(args.sequence)
        body = load_body_model(seq.body_model, model_dir=args.smplx_dir, gender=seq.gender)
        rotations = seq.joint_rotations(body.dtype)
        if args.upgraded:
            upgraded = read_sequence(args.upgraded)
            output = upgraded.joint_rotations(body.dtype)
            label = "upgraded hands"
        elif seq.hands_gt is not None:
            gt = axis_angle_to_matrix(torch.as_tensor(seq.hands_gt, dtype=body.dtype))
            output, label = body.set_fingers(rotations, gt), "ground-truth hands"
        else:
            raise SequenceFormatError(args.sequence, "hands_gt/finger_rotvec", "absent: pass --upgraded FILE")
        mesh = args.mesh or object_mesh_path(seq, args.sequence)
        result = render_preview(body, seq, mesh, rotations, output, args.mp4, args.png,
                                size=(args.width, args.height), output_label=label)  # fmt: skip
    except (SequenceFormatError, RenderError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(result, indent=2))
    return 0


def cmd_ingest(args: argparse.Namespace) -> int:
    import yaml
    from tqdm import tqdm

    from grip.body.smplx_backend import SmplxModelError
    from grip.data.adapters import get_adapter, sequence_path
    from grip.data.sequence import SequenceFormatError, write_sequence

    options = {"smplx_dir": args.smplx_dir} if args.adapter in ("grab", "intercap", "behave") else {}
    for item in args.option or []:
        key, _, value = item.partition("=")
        options[key] = yaml.safe_load(value)
    adapter = get_adapter(args.adapter, **options)
    entries = adapter.list_sequences(args.root)
    if args.only:
        entries = [e for e in entries if e.id in set(args.only)]
    if not args.list and not args.out:
        print("error: --out is required unless --list is given", file=sys.stderr)
        return 2
    if args.list:
        for e in entries:
            print(f"{e.id}\t{e.object_id or ''}\t{e.subject or ''}\t{e.split or ''}\t{e.path}")
        return 0
    failed = {}
    for entry in tqdm(entries, desc=f"ingest {args.adapter}", unit="seq"):
        try:
            write_sequence(adapter.read(entry), sequence_path(args.out, entry.id))
        except (SequenceFormatError, SmplxModelError, ValueError, OSError) as exc:
            failed[entry.id] = str(exc)
            print(f"FAIL  {exc}", file=sys.stderr)
    print(json.dumps({"sequences": len(entries), "written": len(entries) - len(failed), "failed": failed}, indent=2))
    return 1 if failed else 0


def cmd_export(args: argparse.Namespace) -> int:
    from grip.body.smplx_backend import SmplxModelError
    from grip.data.sequence import SequenceFormatError
    from grip.export import ExportError, export_sequence

    try:
        out = export_sequence(args.sequence, args.format, args.out, source=args.source, smplx_dir=args.smplx_dir)
    except (ExportError, SequenceFormatError, SmplxModelError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({"out": str(out), "format": args.format}, indent=2))
    return 0


def _add_package_parsers(sub: argparse._SubParsersAction) -> None:
    """The subcommands registered by their packages' CLI modules (argparse and stdlib imports only)."""
    from grip.dataset_cli import add_parsers as add_dataset
    from grip.evaluate.cli import add_parsers as add_evaluate
    from grip.inference.cli import add_parsers as add_inference  # grip predict, grip train
    from grip.inference.cli import add_stage_parser as add_stages
    from grip.synth.cli import add_parser as add_synth
    from grip.transfer_cli import add_parser as add_transfer

    for add in (add_synth, add_inference, add_evaluate, add_dataset, add_stages, add_transfer):
        add(sub)


class _VersionAction(argparse._VersionAction):
    """``--version`` that looks the version up only when asked (importlib.metadata is slow to import)."""

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        from grip import __version__

        self.version = f"grip {__version__}"
        super().__call__(parser, namespace, values, option_string)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="grip", description=__doc__)
    parser.add_argument("--version", action=_VersionAction)
    sub = parser.add_subparsers(dest="command", required=True, metavar="<stage>")

    p = sub.add_parser("demo", help="run the embedded demo (body model, sequence file, hand fast path, figure)")
    p.add_argument("--out", default="results/demo/demo", help="output folder")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("body-info", help="describe a body model's hands (joints, samples, closed surfaces)")
    _add_body_args(p)
    p.set_defaults(func=cmd_body_info)

    p = sub.add_parser("body-assets", help="regenerate the versioned Anny hand-asset file")
    p.add_argument("--out", default=None, help="output JSON (default: the packaged asset)")
    p.set_defaults(func=cmd_body_assets)

    p = sub.add_parser("ingest", help="convert a dataset (generic, GRAB, InterCap, MoGaze, BEHAVE) to canonical files")
    p.add_argument("--adapter", required=True, choices=["generic", "grab", "intercap", "mogaze", "behave"])
    p.add_argument("--option", action="append", metavar="KEY=VALUE",
                   help="an adapter option (repeatable), e.g. mesh_dir=/data/mogaze/meshes")  # fmt: skip
    p.add_argument("--root", required=True, help="the dataset's root folder")
    p.add_argument("--out", default=None, help="output folder for <sequence id>.h5 files")
    p.add_argument("--smplx-dir", default=None, help="SMPL-X model folder (GRAB, InterCap: hand PCA basis)")
    p.add_argument("--only", nargs="*", default=None, help="sequence ids to convert (default: all)")
    p.add_argument("--list", action="store_true", help="only list the sequences (id, object, subject, split, path)")
    p.set_defaults(func=cmd_ingest)

    p = sub.add_parser("clean-mesh", help="clean an object mesh (pymeshlab): repair, merge parts, orient, scale")
    p.add_argument("src", nargs="?", default=None, help="input mesh (OBJ, STL, PLY, OFF)")
    p.add_argument("--from-sequence", default=None, help="clean the object mesh this canonical sequence file names")
    p.add_argument("--out", required=True, help="output PLY")
    p.add_argument("--report", default=None, help="JSON report (default: next to --out)")
    p.add_argument("--scale", type=float, default=1.0, help="scale after unit conversion (e.g. the URDF scale)")
    p.add_argument("--units", default="m", choices=["m", "cm", "mm"], help="units of the input file")
    p.add_argument("--face-budget", type=int, default=None, help="decimate to at most this many faces")
    p.add_argument("--max-hole-edges", type=int, default=100, help="close holes up to this boundary size")
    p.add_argument("--no-merge", action="store_true", help="keep overlapping parts separate")
    p.set_defaults(func=cmd_clean_mesh)

    p = sub.add_parser("sensors", help="precompute the hand sensors of sequences into HDF5 shards")
    p.add_argument("sequences", nargs="+", help="canonical sequence files (.h5)")
    p.add_argument("--out", required=True, help="shard folder")
    p.add_argument("--mesh", default=None, help="cleaned object mesh (default: each file's object/mesh)")
    p.add_argument("--hand-input", default="mean", choices=["flat", "mean", "sequence"],
                   help="stage-1 hands: flat, the model's mean hand, or the file's own fingers")  # fmt: skip
    p.add_argument("--future", type=int, default=10, help="future frames of the future cues")
    p.add_argument("--ambient-points", type=int, default=1024)
    p.add_argument("--ambient-radius", type=float, default=0.2, help="metres")
    p.add_argument("--seed", type=int, default=0, help="seed of the ambient point sample")
    p.add_argument("--max-shard-mb", type=float, default=1024.0)
    p.add_argument("--compression", default="gzip", choices=["lzf", "gzip", "none"])
    p.add_argument("--smplx-dir", default=None, help="SMPL-X model folder (SMPL-X sequences only)")
    p.add_argument("--skip-indexed", default=None, metavar="FOLDER",
                   help="skip sequences already in a shard index under FOLDER (extend a training set)")  # fmt: skip
    p.set_defaults(func=cmd_sensors)

    p = sub.add_parser("render", help="render a sequence: side-by-side MP4 (input vs upgraded hands), contact sheet")
    p.add_argument("sequence", help="canonical sequence file (.h5) with the input hands")
    p.add_argument("--upgraded", default=None, help="sequence file with the upgraded hands (default: its ground truth)")
    p.add_argument("--mesh", default=None, help="object mesh (default: the file's object/mesh)")
    p.add_argument("--mp4", default=None, help="output MP4")
    p.add_argument("--png", default=None, help="output contact sheet PNG")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--smplx-dir", default=None, help="SMPL-X model folder (SMPL-X sequences only)")
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("export", help="write an upgraded sequence in its source format, next to the raw data")
    p.add_argument("sequence", help="upgraded canonical sequence file (.h5)")
    p.add_argument("--format", default="hdf5", choices=["grab", "intercap", "generic", "hdf5"])
    p.add_argument("--out", required=True, help="output file (intercap: the segment folder for res_1/res_2.pkl)")
    p.add_argument("--source", default=None, help="the raw dataset file (default: from the sequence's provenance)")
    p.add_argument("--smplx-dir", default=None, help="SMPL-X model folder (grab, intercap: the hand PCA basis)")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("validate", help="validate canonical sequence files (schema v1)")
    p.add_argument("files", nargs="+", help="sequence .h5 files")
    p.set_defaults(func=cmd_validate)
    _add_package_parsers(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
