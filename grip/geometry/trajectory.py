"""Smooth time profiles for trajectories."""

from __future__ import annotations

import numpy as np


def min_jerk(tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk profile s(tau) = 10 t^3 - 15 t^4 + 6 t^5, tau clipped to [0, 1] (s(0) = 0, s(1) = 1)."""
    t = np.clip(tau, 0.0, 1.0)
    return t**3 * (10 - 15 * t + 6 * t**2)
