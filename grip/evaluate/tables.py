"""The paper's tables on a test split with ground truth: one row per method, and the perturbation benchmark.

Main table (``evaluate_methods``): every method (a ``Predictor``, see ``grip.evaluate.baselines``) predicts
the fingers of every test sequence; each prediction is scored by ``HandEvaluator`` against the sequence's
ground truth and checked for physics at the sequence's subsampled contact frames (labels, else where the
ground-truth hands touch; the same frames for every method). Sequence results are pooled with weights:
vertex and joint errors per frame, CC per ground-truth contact, penetration means per contact frame,
contact ratio per grasp frame, physics shares per checked frame; maxima are maxima; runtime is the total
prediction time over the total number of frames.

Perturbation benchmark (``perturbation_benchmark``, TOCH-style): the ground-truth hands are perturbed
(Gaussian axis-angle noise on every finger joint, ``add_hand_pose_noise``; or the wrist displaced through
the shoulder with the ground-truth fingers, ``add_hand_translation_noise``), then refined by a predictor
that reads the perturbed sequence (``grip evaluate``: RNet alone on the perturbed fingers, ``rnet_refiner``);
"before" scores the perturbed hands and "after" the refined ones, both against the unperturbed ground truth.

Outputs (``write_tables``): ``tables.md``, ``tables.json``, ``tables.png`` (MPVPE and penetration per
method) and ``perturbation.png`` (MPJPE before and after refinement).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from grip.body.base import HANDS, BodyModel
from grip.data.input_hands import with_input_hands
from grip.data.jsonable import json_ready
from grip.data.posing import sequence_fingers
from grip.data.sequence import Sequence, read_sequence
from grip.evaluate.arms import ArmRefiner, arm_benchmark, arm_table, smoothed_arms
from grip.evaluate.baselines import Predictor
from grip.evaluate.bootstrap import difference_table
from grip.evaluate.plots import methods_plot, perturbation_plot
from grip.evaluate.sequence import HandEvaluator
from grip.geometry.distance import MeshDistance
from grip.mesh.cleaned import distance_for_mesh, load_clean_mesh
from grip.metrics import DEFAULT_CONFIG, MetricConfig
from grip.physics.protocols import DEFAULT_PROTOCOL, protocol_config
from grip.physics.sequence import SequencePhysics, physics_summary, plan_frames
from grip.physics.stability import PhysicsConfig
from grip.synth.noise import add_hand_pose_noise, add_hand_translation_noise

# per-hand mean -> the count it is weighted by when sequences are pooled
HAND_WEIGHTS = {
    "mpvpe_mm": "frames",
    "mpjpe_mm": "frames",
    "cc_mm": "cc_contacts",
    "velocity_error_mm_s": "frames",
    "acceleration_error_mm_s2": "frames",
    "jitter_mm_s3": "frames",
    "jitter_gt_mm_s3": "frames",
    "finger_step_p95_deg": "frames",
    "penetration_exact_cm3_mean": "contact_frames",
    "penetration_voxel_cm3_mean": "contact_frames",
    "contact_ratio": "grasp_frames",
    "slip_mm_per_frame": "grasp_frames",
    "labelled_touching_share": "contact_frames",
    "unlabelled_touching_share": "frames",
    "grasp_timing_error_frames": "grasps_gt",
    "release_timing_error_frames": "releases_gt",
}
PHYSICS_WEIGHTED = (
    "rule_stable_share",
    "hold_stable_share",
    "rule_displacement_mm_mean",
    "protocol_displacement_mm_mean",
    "hold_displacement_mm_mean",
)
# (label, per-hand key or physics key, format); per-hand columns are shown "R / L" as in the paper
MAIN_COLUMNS = (
    ("MPVPE R / L (mm)", "mpvpe_mm", "{:.2f}"),
    ("MPJPE R / L (mm)", "mpjpe_mm", "{:.2f}"),
    ("CC R / L (mm)", "cc_mm", "{:.2f}"),
    ("pen. exact R / L (cm^3)", "penetration_exact_cm3_mean", "{:.2f}"),
    ("pen. voxel R / L (cm^3)", "penetration_voxel_cm3_mean", "{:.2f}"),
    ("contact ratio R / L", "contact_ratio", "{:.2f}"),
)
PHYSICS_COLUMNS = (
    ("stable (rule)", "rule_stable_share", "{:.0%}"),
    ("35 steps (mm)", "protocol_displacement_mm_mean", "{:.1f}"),
    ("held 1 s", "hold_stable_share", "{:.0%}"),
)
ABLATION_COLUMNS = MAIN_COLUMNS[:3]  # the paper's Table 2 and Table 4: MPVPE, MPJPE, CC per hand
FULL_ROWS = ("CNet+RNet", "CNet")
PERTURBATION_COLUMNS = (
    ("MPJPE R / L (mm)", "mpjpe_mm", "{:.2f}"),
    ("MPVPE R / L (mm)", "mpvpe_mm", "{:.2f}"),
    ("pen. exact R / L (cm^3)", "penetration_exact_cm3_mean", "{:.2f}"),
    ("contact ratio R / L", "contact_ratio", "{:.2f}"),
)


@dataclass(frozen=True)
class EvaluationConfig:
    """Settings of the tables: physics frames (every ``every``-th contact frame, at most ``max_frames``), the
    physics and metric settings, the perturbations (rad / m) and their seed."""

    every: int = 3
    max_frames: int = 40
    gravity_world: bool = True
    physics: PhysicsConfig = field(default_factory=lambda: protocol_config(DEFAULT_PROTOCOL))
    protocol: str = DEFAULT_PROTOCOL
    metrics: MetricConfig = DEFAULT_CONFIG
    pose_noise: tuple[float, ...] = (0.3, 0.5)
    translation_noise: tuple[float, ...] = (0.01, 0.02)
    translation_per_frame: bool = True  # TOCH's Gaussian noise: drawn per frame (a jittering wrist)
    arm_noise_scales: tuple[float, ...] = (0.0, 1.0, 2.0)  # multiples of the paper's ANet noise (0: clean arms)
    seed: int = 0


@dataclass
class EvalItem:
    """One test sequence with its cleaned mesh and the mesh's distance structure."""

    seq: Sequence
    mesh_path: Path
    distance: MeshDistance


def mesh_in(mesh_dir: Path, seq: Sequence) -> Path:
    """The cleaned mesh of ``seq`` in ``mesh_dir``: the file name of its ``object_mesh``, else ``<object_id>.ply``."""
    for path in (mesh_dir / Path(seq.object_mesh).name, mesh_dir / f"{seq.object_id}.ply"):
        if path.is_file():
            return path
    raise ValueError(
        f"sequence {seq.sequence_id}: no mesh {Path(seq.object_mesh).name} or {seq.object_id}.ply in {mesh_dir}"
    )


def load_test_items(paths: list[Path], mesh_dir: Path) -> list[EvalItem]:
    """Read the test sequences and their meshes' (cached) distance structures; ValueError if there are none."""
    if not paths:
        raise ValueError("no test sequences")
    items, distances = [], {}
    for path in paths:
        seq = read_sequence(path)
        mesh = mesh_in(Path(mesh_dir), seq)
        if mesh not in distances:
            distances[mesh] = distance_for_mesh(mesh)
        items.append(EvalItem(seq, mesh, distances[mesh]))
    return items


# -- pooling ----------------------------------------------------------------------------------------


def _weighted(values: list[tuple[float | None, float]]) -> float | None:
    """Weighted mean of (value, weight) pairs, skipping missing values and zero weights; None if nothing is left."""
    kept = [(v, w) for v, w in values if v is not None and w and math.isfinite(v)]
    total = sum(w for _, w in kept)
    return sum(v * w for v, w in kept) / total if total else None


def pool_physics(summaries: list[dict[str, Any]]) -> dict[str, Any]:
    """Frames checked summed; shares and mean displacements weighted by frames checked."""
    pooled: dict[str, Any] = {"frames_checked": sum(p["frames_checked"] for p in summaries)}
    for key in PHYSICS_WEIGHTED:
        pooled[key] = _weighted([(p.get(key), p["frames_checked"]) for p in summaries])
    for key in ("frame_kinds", "left_out"):  # counts, summed
        counts = [p[key] for p in summaries if p.get(key)]
        if counts:
            pooled[key] = {name: sum(c.get(name, 0) for c in counts) for name in counts[0]}
    protocols = sorted({p["protocol"] for p in summaries if p.get("protocol")})
    if protocols:
        pooled["protocol"] = ", ".join(protocols)
    return pooled


def aggregate(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Pool per-sequence results (each with ``hands`` and optional ``physics`` and ``runtime_s``) into one.

    Per hand: counts summed, means weighted by ``HAND_WEIGHTS``, ``*_max`` maximised. Physics: shares and
    mean displacements weighted by frames checked. ``runtime_ms_per_frame``: total runtime / total frames.
    """
    out: dict[str, Any] = {"sequences": len(results), "frames": sum(r.get("frames", 0) for r in results)}
    hands = {}
    for side in HANDS:
        rows = [r["hands"][side] for r in results if "hands" in r]
        keys = sorted({k for row in rows for k in row})
        pooled: dict[str, Any] = {}
        for key in keys:
            present = [row.get(key) for row in rows]
            if key in HAND_WEIGHTS:
                pooled[key] = _weighted([(row.get(key), row.get(HAND_WEIGHTS[key], 0)) for row in rows])
            elif key.endswith("_max"):
                pooled[key] = max((v for v in present if v is not None), default=None)
            else:
                pooled[key] = sum(v for v in present if v is not None)
        hands[side] = pooled
    out["hands"] = hands
    physics = [r["physics"] for r in results if r.get("physics")]
    if physics:
        out["physics"] = pool_physics(physics)
        supported = [p["supported"] for p in physics if p.get("supported")]
        if supported:
            out["physics"]["supported"] = pool_physics(supported)
    runtimes = [r["runtime_s"] for r in results if "runtime_s" in r]
    if runtimes and out["frames"]:
        out["runtime_ms_per_frame"] = 1000.0 * sum(runtimes) / out["frames"]
    return out


# -- the two benchmarks ----------------------------------------------------------------------------


def _evaluator(body: BodyModel, item: EvalItem, config: EvaluationConfig) -> tuple[HandEvaluator, Any]:
    """The sequence's evaluator (ground truth from itself) and its cleaned mesh."""
    if item.seq.hands_gt is None:
        raise ValueError(f"sequence {item.seq.sequence_id}: the tables need ground-truth hands (hands_gt)")
    mesh = load_clean_mesh(item.mesh_path)
    return HandEvaluator(body, item.seq, mesh, item.distance, item.seq, config.metrics), mesh


def evaluate_methods(
    body: BodyModel,
    items: list[EvalItem],
    methods: dict[str, Predictor],
    config: EvaluationConfig = EvaluationConfig(),
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """The main table: ``{"rows": {method: pooled}, "per_sequence": {method: [sequence results]}}``.

    ``progress``: called with "<sequence>: <method>" after each run."""
    per_sequence: dict[str, list[dict[str, Any]]] = {name: [] for name in methods}
    for item in items:
        evaluator, mesh = _evaluator(body, item, config)
        contact, _ = evaluator.contact(evaluator.gt_sd[:, :, :-1])
        plan = plan_frames(item.seq, mesh, contact.any(axis=1), config.every, config.max_frames)
        with SequencePhysics(body, item.seq.shape, mesh, config.physics) as physics:
            for name, predict in methods.items():
                start = time.perf_counter()
                fingers = predict(item.seq, item.distance)
                runtime = time.perf_counter() - start
                result = evaluator.evaluate(fingers)
                carried, supported = physics.check_planned(
                    item.seq, result.hands, result.sd, plan, config.gravity_world
                )
                summary = {k: v for k, v in result.summary.items() if k != "config"} | {"runtime_s": runtime}
                summary["physics"] = json_ready(
                    physics_summary(plan, carried, supported, config.physics, config.protocol)
                )
                per_sequence[name].append(summary)
                if progress:
                    progress(f"{item.seq.sequence_id}: {name}")
    return {"rows": {name: aggregate(results) for name, results in per_sequence.items()}, "per_sequence": per_sequence}


def perturbations(config: EvaluationConfig) -> list[tuple[str, str, float]]:
    """(label, kind, level) of every perturbation: "pose" (rad) then "translation" (m)."""
    return [(f"hand pose {s:g} rad", "pose", s) for s in config.pose_noise] + [
        (f"hand translation {s:g} m", "translation", s) for s in config.translation_noise
    ]


def perturbed(
    body: BodyModel, seq: Sequence, kind: str, level: float, rng: np.random.Generator, per_frame: bool = True
) -> Sequence:
    """A copy of ``seq`` whose input hands are the ground truth perturbed by finger ("pose", rad) or wrist
    ("translation", m; drawn per frame, or once with ``per_frame`` False) noise."""
    if kind == "pose":
        return add_hand_pose_noise(seq, body, level, rng)
    if kind == "translation":
        return add_hand_translation_noise(with_input_hands(seq, body, "gt"), body, level, rng, per_frame)
    raise ValueError(f"perturbation kind is 'pose' or 'translation', got {kind!r}")


def perturbation_benchmark(
    body: BodyModel,
    items: list[EvalItem],
    refiner: Predictor,
    config: EvaluationConfig = EvaluationConfig(),
    arm_refiner: ArmRefiner | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """``{label: {"kind", "level", "refiner", "before": pooled, "after": pooled}}`` over the test sequences.

    Pose noise is refined by ``refiner`` (fingers); translation noise by ``arm_refiner`` (a sequence with
    denoised arms: ANet, as the paper does) when given, else by ``refiner`` too."""
    results: dict[str, dict[str, list]] = {label: {"before": [], "after": []} for label, _, _ in perturbations(config)}
    for s, item in enumerate(tqdm(items, desc="perturbation", unit="seq", disable=not progress)):
        evaluator, _ = _evaluator(body, item, config)
        for p, (label, kind, level) in enumerate(perturbations(config)):
            rng = np.random.default_rng([config.seed, s, p])
            noisy = perturbed(body, item.seq, kind, level, rng, config.translation_per_frame)
            start = time.perf_counter()
            if kind == "translation" and arm_refiner is not None:
                denoised = arm_refiner(noisy, item.distance)
                runtime = time.perf_counter() - start
                after = evaluator.evaluate(sequence_fingers(denoised, body), on=denoised)
            else:
                refined = refiner(noisy, item.distance)
                runtime = time.perf_counter() - start
                after = evaluator.evaluate(refined, on=noisy)
            results[label]["before"].append(evaluator.evaluate(sequence_fingers(noisy, body), on=noisy).summary)
            results[label]["after"].append(after.summary | {"runtime_s": runtime})
    arm_name = "ANet" if arm_refiner is not None else "RNet"
    out = {}
    for label, kind, level in perturbations(config):
        name = arm_name if kind == "translation" else "RNet"
        pooled = {k: aggregate(v) for k, v in results[label].items()}
        out[label] = {"kind": kind, "level": level, "refiner": name} | pooled
    return out


def run_evaluation(
    body: BodyModel,
    items: list[EvalItem],
    methods: dict[str, Predictor],
    refiner: Predictor | None,
    out: Path,
    config: EvaluationConfig = EvaluationConfig(),
    models: dict[str, dict[str, Any]] | None = None,
    arm_refiner: ArmRefiner | None = None,
) -> list[Path]:
    """Both benchmarks (the perturbation one only with a ``refiner``; ``arm_refiner`` for its translation
    noise), written by ``write_tables`` (``models``: the CNet configs of the model rows, for the ablation
    tables)."""
    with tqdm(total=len(items) * len(methods), desc="evaluate", unit="run") as bar:

        def step(label: str) -> None:
            bar.set_postfix_str(label)
            bar.update()

        main = (
            evaluate_methods(body, items, methods, config, progress=step)
            if methods
            else {"rows": {}, "per_sequence": {}}
        )
    perturbation = None if refiner is None else perturbation_benchmark(body, items, refiner, config, arm_refiner)
    arms = None
    if arm_refiner is not None:
        pairs = [(item.seq, item.distance) for item in items]
        refiners = {"ANet": arm_refiner, "moving average (5 frames)": lambda seq, _: smoothed_arms(body, seq)}
        arms = arm_benchmark(body, pairs, refiners, config.arm_noise_scales, config.translation_noise, config.seed)
    sequences = [item.seq.sequence_id for item in items]
    return write_tables(Path(out), main, perturbation, config, sequences, models, arms)


# -- writing -----------------------------------------------------------------------------------------


def _pair(hands: dict[str, dict[str, Any]], key: str, fmt: str) -> str:
    """ "right / left" cell of a per-hand key ("-" where missing)."""
    return " / ".join(_number(hands[side].get(key), fmt) for side in ("right", "left"))


def _number(value: float | None, fmt: str) -> str:
    return "-" if value is None else fmt.format(value)


def main_table(rows: dict[str, dict[str, Any]]) -> str:
    """Markdown of the main table: one line per method."""
    header = ["method", *[c[0] for c in MAIN_COLUMNS], *[c[0] for c in PHYSICS_COLUMNS], "ms / frame"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for name, row in rows.items():
        cells = [name, *[_pair(row["hands"], key, fmt) for _, key, fmt in MAIN_COLUMNS]]
        cells += [_number((row.get("physics") or {}).get(key), fmt) for _, key, fmt in PHYSICS_COLUMNS]
        cells.append(_number(row.get("runtime_ms_per_frame"), "{:.2f}"))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _short_table(rows: list[tuple[str, dict[str, Any]]], first: str) -> str:
    header = [first, *[c[0] for c in ABLATION_COLUMNS]]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for label, row in rows:
        lines.append("| " + " | ".join([label, *[_pair(row["hands"], k, f) for _, k, f in ABLATION_COLUMNS]]) + " |")
    return "\n".join(lines)


def config_changes(config: dict[str, Any], full: dict[str, Any]) -> dict[str, Any]:
    """The CNet config fields of a variant that differ from the full model's."""
    return {k: v for k, v in config.items() if full.get(k) != v}


def ablation_rows(rows: dict[str, dict[str, Any]], models: dict[str, dict[str, Any]]) -> list[tuple[str, dict]]:
    """Table 2: the full model (with and without RNet), then each variant that changes more than n_future,
    labelled with its changes."""
    full = models["CNet"]
    labels = {"CNet+RNet": "full (CNet+RNet)", "CNet": "without RNet (CNet)"}
    out = [(labels[name], rows[name]) for name in FULL_ROWS if name in rows]
    for name, config in models.items():
        changes = config_changes(config, full)
        if name in rows and name != "CNet" and set(changes) - {"n_future"}:
            out.append((f"{name} ({', '.join(f'{k}: {v}' for k, v in changes.items())})", rows[name]))
    return out


def future_rows(rows: dict[str, dict[str, Any]], models: dict[str, dict[str, Any]]) -> list[tuple[str, dict]]:
    """Table 4 (right): CNet and the variants that change only n_future, by n_future."""
    full = models["CNet"]
    kept = [(full["n_future"], "CNet")] + [
        (config["n_future"], name)
        for name, config in models.items()
        if name in rows and name != "CNet" and set(config_changes(config, full)) == {"n_future"}
    ]
    return [(f"{n} ({name})", rows[name]) for n, name in sorted(kept)] if len(kept) > 1 else []


def difference_pairs(rows: dict[str, dict[str, Any]], models: dict[str, dict[str, Any]]) -> list[tuple[str, str, str]]:
    """(label, A, B) of the differences worth an interval: the full model against the nearest neighbour and
    against CNet alone, and CNet against each variant."""
    full = "CNet+RNet" if "CNet+RNet" in rows else "CNet"
    if full not in rows:
        return []
    pairs = [(f"{full} - {b}", full, b) for b in ("nearest neighbour", "CNet") if b in rows and b != full]
    return pairs + [(f"CNet - {v}", "CNet", v) for v in models if v != "CNet" and v in rows and "CNet" in rows]


def perturbation_table(results: dict[str, dict[str, Any]]) -> str:
    """Markdown of the perturbation benchmark: "before -> after" per column."""
    header = ["perturbation", "refined by", *[c[0] for c in PERTURBATION_COLUMNS]]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for label, result in results.items():
        cells = [label, result.get("refiner", "RNet")] + [
            f"{_pair(result['before']['hands'], key, fmt)} -> {_pair(result['after']['hands'], key, fmt)}"
            for _, key, fmt in PERTURBATION_COLUMNS
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_tables(
    out: Path,
    main: dict[str, Any],
    perturbation: dict[str, Any] | None,
    config: EvaluationConfig,
    sequences: list[str],
    models: dict[str, dict[str, Any]] | None = None,
    arms: dict[str, Any] | None = None,
) -> list[Path]:
    """Write ``tables.md``, ``tables.json``, ``tables.png`` and ``perturbation.png`` into ``out``.

    ``models``: CNet configs by row name ("CNet" and the variants); with variants, the ablation table and
    the future-frames table are written too. ``arms``: the arm-denoising benchmark (``arm_benchmark``)."""
    out.mkdir(parents=True, exist_ok=True)
    pooled = [*main["rows"].values(), *[r["before"] for r in (perturbation or {}).values()]]
    frames = pooled[0]["frames"] if pooled else 0
    physics = config.physics
    text = [
        "# Evaluation tables",
        "",
        f"{len(sequences)} test sequences, {frames} frames. Per-hand cells are right / left. Penetration: mean over"
        f" contact frames. Physics (protocol {config.protocol!r}): share of the checked carried frames (a hand"
        f" touches the object, which is off its support; one in {config.every}, at most {config.max_frames} per"
        f" sequence) where the object moves < {physics.rule_threshold * 1000:g} mm in {physics.rule_steps} steps"
        f" (rule) and < {physics.hold_threshold * 100:g} cm in {physics.hold_seconds:g} s (held), hands static,"
        f" object {physics.mass:g} kg, friction {physics.friction:g}, contact stiffness"
        f' {physics.contact_stiffness:g} N/m; "35 steps": the mean displacement after {physics.protocol_steps}'
        f" steps (the older protocol). Frames touched while the object rests on its support are checked with the"
        f" support present and reported apart (tables.json, physics.supported).",
    ]
    if main["rows"]:
        text += ["", "## Methods", "", main_table(main["rows"])]
    if models and "CNet" in models and len(models) > 1:
        ablations = _short_table(ablation_rows(main["rows"], models), "model")
        text += ["", "## Ablations (the paper's Table 2 shape)", "", ablations]
        future = future_rows(main["rows"], models)
        if future:
            text += ["", "## Future frames (Table 4, right)", "", _short_table(future, "future frames")]
    pairs = difference_pairs(main["rows"], models or {})
    if pairs:
        text += [
            "",
            "## Paired differences (A - B, 95 % interval of a bootstrap over the test sequences)",
            "",
            "An interval that holds 0: these sequences cannot tell A and B apart (one training seed each).",
            "",
            difference_table(main["per_sequence"], pairs),
        ]
    if perturbation is not None:
        text += ["", "## Perturbation benchmark (before -> after refinement)", "", perturbation_table(perturbation)]
    if arms is not None:
        text += [
            "",
            "## Arm denoising (noise drawn per frame; the input, ANet, a classical filter)",
            "",
            arm_table(arms),
        ]
    (out / "tables.md").write_text("\n".join(text) + "\n")
    payload = {
        "sequences": sequences,
        "config": asdict(config),
        **main,
        "perturbation": perturbation,
        "arms": arms,
        "models": models or {},
    }
    (out / "tables.json").write_text(json.dumps(json_ready(payload), indent=1))
    methods_plot(out / "tables.png", main["rows"])
    perturbation_plot(out / "perturbation.png", perturbation)
    return [out / name for name in ("tables.md", "tables.json", "tables.png", "perturbation.png")]
