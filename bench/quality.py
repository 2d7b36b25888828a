"""Quality of the shipped weights' hands: penetration, contact, physics, smoothness, left against right.

Workload: the shipped demo dataset (``data/demo``, its meshes cleaned as the workflow cleans them; flat input
hands), and with ``GRIP_BENCH_SYNTH_DIR`` (full run only) the test sequences of that ``grip synth`` folder.
Five hand sets on each sequence, all measured by ``grip.evaluate.sequence.HandEvaluator`` against the
ground truth (``hands_gt``): ``gt``, ``cnet`` (CNet alone), ``networks`` (CNet + RNet), ``grip`` (what
``grip predict`` and the workflow write: CNet + RNet, then the default contact projection,
``grip.inference.projection``) and ``mirror`` (CNet + RNet with the mirror pass for the left hand).
Physics (``check_sequence_physics``, the calibrated ``grip`` protocol, at
most 8 carried frames per sequence with ``--quick``, else 12) for ``gt``, ``networks`` and ``grip``.

Keys of the last line (``grip``'s hands unless prefixed): ``penetration_cm3`` and ``penetration_gt_cm3``
(exact volume, mean over contact frames, pooled over hands and sequences by contact frames),
``penetration_over_gt``, ``max_depth_mm`` (the deepest vertex of any frame), ``contact_ratio`` (pooled by
grasp frames), ``left_over_right_cc`` and ``left_over_right_mpvpe`` (pooled left over pooled right),
``mpvpe_mm`` (both hands), ``physics_share_over_gt`` (the share of checked carried frames held 1 s, over the
ground truth's on its own frames) and ``physics_rule_share_over_gt`` (the 5-step rule's), ``jitter_over_gt``
(pooled jitter over the ground truth's), ``finger_step_p95_deg`` (the larger hand's 95th percentile over all
frames of the largest finger-joint rotation from one frame to the next; ``_free`` / ``_contact``: over the
frames each hand is free of / touching the object). The same keys with ``networks_`` for CNet + RNet alone,
and (without physics) with ``mirror_`` for CNet + RNet with ``mirror="left"`` (the left hand from the mirror-image
pass, ``grip.sensors.mirror``; no projection);
``symmetric_left_over_right_cc`` and ``symmetric_left_over_right_mpvpe``: ``grip``'s left over right on the
sequences plus their mirror images (``grip.data.mirror``: each hand meets the same contacts, so what is left is
the networks' own asymmetry, not which hand the sequences use); ``projection_ms_per_frame`` and
``projection_mean_change_deg``; ``penetration_by_phase`` (stage -> phase ->
left / right, cm^3) and ``penetration_by_object`` (object -> stage, cm^3): where the penetration comes from.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import torch
import trimesh
from tqdm import tqdm

from bench.physics import bench_items
from grip.body import load_body_model
from grip.data.input_hands import with_fingers, with_input_hands
from grip.data.mirror import mirror_mesh_arrays, mirror_sequence
from grip.data.posing import ground_truth_fingers
from grip.data.sequence import PHASES
from grip.evaluate.sequence import HandEvaluator
from grip.evaluate.tables import HAND_WEIGHTS, aggregate
from grip.geometry.distance import MeshDistance
from grip.geometry.rotations import matrix_to_axis_angle
from grip.inference import DEFAULT_WEIGHTS, Pipeline
from grip.inference.projection import ContactProjection, ProjectionConfig
from grip.mesh.cleaned import distance_for_mesh, load_clean_mesh
from grip.metrics import finger_steps
from grip.physics.sequence import check_sequence_physics

SETS = ("gt", "cnet", "networks", "grip", "mirror")
PHYSICS_SETS = ("gt", "networks", "grip")
SIDES = ("left", "right")


def run(quick: bool = False) -> dict:
    torch.set_num_threads(1)
    max_frames = 8 if quick else 12
    body = load_body_model("anny")
    networks = Pipeline.from_files(DEFAULT_WEIGHTS["cnet"], DEFAULT_WEIGHTS["rnet"], body=body)
    mirrored = Pipeline.from_files(DEFAULT_WEIGHTS["cnet"], DEFAULT_WEIGHTS["rnet"], body=body, mirror="left")
    projection = ContactProjection(body, ProjectionConfig())
    summaries: dict[str, list[dict]] = {k: [] for k in SETS}
    steps: dict[str, list[np.ndarray]] = {k: [] for k in SETS}
    contact: list[np.ndarray] = []
    held: dict[str, list[np.ndarray]] = {k: [] for k in PHYSICS_SETS}
    rule: dict[str, list[np.ndarray]] = {k: [] for k in PHYSICS_SETS}
    by_phase: dict[str, dict[str, list[list[float]]]] = {k: {p: [[], []] for p in PHASES} for k in SETS}
    projection_seconds, frames, change_sum, changed_frames = 0.0, 0, 0.0, 0
    mirrored_summaries: list[dict] = []
    with tempfile.TemporaryDirectory() as tmp:
        items = bench_items(Path(tmp), quick)
        for seq, mesh_path in tqdm(items, desc="quality", unit="seq"):
            mesh, distance = load_clean_mesh(mesh_path), distance_for_mesh(mesh_path)
            flat = with_input_hands(seq, body, "flat")
            prediction = networks.predict_sequence(flat, distance)
            final, report = projection.project(flat, prediction.hands, distance)
            projection_seconds, frames = projection_seconds + report.seconds, frames + seq.n_frames
            change_sum += sum(report.mean_change_deg[h] * report.frames[h] for h in range(2))
            changed_frames += sum(report.frames)
            fingers = {
                "gt": ground_truth_fingers(seq),
                "cnet": prediction.hands_cnet.double().numpy(),
                "networks": prediction.hands.double().numpy(),
                "grip": final.double().numpy(),
                "mirror": mirrored.predict_sequence(flat, distance).hands.double().numpy(),
            }
            mirrored_summaries.append(_mirror_image_summary(body, seq, mesh, networks, projection))
            evaluator = HandEvaluator(body, flat, mesh, distance, gt_sequence=seq)
            for kind, rotations in fingers.items():
                metrics = evaluator.evaluate(rotations)
                summaries[kind].append(metrics.summary)
                steps[kind].append(finger_steps(rotations))
                _phase_penetration(by_phase[kind], metrics.arrays, seq.phase)
                if kind == "gt":
                    contact.append(metrics.arrays["contact"][:-1])
                if kind in PHYSICS_SETS:
                    rotvec = matrix_to_axis_angle(torch.as_tensor(rotations)).numpy()
                    hands = with_fingers(flat, body, rotvec, {"input_hands": kind})
                    _, arrays = check_sequence_physics(body, hands, mesh, distance, max_frames=max_frames)
                    held[kind].append(arrays["hold_stable"])
                    rule[kind].append(arrays["rule_stable"])
    out = {"sequences": len(items), "max_frames": max_frames, "projection": ProjectionConfig().to_json()}
    gt = _pooled(summaries["gt"])
    for kind, prefix in (("grip", ""), ("networks", "networks_"), ("mirror", "mirror_")):
        out |= {f"{prefix}{k}": v for k, v in _figures(summaries[kind], gt, steps[kind], contact).items()}
        if kind not in PHYSICS_SETS:
            continue
        out[f"{prefix}physics_share_over_gt"] = _share(held[kind]) / max(_share(held["gt"]), 1e-9)
        out[f"{prefix}physics_rule_share_over_gt"] = _share(rule[kind]) / max(_share(rule["gt"]), 1e-9)
    symmetric = _pooled(summaries["grip"] + mirrored_summaries)["hands"]
    for key in ("cc", "mpvpe"):
        out[f"symmetric_left_over_right_{key}"] = symmetric["left"][f"{key}_mm"] / symmetric["right"][f"{key}_mm"]
    out["gt_hold_share"], out["gt_rule_share"] = _share(held["gt"]), _share(rule["gt"])
    out["hold_share"], out["rule_share"] = _share(held["grip"]), _share(rule["grip"])
    out["cnet_penetration_cm3"] = _figures(summaries["cnet"], gt, steps["cnet"], contact)["penetration_cm3"]
    out["projection_ms_per_frame"] = 1000 * projection_seconds / max(frames, 1)
    out["projection_mean_change_deg"] = change_sum / max(changed_frames, 1)  # per joint, over the hand-frames moved
    out["penetration_by_phase"] = {
        kind: {p: [_mean(v) for v in sides] for p, sides in phases.items() if any(sides)}
        for kind, phases in by_phase.items()
    }
    out["penetration_by_object"] = _by_object(summaries)
    return _rounded(out)


def _mirror_image_summary(body, seq, mesh, networks: Pipeline, projection: ContactProjection) -> dict:
    """``grip``'s hands on the mirror image of ``seq`` (body, hands and object reflected: ``grip.data.mirror``),
    measured against its ground truth: the summary of ``HandEvaluator``."""
    vertices, faces = mirror_mesh_arrays(mesh.vertices, mesh.faces)
    mirrored, distance = mirror_sequence(seq, body), MeshDistance.build(vertices, faces)
    flat = with_input_hands(mirrored, body, "flat")
    hands, _ = projection.project(flat, networks.predict_sequence(flat, distance).hands, distance)
    evaluator = HandEvaluator(
        body, flat, trimesh.Trimesh(vertices, faces, process=False), distance, gt_sequence=mirrored
    )
    return evaluator.evaluate(hands.double().numpy()).summary


def _figures(summaries: list[dict], gt: dict, steps: list[np.ndarray], contact: list[np.ndarray]) -> dict:
    """The headline figures of one hand set (module docstring)."""
    pooled = _pooled(summaries)
    hands, gt_hands = pooled["hands"], gt["hands"]
    steps_all, contact_all = np.concatenate(steps), np.concatenate(contact)
    figures = {
        "penetration_cm3": _weighted(pooled, "penetration_exact_cm3_mean"),
        "penetration_gt_cm3": _weighted(gt, "penetration_exact_cm3_mean"),
        "max_depth_mm": max(s["hands"][side]["penetration_depth_mm_max"] for s in summaries for side in SIDES),
        "contact_ratio": _weighted(pooled, "contact_ratio"),
        "mpvpe_mm": _weighted(pooled, "mpvpe_mm"),
        "left_over_right_cc": hands["left"]["cc_mm"] / hands["right"]["cc_mm"],
        "left_over_right_mpvpe": hands["left"]["mpvpe_mm"] / hands["right"]["mpvpe_mm"],
        "jitter_over_gt": _weighted(pooled, "jitter_mm_s3") / _weighted(gt, "jitter_mm_s3"),
        "cc_mm": {side: hands[side]["cc_mm"] for side in SIDES},
        "jitter_over_gt_per_hand": {s: hands[s]["jitter_mm_s3"] / gt_hands[s]["jitter_mm_s3"] for s in SIDES},
    }
    figures["penetration_over_gt"] = figures["penetration_cm3"] / figures["penetration_gt_cm3"]
    for suffix, mask in (("", np.ones_like(contact_all)), ("_free", ~contact_all), ("_contact", contact_all)):
        per_hand = [np.percentile(steps_all[mask[:, h], h], 95) for h in range(2) if mask[:, h].any()]
        figures[f"finger_step_p95_deg{suffix}"] = float(max(per_hand)) if per_hand else None
    return figures


def _pooled(summaries: list[dict]) -> dict:
    """The ``aggregate`` record of sequence summaries (per-hand means pooled by their counts)."""
    return aggregate([s | {"physics": None, "unheld": s.get("object_unheld_motion")} for s in summaries])


def _weighted(record: dict, key: str) -> float:
    """Both hands' pooled value of ``key`` in an ``aggregate`` record (weighted by the key's count)."""
    weight = HAND_WEIGHTS[key]
    values = [(record["hands"][s][key], record["hands"][s][weight]) for s in SIDES]
    values = [(v, w) for v, w in values if v is not None and w]
    return float(np.average([v for v, _ in values], weights=[w for _, w in values])) if values else float("nan")


def _phase_penetration(target: dict, arrays: dict, phases: np.ndarray | None) -> None:
    """Append each contact frame's exact penetration (cm^3) to its phase and hand."""
    if phases is None:
        return
    for h in range(2):
        for p, name in enumerate(PHASES):
            mask = arrays["contact"][:, h] & (phases == p)
            target[name][h] += arrays["penetration_exact"][mask, h].tolist()


def _by_object(summaries: dict[str, list[dict]]) -> dict[str, dict[str, float]]:
    """Object -> hand set -> the pooled penetration (cm^3) of its sequences."""
    objects = sorted({s["object_id"] for s in summaries["gt"]})
    return {
        obj: {
            kind: _weighted(_pooled([s for s in rows if s["object_id"] == obj]), "penetration_exact_cm3_mean")
            for kind, rows in summaries.items()
        }
        for obj in objects
    }


def _share(flags: list[np.ndarray]) -> float:
    joined = np.concatenate(flags) if flags else np.zeros(0, dtype=bool)
    return float(joined.mean()) if len(joined) else float("nan")


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def _rounded(value):
    if isinstance(value, float):
        return round(value, 4) if np.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _rounded(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_rounded(v) for v in value]
    return value
