"""The contact projection's settings against each other: penetration, smoothness and physics per setting.

Workload: the shipped demo (``bench.physics.demo_items``; flat input hands, the shipped weights' CNet + RNet
once per sequence) and, without ``--quick``, the test split of the ``grip synth`` folder
``GRIP_BENCH_SYNTH_DIR`` names. Each setting of ``VARIANTS`` (``--quick``: the default and the one before it)
projects the same network hands (``grip.inference.projection``); ``HandEvaluator`` measures them against the
ground truth and ``check_sequence_physics`` (the calibrated protocol) checks at most 12 carried frames a
sequence (8 with ``--quick``), the ground truth's on the same frames.

Last line: ``{"demo": {name: figures}, "split": {...}}`` (``split`` only with a synth folder), figures as
``bench quality``'s (``penetration_over_gt``, ``max_depth_mm``, ``mpvpe_mm``, ``jitter_over_gt``,
``finger_step_p95_deg_contact``, ...) plus ``held_over_gt`` / ``rule_over_gt`` (the share of checked frames
held 1 s / stable under the 5-step rule, over the ground truth's) and ``ms_per_frame``.
"""

from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from bench.physics import demo_items, split_items
from bench.quality import _figures, _pooled, _rounded
from grip.body import load_body_model
from grip.data.input_hands import with_fingers, with_input_hands
from grip.data.posing import ground_truth_fingers
from grip.evaluate.sequence import HandEvaluator
from grip.geometry.rotations import matrix_to_axis_angle
from grip.inference import DEFAULT_WEIGHTS, Pipeline
from grip.inference.projection import ContactProjection, ProjectionConfig
from grip.mesh.cleaned import distance_for_mesh, load_clean_mesh
from grip.metrics import finger_steps
from grip.physics.sequence import check_sequence_physics

SESSION_19 = {"margin_mm": 1.0, "contact": 0.6, "contact_depth_mm": 0.5, "contact_band_mm": 2.0, "deep": 0.0}
VARIANTS: dict[str, dict] = {  # overrides of the default ProjectionConfig
    "default": {},
    "session_19": SESSION_19,
    "session_19_deep": SESSION_19 | {"deep": 10.0},
    "session_19_band_8mm": SESSION_19 | {"contact_band_mm": 8.0},
    "contact_0.6": {"contact": 0.6},
    "band_6mm": {"contact_band_mm": 6.0},
    "no_deep": {"deep": 0.0},
}
QUICK = ("default", "session_19")
KEYS = (
    "penetration_cm3",
    "penetration_over_gt",
    "max_depth_mm",
    "contact_ratio",
    "mpvpe_mm",
    "cc_mm",
    "jitter_over_gt",
    "finger_step_p95_deg",
    "finger_step_p95_deg_contact",
)


def run(quick: bool = False) -> dict:
    torch.set_num_threads(1)
    body = load_body_model("anny")
    networks = Pipeline.from_files(DEFAULT_WEIGHTS["cnet"], DEFAULT_WEIGHTS["rnet"], body=body)
    names = QUICK if quick else tuple(VARIANTS)
    projections = {n: ContactProjection(body, dataclasses.replace(ProjectionConfig(), **VARIANTS[n])) for n in names}
    with tempfile.TemporaryDirectory() as tmp:
        demo = demo_items(Path(tmp))
        items = demo + split_items(quick)
        readings = [
            _sequence(body, networks, projections, seq, path, 8 if quick else 12)
            for seq, path in tqdm(items, desc="projection settings", unit="seq")
        ]
    parts = {"demo": readings[: len(demo)]} | ({"split": readings[len(demo) :]} if len(readings) > len(demo) else {})
    return _rounded({part: {n: _summary(rs, n) for n in names} for part, rs in parts.items()})


def _sequence(body, networks: Pipeline, projections: dict, seq, mesh_path: Path, max_frames: int) -> dict:
    """One sequence's readings: the ground truth's and each setting's (summary, steps, physics flags)."""
    mesh, distance = load_clean_mesh(mesh_path), distance_for_mesh(mesh_path)
    flat = with_input_hands(seq, body, "flat")
    hands = networks.predict_sequence(flat, distance).hands
    evaluator = HandEvaluator(body, flat, mesh, distance, gt_sequence=seq)

    def reading(rotations: np.ndarray, seconds: float) -> dict:
        metrics = evaluator.evaluate(rotations)
        posed = with_fingers(flat, body, matrix_to_axis_angle(torch.as_tensor(rotations)).numpy(), {})
        _, arrays = check_sequence_physics(body, posed, mesh, distance, max_frames=max_frames)
        return {
            "summary": metrics.summary,
            "steps": finger_steps(rotations),
            "contact": metrics.arrays["contact"][:-1],
            "held": arrays["hold_stable"],
            "rule": arrays["rule_stable"],
            "seconds": seconds,
            "frames": seq.n_frames,
        }

    out = {"gt": reading(ground_truth_fingers(seq), 0.0)}
    for name, projection in projections.items():
        fingers, report = projection.project(flat, hands, distance)
        out[name] = reading(fingers.double().numpy(), report.seconds)
    return out


def _summary(readings: list[dict], name: str) -> dict:
    """One setting's figures over some sequences (module docstring)."""
    gt = _pooled([r["gt"]["summary"] for r in readings])
    own = [r[name] for r in readings]
    contact = [r["gt"]["contact"] for r in readings]
    figures = _figures([o["summary"] for o in own], gt, [o["steps"] for o in own], contact)
    out = {k: figures[k] for k in KEYS}
    for key in ("held", "rule"):
        share = np.concatenate([o[key] for o in own]).mean()
        out[f"{key}_over_gt"] = float(share / max(np.concatenate([r["gt"][key] for r in readings]).mean(), 1e-9))
    out["ms_per_frame"] = 1000 * sum(o["seconds"] for o in own) / max(sum(o["frames"] for o in own), 1)
    return out
