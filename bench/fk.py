"""Forward kinematics: the hand fast path against the full-body forward, same run.

Fast path = both hands' wrist + 15 finger joints and the 2 x 99 sampled vertices
(``HandPoser.pose``), batched over frames. Full body = Anny's own forward (warp
skinning of all 13,718 vertices). Random poses, float32, torch threads = cores.
"""

from __future__ import annotations

import os
import time

import torch

from bench.timing import best_rate
from grip.body.anny_backend import AnnyBody
from grip.geometry.rotations import axis_angle_to_matrix


def run(quick: bool = False) -> dict:
    torch.manual_seed(0)
    threads = torch.get_num_threads()
    start = time.perf_counter()
    body = AnnyBody(dtype=torch.float32)
    construct = time.perf_counter() - start
    shape = body.default_shape()
    start = time.perf_counter()
    poser = body.hand_poser(shape)
    poser_build = time.perf_counter() - start
    repeats = 3 if quick else 10
    hand_batch, body_batch = 1024, 64
    rotvec = 0.3 * torch.randn(hand_batch, body.n_joints, 3)
    rot = axis_angle_to_matrix(rotvec)
    transl = torch.randn(hand_batch, 3)
    with torch.no_grad():
        hand = best_rate(lambda: poser.pose(rot, transl), hand_batch, repeats)
        hand_small = best_rate(lambda: poser.pose(rot[:64], transl[:64]), 64, repeats)
        surfaces = best_rate(lambda: poser.surfaces(rot[:256], transl[:256]), 256, repeats)
        full = best_rate(lambda: body.forward(shape, rot[:body_batch], transl[:body_batch]), body_batch, repeats)
    return {
        "benchmark": "fk",
        "quick": quick,
        "torch_threads": threads,
        "cpu_count": os.cpu_count(),
        "hand_fk_frames_per_s": round(hand, 1),
        "hand_fk_batch": hand_batch,
        "hand_fk_frames_per_s_batch64": round(hand_small, 1),
        "hand_surfaces_frames_per_s_batch256": round(surfaces, 1),
        "full_body_frames_per_s": round(full, 1),
        "full_body_batch": body_batch,
        "fast_over_full": round(hand / full, 1),
        "anny_construction_s": round(construct, 3),
        "hand_poser_build_s": round(poser_build, 3),
    }
