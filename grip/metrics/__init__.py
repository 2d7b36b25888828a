"""Hand-quality and contact metrics as pure functions on arrays (hands ordered left, right; metres in,
mm / cm^3 out).

Names are imported on first use (PEP 562): a command-line parser in this package loads no torch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from grip.lazy import lazy_names

_LAZY: dict[str, str] = {}
_LAZY |= dict.fromkeys(("DEFAULT_CONFIG", "MetricConfig"), "grip.metrics.config")
_LAZY |= dict.fromkeys(
    (
        "HeatmapSimilarity",
        "PenetrationVolume",
        "contact_heatmap",
        "contact_ratio",
        "hand_signed_distance",
        "heatmap_similarity",
        "intersection_volume",
        "lattice_winding",
        "max_penetration_depth",
        "solid",
    ),
    "grip.metrics.penetration",
)
_LAZY |= dict.fromkeys(
    ("LabelAgreement", "UnheldMotion", "contact_slip", "label_agreement", "unheld_motion"),
    "grip.metrics.interaction",
)
_LAZY |= dict.fromkeys(
    (
        "ContactConsistency",
        "TimingError",
        "acceleration_error",
        "contact_consistency",
        "contact_events",
        "contact_runs",
        "finger_steps",
        "jitter",
        "mpjpe",
        "mpvpe",
        "timing_error",
        "velocity_error",
    ),
    "grip.metrics.pose",
)

if TYPE_CHECKING:
    from grip.metrics.config import DEFAULT_CONFIG, MetricConfig
    from grip.metrics.interaction import LabelAgreement, UnheldMotion, contact_slip, label_agreement, unheld_motion
    from grip.metrics.penetration import (
        HeatmapSimilarity,
        PenetrationVolume,
        contact_heatmap,
        contact_ratio,
        hand_signed_distance,
        heatmap_similarity,
        intersection_volume,
        lattice_winding,
        max_penetration_depth,
        solid,
    )
    from grip.metrics.pose import (
        ContactConsistency,
        TimingError,
        acceleration_error,
        contact_consistency,
        contact_events,
        contact_runs,
        finger_steps,
        jitter,
        mpjpe,
        mpvpe,
        timing_error,
        velocity_error,
    )

__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())

__all__ = [
    "DEFAULT_CONFIG",
    "ContactConsistency",
    "HeatmapSimilarity",
    "LabelAgreement",
    "MetricConfig",
    "PenetrationVolume",
    "TimingError",
    "UnheldMotion",
    "acceleration_error",
    "contact_consistency",
    "contact_events",
    "contact_heatmap",
    "contact_ratio",
    "contact_runs",
    "contact_slip",
    "finger_steps",
    "hand_signed_distance",
    "heatmap_similarity",
    "intersection_volume",
    "jitter",
    "label_agreement",
    "lattice_winding",
    "max_penetration_depth",
    "mpjpe",
    "mpvpe",
    "solid",
    "timing_error",
    "unheld_motion",
    "velocity_error",
]
