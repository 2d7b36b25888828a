"""Thresholds shared by the metric functions (metres, frames)."""

from __future__ import annotations

from dataclasses import dataclass

VOXEL_OBJECT_MODES = ("solid", "surface")


@dataclass(frozen=True)
class MetricConfig:
    """Metric thresholds (immutable: derive variants with ``dataclasses.replace``).

    Attributes:
        contact_threshold: a vertex is in contact when its signed distance to the object is below this (m);
            used by contact consistency and the contact heatmap.
        contact_ratio_threshold: a frame counts as touching when some hand vertex is inside the object or
            within this distance of its surface (m).
        voxel_pitch: voxel side of the voxel penetration protocol (m).
        voxel_object: which object voxels the voxel protocol counts: "solid" = lattice points inside the
            object (converges to the exact volume), "surface" = trimesh's surface voxelisation
            (``mesh.voxelized(pitch).points``, the cells the surface passes through, as in the
            GraspTTA / Grasping Field evaluation code).
        min_run_length: contact runs (consecutive True frames) shorter than this are ignored by the timing error.
        timing_window: a ground-truth grasp/release with no predicted one within this many frames is missed.
        heatmap_level: a vertex belongs to the thresholded contact map when its contact frequency is >= this.
    """

    contact_threshold: float = 0.002
    contact_ratio_threshold: float = 0.005
    voxel_pitch: float = 0.005
    voxel_object: str = "solid"
    min_run_length: int = 3
    timing_window: int = 30
    heatmap_level: float = 0.5

    def __post_init__(self) -> None:
        if self.voxel_pitch <= 0:
            raise ValueError(f"voxel_pitch must be positive, got {self.voxel_pitch}")
        if self.voxel_object not in VOXEL_OBJECT_MODES:
            raise ValueError(f"voxel_object must be one of {VOXEL_OBJECT_MODES}, got {self.voxel_object!r}")
        if self.min_run_length < 1 or self.timing_window < 0:
            raise ValueError("min_run_length must be >= 1 and timing_window >= 0")


DEFAULT_CONFIG = MetricConfig()
