"""The evaluation's figures and their helpers (matplotlib on the Agg backend): the report's contact heatmaps
(``plot_heatmaps``, used by ``grip.evaluate.report``) and the tables' ``tables.png`` / ``perturbation.png``
(``grip.evaluate.tables``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import torch

from grip.body.base import HANDS
from grip.sensors.hemisphere import palm_axes_in_wrist_frame


def agg_pyplot() -> Any:
    """``matplotlib.pyplot`` drawing with the Agg backend (files only, no display)."""
    matplotlib.use("Agg")
    return plt


def grouped_bars(ax, labels: list[str], series: dict[str, list[float | None]], ylabel: str, **ticks: Any) -> None:
    """Grouped bars: one group per label, one bar per series (missing values drawn as 0); ``ticks``: the
    x tick labels' text properties (e.g. ``rotation``, ``fontsize``), right-aligned."""
    width = 0.8 / max(1, len(series))
    x = np.arange(len(labels))
    for k, (name, values) in enumerate(series.items()):
        heights = [0.0 if v is None else v for v in values]
        ax.bar(x + (k - (len(series) - 1) / 2) * width, heights, width, label=name)
    ax.set_xticks(x, labels, ha="right", **ticks)
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=8)


def empty_panel(ax, text: str) -> None:
    """A panel with only ``text`` in its centre (no axes)."""
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes)
    ax.set_axis_off()


def palm_view(body) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per hand, the flat hand's (V, 2) vertex positions as seen from the palm side (screen right = distal x volar,
    screen up = distal) and (V,) their height towards the viewer (volar axis); default body shape."""
    poser = body.hand_poser()
    rot = body.identity_rotations(1)
    zero = torch.zeros(1, 3, dtype=rot.dtype)
    with torch.no_grad():
        surfaces = poser.surfaces(rot, zero)
        wrist = poser.pose(rot, zero).wrist_frames[0, :, :3, :3].double().numpy()
    axes = palm_axes_in_wrist_frame(body).double().numpy()  # (2, 3, 3) columns (distal, radial, volar)
    out = []
    for h in range(2):
        distal, _, volar = (wrist[h] @ axes[h]).T
        screen = np.column_stack([np.cross(distal, volar), distal, volar])  # a viewer on the volar side
        v = surfaces[h][0, :-1].double().numpy() @ screen
        out.append((v[:, :2], v[:, 2]))
    return out


def plot_heatmaps(path: Path, maps: dict[str, np.ndarray], body) -> None:
    """Scatter plots of the flat hands coloured by contact frequency: prediction, and ground truth if present."""
    plt = agg_pyplot()
    rows = [
        (name, maps[key])
        for name, key in (("prediction", "prediction"), ("ground truth", "ground_truth"))
        if key in maps
    ]
    fig, axes = plt.subplots(max(1, len(rows)), 2, figsize=(10, 4.2 * max(1, len(rows))), squeeze=False)
    if not rows or body is None:
        for ax in axes.ravel():
            empty_panel(ax, "no contact heatmaps")
    else:
        views = palm_view(body)
        top = max(float(m.max()) for _, m in rows) or 1.0
        for r, (name, heat) in enumerate(rows):
            for h, side in enumerate(HANDS):
                ax = axes[r, h]
                (xy, height), values = views[h], heat[h]
                if len(values) != len(xy):
                    empty_panel(ax, f"{len(values)} values for {len(xy)} hand vertices")
                    continue
                order = np.argsort(height)  # palm-side vertices drawn last (on top)
                sc = ax.scatter(xy[order, 0], xy[order, 1], c=values[order], s=6, cmap="YlOrRd", vmin=0, vmax=top)
                ax.set_title(f"{name}, {side} hand (palm view)", fontsize=10)
                ax.set_aspect("equal")
                ax.set_axis_off()
        fig.colorbar(sc, ax=axes.ravel().tolist(), shrink=0.7, label="contact frequency")
    fig.savefig(path, dpi=100)
    plt.close(fig)


def methods_plot(path: Path, rows: dict[str, dict[str, Any]]) -> None:
    """``tables.png``: MPVPE and exact penetration per method and hand."""
    plt = agg_pyplot()
    names = list(rows)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    panels = (("mpvpe_mm", "MPVPE (mm)"), ("penetration_exact_cm3_mean", "penetration, exact (cm^3)"))
    for ax, (key, ylabel) in zip(axes, panels, strict=True):
        series = {side: [rows[n]["hands"][side].get(key) for n in names] for side in ("right", "left")}
        grouped_bars(ax, names, series, ylabel, rotation=20)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def perturbation_plot(path: Path, results: dict[str, dict[str, Any]] | None) -> None:
    """``perturbation.png``: MPJPE before and after refinement per perturbation and hand."""
    plt = agg_pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    if results:
        labels = list(results)
        series = {
            f"{stage}, {side}": [results[label][stage]["hands"][side].get("mpjpe_mm") for label in labels]
            for stage in ("before", "after")
            for side in ("right", "left")
        }
        grouped_bars(ax, labels, series, "MPJPE (mm)", rotation=20)
    else:
        ax.text(0.5, 0.5, "no perturbation benchmark (no refiner)", ha="center", va="center")
        ax.set_axis_off()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
