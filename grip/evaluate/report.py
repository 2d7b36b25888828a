"""The dataset report: gathers ``metrics/*.json`` and ``physics/*.json`` under a results folder and writes
``summary.md``, ``summary.html`` and the plots ``metrics.png``, ``per_object.png``, ``physics.png``,
``heatmaps.png`` (fixed names, so a workflow can declare them), plus copies of any training-curve PNGs.
The HTML page also shows each sequence's preview found under ``previews/`` in the results folder (``<seq>.mp4``
as a ``<video>``, ``<seq>.png`` contact sheet as an image), linked by a path relative to the report folder and
not copied; the Markdown links them. The page references no network resource: it renders offline.

Failures come from ``--failures`` files (JSON ``{sequence: error}``, or a JSON with a ``failed`` /
``failed_sequences`` mapping as the other stages print; any other file is read as a log, whose lines
starting with ``FAIL`` or holding ``error`` or ``Traceback`` are failures named by the log's stem) and
from sequences with a metrics result but no physics result, or the reverse.

Contact heatmaps: the per-vertex contact frequencies of the metrics ``.npz`` files (same stem as their
JSON), pooled over sequences weighted by each hand's contact frames, drawn on the body model's flat hand
(default shape) seen from the palm side; ground truth beside prediction where the sequences have it.
"""

from __future__ import annotations

import html
import json
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import quote

import numpy as np

from grip.body import load_body_model
from grip.evaluate.plots import agg_pyplot, empty_panel, grouped_bars, plot_heatmaps
from grip.evaluate.quality import DISPLAY_SIDES, Link, quality_table, worst_sequences
from grip.evaluate.quality import format_value as _fmt
from grip.evaluate.tables import aggregate
from grip.files import is_failure_marker
from grip.metrics import heatmap_similarity

QUALITY_TITLE = (
    "Quality without ground truth (generated hands, and the input hands measured the same way; R / L: right / left)"
)
PLOTS = ("metrics.png", "per_object.png", "physics.png", "heatmaps.png")
CAPTIONS = {
    "metrics.png": "Distribution over sequences of the mean vertex error (MPVPE, sequences with ground truth) "
    "and of the mean exact penetration volume over contact frames, per hand.",
    "per_object.png": "Per object: mean exact penetration volume, MPVPE where there is ground truth, and the share "
    "of checked carried frames (a hand touches the object, which is off its support) stable under the 5-step rule.",
    "physics.png": "Physics pass rates: share of checked carried frames stable under the 5-step rule (< 1 mm) "
    "and held for 1 s (< 2 cm), over all sequences and per object.",
    "heatmaps.png": "Contact frequency of each hand vertex over the contact frames, pooled over sequences, on the "
    "flat hand seen from the palm: prediction, and ground truth where it exists.",
}
PREVIEW_CAPTIONS = {
    "video": "Preview of {seq}: the input hands (blue, left) beside the generated or ground-truth hands (pink, "
    "right), each a close-up that follows the active hand with the whole body inset, frame and phase bottom right.",
    "sheet": "Contact sheet of {seq}: the first frames of approach, grasp, manipulation and release, as the wide "
    "view, the input close-up and the output close-up.",
}
LOG_MARKERS = ("error", "traceback")


@dataclass
class Results:
    """What a results folder holds: per sequence id, the metrics and physics summaries and heatmap arrays."""

    metrics: dict[str, dict[str, Any]] = field(default_factory=dict)
    physics: dict[str, dict[str, Any]] = field(default_factory=dict)
    heatmaps: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    failed: dict[str, str] = field(default_factory=dict)  # sequence id -> the kind whose file is a failure marker
    retarget: dict[str, dict[str, Any]] = field(default_factory=dict)  # retarget_hands' reports (SMPL-X datasets)


def gather(results_dir: Path) -> Results:
    """Every JSON (and metrics ``.npz``) in the ``metrics`` and ``physics`` folders under ``results_dir``, keyed by
    its path in that folder without the suffix (the workflow names them by sequence id)."""
    out = Results()
    for kind in ("metrics", "physics"):
        folders = sorted(d for d in Path(results_dir).rglob(kind) if d.is_dir())
        for path in sorted(p for folder in folders for p in folder.rglob("*.json")):
            key = next(path.relative_to(f) for f in folders if f in path.parents).with_suffix("").as_posix()
            if is_failure_marker(path):  # the stage failed for this sequence: failures.json says why
                out.failed.setdefault(key, kind)
                continue
            data = json.loads(path.read_text())
            getattr(out, kind)[key] = data
            npz = path.with_suffix(".npz")
            if kind == "metrics" and npz.is_file():
                with np.load(npz) as arrays:
                    out.heatmaps[key] = {
                        k: arrays[k] for k in ("heatmap", "heatmap_gt", "heatmap_frames") if k in arrays.files
                    }
    for folder in sorted(d for d in Path(results_dir).rglob("retarget") if d.is_dir()):
        for path in sorted(folder.rglob("*.json")):
            if not is_failure_marker(path):
                out.retarget[path.relative_to(folder).with_suffix("").as_posix()] = json.loads(path.read_text())
    return out


BODY_FIT_TITLE = "Body fit at ingestion (skeleton input): Anny fitted to the captured joints"
BODY_FIT_HEADER = [
    "sequence",
    "joint map",
    "mean error (mm)",
    "max error (mm)",
    "worst joints (mm)",
    "largest fitted offsets (mm)",
]


def _largest(values: dict[str, float], n: int) -> str:
    """The ``n`` largest entries of a name -> mm mapping, as ``name 12.3, ...``."""
    return ", ".join(f"{name} {values[name]:.1f}" for name in sorted(values, key=values.get, reverse=True)[:n])


def body_fit_rows(fits: dict[str, dict[str, Any]]) -> list[list[str]]:
    """One row per fitted sequence: the joint map, the fit's mean and max error, its three worst joints and its
    three largest fitted offsets."""
    rows = []
    for key, fit in fits.items():
        rows.append(
            [
                key,
                str(fit.get("joint_map") or ""),
                _fmt(fit.get("mean_error_mm"), "{:.1f}"),
                _fmt(fit.get("max_error_mm"), "{:.1f}"),
                _largest(fit.get("joint_error_mm") or {}, 3),
                _largest(fit.get("joint_offset_mm") or {}, 3),
            ]
        )
    return rows


RETARGET_TITLE = "Retargeting: Anny fitted to the dataset's body, the generated fingers mapped back"
RETARGET_HEADER = [
    "sequence",
    "wrist position mean / max (mm)",
    "wrist angle mean / max (deg)",
    "worst joint (mm)",
    "largest fitted offset (mm)",
    "fingertip error R / L (mm)",
    "penetration before -> after (cm^3, R / L)",
    "depth before -> after (mm, R / L)",
    "contact ratio before -> after (R / L)",
]


def _before_after(report: dict[str, Any], metric: str, spec: str) -> str:
    """``before -> after`` of one contact metric, right hand / left hand."""
    cells = []
    for side in ("right", "left"):
        before = (report.get("before") or {}).get(side, {}).get(metric)
        after = (report.get("after") or {}).get(side, {}).get(metric)
        cells.append(f"{_fmt(before, spec)} -> {_fmt(after, spec)}")
    return " / ".join(cells)


def _mean_and_max(values: list[float] | None, largest: float | None) -> str:
    mean = None if not values or None in values else float(np.mean(values))
    return f"{_fmt(mean, '{:.1f}')} / {_fmt(largest, '{:.1f}')}"


def retarget_rows(reports: dict[str, dict[str, Any]]) -> list[list[str]]:
    """One row per retargeted sequence: the body fit, the finger map's error, contact on Anny's hands ("before")
    and on the dataset model's own hands ("after")."""
    rows = []
    for key, report in reports.items():
        fit, hand_map = report.get("body_fit") or {}, report.get("hand_map") or {}
        tips = hand_map.get("fingertip_error_mm") or [None, None]  # (left, right), as hands are stored
        rows.append(
            [
                key,
                _mean_and_max(fit.get("wrist_position_mm"), fit.get("wrist_position_max_mm")),
                _mean_and_max(fit.get("wrist_angle_deg"), fit.get("wrist_angle_max_deg")),
                _largest(fit.get("joint_error_mm") or {}, 1),
                _largest(fit.get("joint_offset_mm") or {}, 1),
                f"{_fmt(tips[1], '{:.1f}')} / {_fmt(tips[0], '{:.1f}')}",
                _before_after(report, "penetration_exact_cm3_mean", "{:.2f}"),
                _before_after(report, "penetration_depth_mm_max", "{:.1f}"),
                _before_after(report, "contact_ratio", "{:.2f}"),
            ]
        )
    return rows


@dataclass(frozen=True)
class Preview:
    """One sequence's previews as URLs relative to the report folder (None where that file is absent)."""

    sequence: str
    video: str | None = None
    sheet: str | None = None


def _relative_url(path: Path | None, out: Path) -> str | None:
    """``path`` as a percent-encoded URL relative to the folder ``out`` (symlinks kept as they are)."""
    if path is None:
        return None
    return quote(Path(os.path.relpath(os.path.abspath(path), os.path.abspath(out))).as_posix())


def find_previews(results_dir: Path, out: Path) -> list[Preview]:
    """Every ``<seq>.mp4`` / ``<seq>.png`` in the ``previews`` folders under ``results_dir``, keyed like ``gather``
    (path in the folder without the suffix), sorted; hidden files (the renderer's partial videos) are skipped."""
    found: dict[str, dict[str, Path]] = {}
    for folder in sorted(d for d in Path(results_dir).rglob("previews") if d.is_dir()):
        for path in sorted(folder.rglob("*")):
            hidden = path.name.startswith(".")
            if path.suffix in (".mp4", ".png") and path.is_file() and not hidden and not is_failure_marker(path):
                found.setdefault(path.relative_to(folder).with_suffix("").as_posix(), {})[path.suffix] = path
    return [
        Preview(key, _relative_url(files.get(".mp4"), out), _relative_url(files.get(".png"), out))
        for key, files in sorted(found.items())
    ]


def read_failures(paths: list[Path]) -> dict[str, str]:
    """{sequence or log name: error} from failure files (see the module docstring)."""
    failures: dict[str, str] = {}
    for path in paths:
        text = Path(path).read_text(errors="replace")
        try:
            data = json.loads(text)
        except json.JSONDecodeError:
            data = None
        if isinstance(data, dict):
            listed = data.get("failed", data.get("failed_sequences", data))
            if isinstance(listed, dict):
                failures |= {str(k): str(v) for k, v in listed.items()}
                continue
        lines = [line.strip() for line in text.splitlines()]
        errors = [line for line in lines if line.startswith("FAIL") or any(m in line.lower() for m in LOG_MARKERS)]
        for k, line in enumerate(errors):
            failures[f"{Path(path).stem}" + (f" ({k + 1})" if k else "")] = line
    return failures


def missing_outputs(results: Results) -> dict[str, str]:
    """Sequences with one of their two results (metrics, physics) missing or failed."""
    out = {key: f"{kind} failed (see failures.json)" for key, kind in results.failed.items()}
    for key in sorted(set(results.metrics) | set(results.physics)):
        for kind in ("metrics", "physics"):
            if key not in getattr(results, kind):
                out[key] = f"{kind} output missing"
    return out


def _records(results: Results) -> dict[str, dict[str, Any]]:
    """Per sequence, the metrics summary with its physics summary under ``physics`` (for ``aggregate``)."""
    keys = sorted(set(results.metrics) | set(results.physics))
    return {k: results.metrics.get(k, {"frames": 0}) | {"physics": results.physics.get(k)} for k in keys}


def _object_of(key: str, results: Results) -> str:
    source = results.metrics.get(key) or results.physics.get(key) or {}
    return str(source.get("object_id", "?"))


def per_object(results: Results) -> dict[str, dict[str, Any]]:
    """Object id -> pooled results of its sequences."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for key, record in _records(results).items():
        groups.setdefault(_object_of(key, results), []).append(record)
    return {obj: aggregate(records) for obj, records in sorted(groups.items())}


def pooled_heatmaps(results: Results) -> dict[str, np.ndarray]:
    """``prediction`` (2, V) over all sequences; ``prediction_with_gt`` and ``ground_truth`` (2, V) over those
    with ground truth; each weighted by the hands' contact frames. Empty without heatmaps."""
    out: dict[str, np.ndarray] = {}
    maps = list(results.heatmaps.values())
    sets = (
        ("prediction", "heatmap", maps),
        ("prediction_with_gt", "heatmap", [m for m in maps if "heatmap_gt" in m]),
        ("ground_truth", "heatmap_gt", [m for m in maps if "heatmap_gt" in m]),
    )
    for name, key, chosen in sets:
        if chosen and len({m[key].shape for m in chosen}) == 1:
            weights = np.stack([m["heatmap_frames"] for m in chosen]).astype(np.float64)  # (S, 2)
            stacked = np.stack([m[key] for m in chosen])  # (S, 2, V)
            total = weights.sum(axis=0)
            out[name] = np.einsum("sh,shv->hv", weights, stacked) / np.maximum(total, 1)[:, None]
    return out


# -- plots ------------------------------------------------------------------------------------------


def _hand_values(results: Results, key: str) -> dict[str, list[float]]:
    """Per hand side, the non-missing per-sequence values of a per-hand metric."""
    return {
        side: [
            m["hands"][side][key]
            for m in results.metrics.values()
            if m.get("hands", {}).get(side, {}).get(key) is not None
        ]
        for side in DISPLAY_SIDES
    }


def plot_metrics(path: Path, results: Results) -> None:
    """Histograms per sequence of MPVPE and exact penetration (per hand)."""
    plt = agg_pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    panels = (("mpvpe_mm", "MPVPE (mm)"), ("penetration_exact_cm3_mean", "penetration, exact, contact frames (cm^3)"))
    for ax, (key, label) in zip(axes, panels, strict=True):
        values = _hand_values(results, key)
        if not any(values.values()):
            empty_panel(ax, f"no {label.split(' (')[0]} values")
            continue
        for side in DISPLAY_SIDES:
            if values[side]:
                ax.hist(values[side], bins=min(20, max(3, len(values[side]))), alpha=0.6, label=side)
        ax.set_xlabel(label)
        ax.set_ylabel("sequences")
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _bars(ax, labels: list[str], series: dict[str, list[float | None]], ylabel: str) -> None:
    """The report's grouped bars: x tick labels at 30 degrees, 8 pt."""
    grouped_bars(ax, labels, series, ylabel, rotation=30, fontsize=8)


def plot_per_object(path: Path, objects: dict[str, dict[str, Any]]) -> None:
    """Bars per object: exact penetration, MPVPE and the physics rule share."""
    plt = agg_pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    names = list(objects)
    if not names:
        for ax in axes:
            empty_panel(ax, "no results")
    else:
        for ax, key, label in (
            (axes[0], "penetration_exact_cm3_mean", "penetration, exact (cm^3)"),
            (axes[1], "mpvpe_mm", "MPVPE (mm)"),
        ):
            series = {side: [objects[n]["hands"][side].get(key) for n in names] for side in DISPLAY_SIDES}
            _bars(ax, names, series, label)
        rule = [(objects[n].get("physics") or {}).get("rule_stable_share") for n in names]
        _bars(axes[2], names, {"stable (rule)": rule}, "share of checked frames")
        axes[2].set_ylim(0, 1)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_physics(path: Path, overall: dict[str, Any], objects: dict[str, dict[str, Any]]) -> None:
    """Rule and hold shares, over all sequences and per object."""
    plt = agg_pyplot()
    fig, ax = plt.subplots(figsize=(max(6, 1 + 0.8 * (len(objects) + 1)), 4.2))
    groups = {"all": overall} | objects
    shares = {
        name: [(g.get("physics") or {}).get(key) for g in groups.values()]
        for name, key in (("stable (rule)", "rule_stable_share"), ("held 1 s", "hold_stable_share"))
    }
    if not overall.get("physics"):
        empty_panel(ax, "no physics results")
    else:
        _bars(ax, list(groups), shares, "share of checked carried frames")
        ax.set_ylim(0, 1)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


# -- text -------------------------------------------------------------------------------------------


def _pair(hands: dict[str, Any] | None, key: str) -> str:
    hands = hands or {}
    return " / ".join(_fmt((hands.get(side) or {}).get(key)) for side in DISPLAY_SIDES)


def physics_overview(physics: dict[str, Any]) -> list[list[str]]:
    """Overview rows of pooled physics: the protocol, what each reading checked, why the other frames were left out."""
    kinds, left_out, supported = (
        physics.get("frame_kinds") or {},
        physics.get("left_out") or {},
        physics.get("supported"),
    )
    rows = [
        ["physics protocol", str(physics.get("protocol", "-"))],
        [
            "carried frames checked (a hand holds the object off its support)",
            f"{physics.get('frames_checked', 0)} of {kinds.get('carried', 0)}",
        ],
        ["carried: stable (rule)", _fmt(physics.get("rule_stable_share"), "{:.0%}")],
        ["carried: held 1 s", _fmt(physics.get("hold_stable_share"), "{:.0%}")],
    ]
    if supported is not None:
        rows += [
            [
                "supported frames checked (touched while resting; support present)",
                f"{supported.get('frames_checked', 0)} of {kinds.get('supported', 0)}",
            ],
            ["supported: stable (rule)", _fmt(supported.get("rule_stable_share"), "{:.0%}")],
            ["supported: held 1 s", _fmt(supported.get("hold_stable_share"), "{:.0%}")],
        ]
    if left_out:
        rows.append(["frames left out", ", ".join(f"{reason}: {n}" for reason, n in left_out.items())])
    return rows


def summary_tables(
    dataset: str,
    results: Results,
    failures: dict[str, str],
    similarity: dict[str, Any],
    previews: list[Preview] = (),
) -> list[tuple[str, list[str], list[list[str]]]]:
    """(title, header, rows) of the report's tables: quality without ground truth (dataset and per object, the
    input hands beside), the worst sequences, overview, per sequence, failures, heatmap similarity."""
    records = _records(results)
    overall = aggregate(list(records.values()))
    physics = overall.get("physics") or {}
    overview = [
        ["sequences", str(len(records))],
        ["with metrics", str(len(results.metrics))],
        ["with physics", str(len(results.physics))],
        ["frames", str(overall["frames"])],
        *physics_overview(physics),
        ["failures", str(len(failures))],
    ]
    per_sequence = []
    for key, record in records.items():
        p, hands = record.get("physics") or {}, record.get("hands")
        cells = [_pair(hands, k) for k in ("mpvpe_mm", "penetration_exact_cm3_mean", "contact_ratio")]
        shares = [_fmt(p.get(k), "{:.0%}") for k in ("rule_stable_share", "hold_stable_share")]
        checked = f"{p.get('frames_checked', 0)} / {(p.get('supported') or {}).get('frames_checked', 0)}"
        per_sequence.append([key, _object_of(key, results), str(record.get("frames", 0)), *cells, checked, *shares])
    header = [
        "sequence",
        "object",
        "frames",
        "MPVPE R / L (mm)",
        "penetration R / L (cm^3)",
        "contact ratio R / L",
        "physics frames carried / supported",
        "stable (rule)",
        "held 1 s",
    ]
    links = {p.sequence: p.video or p.sheet for p in previews if p.video or p.sheet}
    quality_header, quality_rows = quality_table(results.metrics, results.physics)
    worst_header, worst_rows = worst_sequences(results.metrics, results.physics, links)
    tables = [
        (QUALITY_TITLE, quality_header, quality_rows),
        ("Worst sequences (generated hands)", worst_header, worst_rows or [["none", "", "", "", ""]]),
        (f"{dataset}: overview", ["", "value"], overview),
        ("Sequences", header, per_sequence),
        ("Failures", ["sequence", "error"], [[k, v] for k, v in failures.items()] or [["none", ""]]),
    ]
    if results.retarget:
        tables.insert(4, (RETARGET_TITLE, RETARGET_HEADER, retarget_rows(results.retarget)))
    fits = {k: m["body_fit"] for k, m in results.metrics.items() if m.get("body_fit")}
    if fits:
        tables.insert(4, (BODY_FIT_TITLE, BODY_FIT_HEADER, body_fit_rows(fits)))
    if similarity:
        rows = [[name, *[_fmt(v, "{:.3f}") for v in values]] for name, values in similarity.items()]
        tables.append(("Heatmap similarity, ground truth vs prediction (R / L)", ["measure", "right", "left"], rows))
    return tables


def similarity_scores(results: Results, maps: dict[str, np.ndarray]) -> dict[str, list[float | None]]:
    """Heatmap similarity (right, left): of the pooled maps, and the mean of the per-sequence scores."""
    out: dict[str, list[float | None]] = {}
    if "ground_truth" in maps:
        pooled = heatmap_similarity(maps["ground_truth"], maps["prediction_with_gt"])
        out["Pearson, pooled maps"] = [_finite(pooled.pearson[1]), _finite(pooled.pearson[0])]
        out["IoU, pooled maps"] = [_finite(pooled.iou[1]), _finite(pooled.iou[0])]
    for measure in ("pearson", "iou"):
        scores = np.array(
            [m["heatmap_similarity"][measure] for m in results.metrics.values() if m.get("heatmap_similarity")],
            dtype=np.float64,
        ).reshape(-1, 2)
        if len(scores):
            mean = [float(c[np.isfinite(c)].mean()) if np.isfinite(c).any() else np.nan for c in scores.T]
            name = "Pearson" if measure == "pearson" else "IoU"
            out[f"{name}, mean per sequence"] = [_finite(mean[1]), _finite(mean[0])]
    return out


def _finite(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def _markdown(
    tables: list[tuple[str, list[str], list[list[str]]]], figures: list[tuple[str, str]], previews: list[Preview] = ()
) -> str:
    lines = []
    for title, header, rows in tables:
        lines += [f"## {title}", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(_markdown_cell(cell) for cell in row) + " |" for row in rows] + [""]
    for name, caption in figures:
        lines += [f"![{caption}]({name})", "", f"*{caption}*", ""]
    if previews:
        lines += ["## Previews", ""]
    for preview in previews:
        lines += [f"### {preview.sequence}", ""]
        if preview.video:
            lines += [f"[{preview.sequence}.mp4]({preview.video}): {_caption('video', preview)}", ""]
        if preview.sheet:
            caption = _caption("sheet", preview)
            lines += [f"![{caption}]({preview.sheet})", "", f"*{caption}*", ""]
    return "\n".join(lines)


def _markdown_cell(cell: str) -> str:
    text = cell.replace("|", "\\|")
    return f"[{text}]({cell.url})" if isinstance(cell, Link) else text


def _html_cell(cell: str) -> str:
    e = html.escape
    return f"<a href='{e(cell.url)}'>{e(cell)}</a>" if isinstance(cell, Link) else e(cell)


def _caption(kind: str, preview: Preview) -> str:
    return PREVIEW_CAPTIONS[kind].format(seq=preview.sequence)


def _html_previews(previews: list[Preview]) -> list[str]:
    """The previews section: per sequence a muted ``<video>`` (metadata preloaded) and its contact sheet."""
    e = html.escape
    parts = ["<h2>Previews</h2>"] if previews else []
    for preview in previews:
        parts.append(f"<section class='preview'><h3>{e(preview.sequence)}</h3>")
        if preview.video:
            src, caption = e(preview.video), e(_caption("video", preview))
            parts.append(
                f"<figure><video controls muted preload='metadata' src='{src}'>"
                f"<a href='{src}'>{e(preview.sequence)}.mp4</a></video>"
                f"<figcaption>{caption}</figcaption></figure>"
            )
        if preview.sheet:
            src, caption = e(preview.sheet), e(_caption("sheet", preview))
            parts.append(f"<figure><img src='{src}' alt='{caption}'><figcaption>{caption}</figcaption></figure>")
        parts.append("</section>")
    return parts


def _html(
    dataset: str,
    tables: list[tuple[str, list[str], list[list[str]]]],
    figures: list[tuple[str, str]],
    previews: list[Preview] = (),
) -> str:
    e = html.escape
    parts = [
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{e(dataset)} report</title>",
        "<style>body{font-family:sans-serif;margin:2em}table{border-collapse:collapse;margin-bottom:1.5em}"
        "td,th{border:1px solid #bbb;padding:3px 8px}figure{margin:1.5em 0}img,video{max-width:100%;height:auto}"
        "video{background:#000}</style>",
        f"</head><body><h1>{e(dataset)}: evaluation report</h1>",
    ]
    for title, header, rows in tables:
        parts.append(f"<h2>{e(title)}</h2><table><tr>" + "".join(f"<th>{e(h)}</th>" for h in header) + "</tr>")
        parts += ["<tr>" + "".join(f"<td>{_html_cell(c)}</td>" for c in row) + "</tr>" for row in rows]
        parts.append("</table>")
    for name, caption in figures:
        parts.append(f"<figure><img src='{e(name)}' alt='{e(caption)}'><figcaption>{e(caption)}</figcaption></figure>")
    parts += _html_previews(previews)
    parts.append("</body></html>")
    return "\n".join(parts)


def _body_for(results: Results, smplx_dir: str | None):
    """The body model of the results' heatmaps (the first metrics result's), or None without heatmaps."""
    models = [results.metrics[k].get("body_model", "anny") for k in results.heatmaps if k in results.metrics]
    return load_body_model(models[0], model_dir=smplx_dir) if models else None


def write_report(
    results_dir: Path,
    dataset: str,
    out: Path,
    failure_files: list[Path] = (),
    curves: list[Path] = (),
    smplx_dir: str | None = None,
) -> list[Path]:
    """Write the report into ``out``; returns the written files (``summary.md``, ``summary.html``, the plots,
    the copied curves). The previews under ``results_dir`` are linked, not copied."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results = gather(results_dir)
    failures = missing_outputs(results) | read_failures(list(failure_files))  # failures.json says why
    objects = per_object(results)
    overall = aggregate(list(_records(results).values()))
    maps = pooled_heatmaps(results)
    plot_metrics(out / "metrics.png", results)
    plot_per_object(out / "per_object.png", objects)
    plot_physics(out / "physics.png", overall, objects)
    plot_heatmaps(out / "heatmaps.png", maps, _body_for(results, smplx_dir))
    figures = [(name, CAPTIONS[name]) for name in PLOTS]
    for curve in curves:
        target = out / f"curve_{Path(curve).name}"
        shutil.copyfile(curve, target)
        figures.append((target.name, f"Training curve {Path(curve).stem}, as written by the trainer."))
    previews = find_previews(results_dir, out)
    tables = summary_tables(dataset, results, failures, similarity_scores(results, maps), previews)
    (out / "summary.md").write_text(f"# {dataset}: evaluation report\n\n" + _markdown(tables, figures, previews))
    (out / "summary.html").write_text(_html(dataset, tables, figures, previews))
    return [out / "summary.md", out / "summary.html", *[out / name for name, _ in figures]]
