"""The frame windows every network reads: frames t - past .. t + future of a sequence, edges repeated.

One definition for the training reader (``grip.data.shard_dataset.ShardDataset``), the inference
windows (``grip.models.inputs.sequence_windows``) and ANet's windows over a whole sequence.
"""

from __future__ import annotations

import numpy as np


def window_frames(n_frames: int, future: int, past: int = 0, at: int | None = None) -> np.ndarray:
    """Frame indices of the windows of a sequence of ``n_frames`` frames, clamped to [0, T - 1].

    ``at`` None: every frame's window, (T, past + 1 + future); ``at`` = t: frame t's, (past + 1 + future,).
    """
    centres = np.arange(n_frames) if at is None else np.asarray(at)
    return np.clip(centres[..., None] + np.arange(-past, future + 1), 0, n_frames - 1)
