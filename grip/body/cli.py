"""``grip body-info`` and ``grip body-assets``: the body models and their hands."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    """Register ``grip body-info`` and ``grip body-assets``."""
    p = sub.add_parser("body-info", help="describe a body model's hands (joints, samples, closed surfaces)")
    add_body_args(p)
    p.set_defaults(func=cmd_body_info)

    p = sub.add_parser("body-assets", help="regenerate the versioned Anny hand-asset file")
    p.add_argument("--out", default=None, help="output JSON (default: the packaged asset)")
    p.set_defaults(func=cmd_body_assets)


def add_body_args(p: argparse.ArgumentParser) -> None:
    """The body-model options: backend, SMPL-X folder, gender."""
    p.add_argument("--model", default="anny", choices=["anny", "smplx"], help="body-model backend")
    p.add_argument("--smplx-dir", default=None, help="folder with SMPLX_{NEUTRAL,MALE,FEMALE}.npz (SMPL-X only)")
    p.add_argument("--gender", default="neutral", choices=["neutral", "male", "female"])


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
