"""Retargeting an SMPL-X dataset onto Anny and back: speed, wrist and fingertip errors, contact before and after.

``python -m bench retarget [--quick]``. The SMPL-X data: the shipped demo's Anny sequences posed on the
SMPL-X FORMAT FIXTURE (``tests/fixtures``: SMPL-X's layout built from Anny's geometry, not SMPL-X; the
licensed model cannot be had here), with their ground-truth fingers carried over (``smplx_like``,
``map_hands``). Then what the workflow does to an SMPL-X dataset: ``retarget_body`` (Anny fitted to the
SMPL-X joints) and ``map_hands`` (Anny's fingers mapped onto the SMPL-X hands; the ground truth stands in for
the generated fingers, so the contact it should have is known). Measured:

- ``body_fit_frames_per_s``, ``hand_map_frames_per_s``: frames over the seconds of each step, all sequences;
- ``wrist_position_mm``, ``wrist_angle_deg``: mean over hands and frames (hand frames of ``hand_frames``);
- ``fingertip_error_mm``: the mapped tips' distance to their targets, mean (and ``_max``), after the
  contact-aware last solve (``map_hands(distance=...)``); ``tip_contact_error_before_mm`` / ``_after_mm``: over
  the fingertips touching on Anny (or inside the object once mapped), the mean error of their distance to the
  surface against Anny's, before and after that solve; ``tip_moved_by_contact_solve_mm``: how far it moved them;
- ``penetration_before_cm3`` (Anny's hands on the fitted Anny body), ``penetration_after_cm3`` (the mapped
  hands on the SMPL-X body): exact penetration volume, mean over contact frames and hands; ``depth_*_mm``
  the maximum depth, ``contact_ratio_*`` the share of grasp frames touching.

Because the fixture shares Anny's geometry, the two bodies agree where real SMPL-X and Anny do not (joint
placement at the hips, neck and head, hand proportions): these errors are a floor, not a forecast.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from bench.physics import demo_items
from grip.body import load_body_model
from grip.data.input_hands import with_input_hands
from grip.evaluate.sequence import HandEvaluator
from grip.mesh.cleaned import distance_for_mesh, load_clean_mesh
from grip.retarget.body import retarget_body, smplx_like
from grip.retarget.hands import map_hands


def _contact(body, seq, mesh_path) -> dict[str, float]:
    hands = HandEvaluator(body, seq, load_clean_mesh(mesh_path), distance_for_mesh(mesh_path)).evaluate().summary
    per_hand = list(hands["hands"].values())

    def values(key: str) -> np.ndarray:  # None (no contact frame, no grasp) as NaN
        return np.array([np.nan if h[key] is None else h[key] for h in per_hand], dtype=float)

    return {
        "penetration_cm3": float(np.nanmean(values("penetration_exact_cm3_mean"))),
        "depth_mm": float(np.nanmax(values("penetration_depth_mm_max"))),
        "contact_ratio": float(np.nanmean(values("contact_ratio"))),
    }


def run(quick: bool = False) -> dict:
    from tests.fixtures.smplx_format_fixture import build_smplx_format_fixture

    n_sequences = 2 if quick else 5
    anny = load_body_model("anny", dtype=torch.float64)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "smplx"
        folder.mkdir()
        build_smplx_format_fixture(folder, anny)
        smplx = load_body_model("smplx", model_dir=folder, gender="neutral", dtype=torch.float64)
        for seq, mesh in tqdm(demo_items(Path(tmp))[:n_sequences], desc="retarget", unit="seq"):
            truth = with_input_hands(seq, anny, "gt")
            dataset = smplx_like(truth, anny, smplx)
            dataset = map_hands(truth, anny, dataset, smplx).sequence  # the ground-truth fingers on SMPL-X
            start = time.perf_counter()
            fitted = retarget_body(dataset, smplx, anny)
            body_seconds = time.perf_counter() - start
            on_anny = with_input_hands(fitted.sequence, anny, "gt")  # the generated hands' stand-in
            start = time.perf_counter()
            mapped = map_hands(on_anny, anny, dataset, smplx, distance=distance_for_mesh(mesh))
            hand_seconds = time.perf_counter() - start
            correction = mapped.contact_correction or {}
            rows.append(
                {
                    "frames": truth.n_frames,
                    "body_seconds": body_seconds,
                    "hand_seconds": hand_seconds,
                    "wrist_position_mm": float(fitted.wrist_position_mm.mean()),
                    "wrist_angle_deg": float(fitted.wrist_angle_deg.mean()),
                    "fingertip_error_mm": float(mapped.fingertip_error_mm.mean()),
                    "fingertip_error_max_mm": mapped.fingertip_error_max_mm,
                    "tip_contact_error_before_mm": correction.get("tip_distance_error_mm_before"),
                    "tip_contact_error_after_mm": correction.get("tip_distance_error_mm_after"),
                    "tip_moved_mm": correction.get("tip_moved_mm_mean"),
                    "before": _contact(anny, on_anny, mesh),
                    "after": _contact(smplx, mapped.sequence, mesh),
                }
            )
    frames_total = sum(r["frames"] for r in rows)

    def mean(key: str, side: str | None = None) -> float | None:
        values = [r[side][key] if side else r[key] for r in rows]
        values = np.array([np.nan if v is None else v for v in values], dtype=float)
        return None if np.isnan(values).all() else round(float(np.nanmean(values)), 4)

    return {
        "sequences": len(rows),
        "frames": frames_total,
        "body_fit_frames_per_s": round(frames_total / sum(r["body_seconds"] for r in rows), 2),
        "hand_map_frames_per_s": round(frames_total / sum(r["hand_seconds"] for r in rows), 2),
        "wrist_position_mm": mean("wrist_position_mm"),
        "wrist_angle_deg": mean("wrist_angle_deg"),
        "fingertip_error_mm": mean("fingertip_error_mm"),
        "fingertip_error_max_mm": round(max(r["fingertip_error_max_mm"] for r in rows), 3),
        "tip_contact_error_before_mm": mean("tip_contact_error_before_mm"),
        "tip_contact_error_after_mm": mean("tip_contact_error_after_mm"),
        "tip_moved_by_contact_solve_mm": mean("tip_moved_mm"),
        "penetration_before_cm3": mean("penetration_cm3", "before"),
        "penetration_after_cm3": mean("penetration_cm3", "after"),
        "depth_before_mm": mean("depth_mm", "before"),
        "depth_after_mm": mean("depth_mm", "after"),
        "contact_ratio_before": mean("contact_ratio", "before"),
        "contact_ratio_after": mean("contact_ratio", "after"),
    }
