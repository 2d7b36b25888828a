"""Physics: does the calibrated reading pass ground truth and fail flat hands, and what does a checked frame cost?

Workload: the shipped demo dataset (``data/demo``, generic format, its meshes cleaned as the workflow cleans
them), three hand sets on the same frames: the ground truth (``hands_gt``), the flat input hands, and the
shipped weights' CNet + RNet hands (the inference pipeline run here). Each sequence is checked with
``grip.physics.sequence.check_sequence_physics`` under the default ``grip`` protocol: carried frames (a hand
touches the object, which is off its support; one in 3, at most ``max_frames``) and supported frames (the
support present). ``--quick``: at most 8 carried frames per sequence; the full run: 12 (the model card's
evaluation setting), plus the sequences of ``sequences/test`` of a ``grip synth`` folder named by
``GRIP_BENCH_SYNTH_DIR`` when that is set (the test split of the shipped weights, regenerated with
``grip synth``; see bench/README.md).

Keys: ``gt_rule_share``, ``gt_hold_share``, ``flat_rule_share``, ``flat_hold_share``, ``model_rule_share``,
``model_hold_share`` (shares of checked carried frames), the same with ``_supported`` for the supported frames,
``carried_checked`` / ``supported_checked`` per hand set, ``seconds_per_checked_frame`` (physics time over all
frames checked, carried and supported, of the three sets), ``protocol`` and ``sequences``; that time split into
``stepping_seconds_per_checked_frame`` (inside pybullet's ``stepSimulation``: the same work for the same worlds,
so what moves it between runs is the machine's load) and ``setup_seconds_per_checked_frame`` (the rest: posing,
distances, building each world, the per-sequence and per-object setup), the part code changes move.
The early end of a settled hold (``PhysicsConfig.rest_steps``): every check also runs with every step
(``rest_steps`` 0) on the same frames, first: ``exact_seconds_per_checked_frame``, ``rest_stop_speedup`` (exact time
over the protocol's; the exact run pays the per-sequence caches' first builds), ``rest_stop_stepping_speedup``
(stepping alone, free of that), ``verdict_differences`` (every checked frame whose rule or hold verdict differs, named:
sequence, hand set, frame, reading) and ``max_hold_travel_change_mm``.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pybullet
from tqdm import tqdm

from grip.body import load_body_model
from grip.data.adapters import get_adapter
from grip.data.input_hands import with_fingers, with_input_hands
from grip.data.sequence import Sequence, read_sequence
from grip.geometry.rotations import matrix_to_axis_angle
from grip.inference import DEFAULT_WEIGHTS, Pipeline
from grip.mesh.clean import clean_mesh
from grip.mesh.cleaned import distance_for_mesh, load_clean_mesh
from grip.physics.protocols import DEFAULT_PROTOCOL, protocol_config
from grip.physics.sequence import check_sequence_physics

DEMO = Path(__file__).resolve().parents[1] / "data" / "demo"
KINDS = ("gt", "flat", "model")


def demo_items(folder: Path) -> list[tuple[Sequence, Path]]:
    """The demo's sequences and their meshes, cleaned into ``folder``."""
    adapter = get_adapter("generic")
    items = []
    for entry in adapter.list_sequences(DEMO):
        mesh = folder / f"{entry.object_id}.ply"
        if not mesh.exists():
            clean_mesh(DEMO / "meshes" / f"{entry.object_id}.ply", mesh)
        items.append((adapter.read(entry), mesh))
    return items


def synth_items(synth_dir: Path) -> list[tuple[Sequence, Path]]:
    """The test sequences of a ``grip synth`` folder and their cleaned meshes."""
    items = []
    for path in sorted((synth_dir / "sequences" / "test").glob("*.h5")):
        seq = read_sequence(path)
        items.append((seq, synth_dir / "meshes" / f"{seq.object_id}.ply"))
    return items


def bench_items(folder: Path, quick: bool) -> list[tuple[Sequence, Path]]:
    """The demo's sequences (meshes cleaned into ``folder``), and without ``quick`` the test split of the
    ``grip synth`` folder ``GRIP_BENCH_SYNTH_DIR`` names, if it is set."""
    return demo_items(folder) + split_items(quick)


def split_items(quick: bool) -> list[tuple[Sequence, Path]]:
    """Without ``quick``, the test split of the ``grip synth`` folder ``GRIP_BENCH_SYNTH_DIR`` names (if set)."""
    synth = os.environ.get("GRIP_BENCH_SYNTH_DIR")
    return synth_items(Path(synth)) if synth and not quick else []


def hand_sets(body, pipeline: Pipeline, seq: Sequence, distance) -> dict[str, Sequence]:
    """The sequence with the ground-truth, flat and CNet + RNet hands as its ``pose`` fingers."""
    flat = with_input_hands(seq, body, "flat")
    predicted = pipeline.predict_sequence(flat, distance).hands.double()
    model = with_fingers(flat, body, matrix_to_axis_angle(predicted).numpy(), {"input_hands": "model"})
    return {"gt": with_input_hands(seq, body, "gt"), "flat": flat, "model": model}


@contextmanager
def stepping_clock() -> Iterator[list[float]]:
    """Seconds spent in ``pybullet.stepSimulation`` during the block, in a one-element list (``grip.physics``
    calls it through the module, so the wrapper sees every step)."""
    step, total = pybullet.stepSimulation, [0.0]

    def timed(*args, **kwargs):
        start = time.perf_counter()
        try:
            return step(*args, **kwargs)
        finally:
            total[0] += time.perf_counter() - start

    pybullet.stepSimulation = timed
    try:
        yield total
    finally:
        pybullet.stepSimulation = step


def run(quick: bool = False) -> dict:
    max_frames = 8 if quick else 12
    body = load_body_model("anny")
    pipeline = Pipeline.from_files(DEFAULT_WEIGHTS["cnet"], DEFAULT_WEIGHTS["rnet"], body=body)
    arrays_of: dict[str, list[dict[str, np.ndarray]]] = {kind: [] for kind in KINDS}
    exact = dataclasses.replace(protocol_config(DEFAULT_PROTOCOL), rest_steps=0)
    seconds, exact_seconds, exact_stepping, checked = 0.0, 0.0, 0.0, 0
    differences: list[str] = []
    travel_change = 0.0
    with tempfile.TemporaryDirectory() as tmp, stepping_clock() as stepping:
        items = bench_items(Path(tmp), quick)
        for seq, mesh_path in tqdm(items, desc="physics", unit="seq"):
            mesh, distance = load_clean_mesh(mesh_path), distance_for_mesh(mesh_path)
            for kind, hands in hand_sets(body, pipeline, seq, distance).items():
                start, stepped = time.perf_counter(), stepping[0]
                _, every_step = check_sequence_physics(body, hands, mesh, distance, exact, max_frames=max_frames)
                exact_seconds += time.perf_counter() - start
                exact_stepping += stepping[0] - stepped  # the stepping keys count the protocol's checks alone
                start = time.perf_counter()
                _, arrays = check_sequence_physics(body, hands, mesh, distance, max_frames=max_frames)
                seconds += time.perf_counter() - start
                checked += len(arrays["frames"]) + len(arrays["supported_frames"])
                arrays_of[kind].append(arrays)
                differences += verdict_differences(seq.sequence_id, kind, arrays, every_step)
                for prefix in ("", "supported_"):
                    change = np.abs(arrays[f"{prefix}hold_displacement"] - every_step[f"{prefix}hold_displacement"])
                    travel_change = max([travel_change, *(1000 * change[np.isfinite(change)]).tolist()])
    out: dict = {"protocol": DEFAULT_PROTOCOL, "sequences": len(items), "max_frames": max_frames}
    for kind in KINDS:
        for prefix, suffix in (("", ""), ("supported_", "_supported")):
            rule = np.concatenate([a[f"{prefix}rule_stable"] for a in arrays_of[kind]])
            hold = np.concatenate([a[f"{prefix}hold_stable"] for a in arrays_of[kind]])
            out[f"{kind}_rule_share{suffix}"] = round(float(rule.mean()), 4) if len(rule) else None
            out[f"{kind}_hold_share{suffix}"] = round(float(hold.mean()), 4) if len(hold) else None
            out[f"{kind}_{'supported' if prefix else 'carried'}_checked"] = len(rule)
    out["seconds_per_checked_frame"] = round(seconds / max(checked, 1), 4)
    protocol_stepping = stepping[0] - exact_stepping
    out["stepping_seconds_per_checked_frame"] = round(protocol_stepping / max(checked, 1), 4)
    out["setup_seconds_per_checked_frame"] = round((seconds - protocol_stepping) / max(checked, 1), 4)
    out["physics_seconds"] = round(seconds, 1)
    out["exact_seconds_per_checked_frame"] = round(exact_seconds / max(checked, 1), 4)
    out["exact_stepping_seconds_per_checked_frame"] = round(exact_stepping / max(checked, 1), 4)
    out["rest_stop_speedup"] = round(exact_seconds / max(seconds, 1e-9), 3)
    out["rest_stop_stepping_speedup"] = round(exact_stepping / max(protocol_stepping, 1e-9), 3)
    out["verdict_differences"] = differences
    out["max_hold_travel_change_mm"] = round(travel_change, 3)
    return out


def verdict_differences(sequence: str, kind: str, arrays: dict, exact: dict) -> list[str]:
    """Named checked frames whose rule or hold verdict differs between two runs on the same frames."""
    out = []
    for prefix, frames in (("", "frames"), ("supported_", "supported_frames")):
        for reading in ("rule_stable", "hold_stable"):
            differ = np.flatnonzero(arrays[f"{prefix}{reading}"] != exact[f"{prefix}{reading}"])
            out += [f"{sequence} {kind} frame {int(arrays[frames][i])} {prefix}{reading}" for i in differ]
    return out
