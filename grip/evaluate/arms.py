"""The arm-denoising benchmark: noisy arms before and after ANet, against the ground-truth arms.

Two kinds of noise, both drawn per frame (white) on copies of the test sequences:

* "arm": Gaussian axis-angle noise on the shoulders and elbows at multiples of the levels ANet is
  trained with in the paper (0.01 rad shoulders, 0.03 rad elbows; ``add_arm_noise``);
* "translation": the wrist displaced by a Gaussian offset through the shoulder
  (``add_hand_translation_noise``), the perturbation benchmark's translation rows.

Scores per sequence (``arm_errors``): the mean geodesic angle of the shoulders and of the elbows (deg)
and the mean wrist position error (mm, forward kinematics), over frames and both arms; pooled over the
test sequences per frame.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from grip.body.base import HANDS, BodyModel
from grip.data.sequence import Sequence
from grip.geometry.distance import MeshDistance
from grip.geometry.rotations import axis_angle_to_matrix, geodesic_angle, matrix_to_axis_angle, project_to_rotation
from grip.synth.noise import ArmNoise, add_arm_noise, add_hand_translation_noise

PAPER_ARM_NOISE = (0.01, 0.03)  # rad: shoulder, elbow (the paper's ANet training noise)
ARM_KEYS = ("shoulder_deg", "elbow_deg", "wrist_mm")

ArmRefiner = Callable[[Sequence, MeshDistance], Sequence]


def _wrists(body: BodyModel, seq: Sequence) -> torch.Tensor:
    """(T, 2, 3) wrist positions (left, right) by forward kinematics."""
    rot = seq.joint_rotations(body.dtype)
    rig = body.rig(torch.as_tensor(seq.shape, dtype=body.dtype))
    frames = rig.forward(rot, torch.as_tensor(seq.root_transl, dtype=body.dtype))
    return frames[:, [body.arm_joints(side).wrist for side in HANDS], :3, 3]


def arm_errors(
    body: BodyModel, seq: Sequence, truth: Sequence, truth_wrists: torch.Tensor | None = None
) -> dict[str, float]:
    """Mean shoulder and elbow angle errors (deg) and wrist position error (mm) of ``seq`` against ``truth``
    (the same frames), over frames and both arms; plus ``frames``. ``truth_wrists``: ``truth``'s (T, 2, 3)
    wrists when already computed."""
    if seq.n_frames != truth.n_frames:
        raise ValueError(f"{seq.sequence_id}: {seq.n_frames} frames against {truth.n_frames} of the ground truth")
    errors: dict[str, float] = {}
    for name, joint in (("shoulder_deg", "shoulder"), ("elbow_deg", "elbow")):
        index = [getattr(body.arm_joints(side), joint) for side in HANDS]
        a = seq.joint_rotations(joints=index)
        b = truth.joint_rotations(joints=index)
        errors[name] = float(torch.rad2deg(geodesic_angle(a, b)).mean())
    truth_wrists = _wrists(body, truth) if truth_wrists is None else truth_wrists
    wrist = (_wrists(body, seq) - truth_wrists).norm(dim=-1).mean()
    return errors | {"wrist_mm": 1000.0 * float(wrist), "frames": seq.n_frames}


def arm_perturbations(scales: tuple[float, ...], translations: tuple[float, ...]) -> list[tuple[str, str, float]]:
    """(label, kind, level): arm noise at ``scales`` times the paper's levels, then wrist translation noise (m)."""
    shoulder, elbow = PAPER_ARM_NOISE
    arms = [(f"arms {s:g}x ({s * shoulder:g} / {s * elbow:g} rad)", "arm", s) for s in scales]
    return arms + [(f"hand translation {t:g} m", "translation", t) for t in translations]


def perturbed_arms(body: BodyModel, seq: Sequence, kind: str, level: float, rng: np.random.Generator) -> Sequence:
    """A copy of ``seq`` with per-frame arm ("arm": ``level`` x the paper's levels) or wrist ("translation", m)
    noise."""
    if kind == "arm":
        shoulder, elbow = PAPER_ARM_NOISE
        return add_arm_noise(seq, body, ArmNoise(level * shoulder, level * elbow, 0.0), rng)
    if kind == "translation":
        return add_hand_translation_noise(seq, body, level, rng, per_frame=True)
    raise ValueError(f"arm perturbation kind is 'arm' or 'translation', got {kind!r}")


def pool(results: list[dict[str, float]]) -> dict[str, float]:
    """Per-frame weighted means of ``arm_errors`` results, and the total ``frames``."""
    frames = np.array([r["frames"] for r in results], dtype=float)
    pooled = {k: float(np.average([r[k] for r in results], weights=frames)) for k in ARM_KEYS}
    return pooled | {"frames": int(frames.sum())}


def smoothed_arms(body: BodyModel, seq: Sequence, frames: int = 5) -> Sequence:
    """A copy whose shoulders and elbows are the chordal mean of a centred window of ``frames`` input frames
    (edges: the frames that exist): the classical filter ANet has to beat."""
    joints = [j for side in HANDS for j in (body.arm_joints(side).shoulder, body.arm_joints(side).elbow)]
    rot = axis_angle_to_matrix(torch.as_tensor(seq.pose[:, [j - 1 for j in joints]]))  # (T, 4, 3, 3)
    half = frames // 2
    sums = torch.stack([rot[max(0, t - half) : t + half + 1].sum(0) for t in range(seq.n_frames)])
    pose = seq.pose.copy()
    pose[:, [j - 1 for j in joints]] = matrix_to_axis_angle(project_to_rotation(sums)).numpy()
    return dataclasses.replace(seq, pose=pose)


def arm_benchmark(
    body: BodyModel,
    items: list[tuple[Sequence, MeshDistance]],
    refiners: dict[str, ArmRefiner],
    scales: tuple[float, ...] = (1.0, 2.0),
    translations: tuple[float, ...] = (0.01,),
    seed: int = 0,
    progress: bool = True,
) -> dict[str, dict[str, Any]]:
    """``{label: {"kind", "level", "input": pooled, <refiner name>: pooled, ...}}``: each test sequence (with
    its mesh distance) perturbed, then refined by each of ``refiners`` (ANet, a filter), all scored against
    the unperturbed sequence."""
    labels = arm_perturbations(scales, translations)
    scored: dict[str, dict[str, list]] = {label: {"input": []} | {n: [] for n in refiners} for label, _, _ in labels}
    for s, (seq, distance) in enumerate(tqdm(items, desc="arms", unit="seq", disable=not progress)):
        wrists = _wrists(body, seq)
        for p, (label, kind, level) in enumerate(labels):
            noisy = perturbed_arms(body, seq, kind, level, np.random.default_rng([seed, 7, s, p]))
            scored[label]["input"].append(arm_errors(body, noisy, seq, wrists))
            for name, refine in refiners.items():
                scored[label][name].append(arm_errors(body, refine(noisy, distance), seq, wrists))
    return {
        label: {"kind": kind, "level": level} | {name: pool(v) for name, v in scored[label].items()}
        for label, kind, level in labels
    }


def arm_table(benchmark: dict[str, dict[str, Any]]) -> str:
    """Markdown: one line per perturbation and arms (the noisy input, then each refiner)."""
    header = ["perturbation", "arms", "shoulder (deg)", "elbow (deg)", "wrist (mm)"]
    fmt = {"shoulder_deg": "{:.2f}", "elbow_deg": "{:.2f}", "wrist_mm": "{:.1f}"}
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for label, row in benchmark.items():
        for name, scores in row.items():
            if isinstance(scores, dict):
                cells = [fmt[k].format(scores[k]) for k in ARM_KEYS]
                lines.append("| " + " | ".join([label, name, *cells]) + " |")
    return "\n".join(lines)
