"""A sequence's input fingers (``pose``) replaced: flat (identity), the model's mean hand, or the ground truth.

Used by ingest (``grip.workflow.dataset``), the synthetic data (``grip.synth``) and the evaluation's template rows and
perturbations; the noise models of ``grip.synth.noise`` write their fingers with ``with_fingers``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from grip.body.base import BodyModel
from grip.data.sequence import Sequence
from grip.geometry.rotations import matrix_to_axis_angle


def with_input_hands(seq: Sequence, body: BodyModel, kind: str) -> Sequence:
    """A copy whose input fingers are "flat" (identity), "mean" (the model's mean hand) or "gt"."""
    if kind == "gt":
        if seq.hands_gt is None:
            raise ValueError(f"sequence {seq.sequence_id}: no ground-truth hands")
        return with_fingers(seq, body, seq.hands_gt, {"input_hands": "gt"})
    template = {"flat": body.flat_hand(), "mean": body.mean_hand()}[kind]
    rotvec = matrix_to_axis_angle(template.double()).numpy()
    return with_fingers(seq, body, np.broadcast_to(rotvec, (seq.n_frames, 2, 15, 3)), {"input_hands": kind})


def with_fingers(seq: Sequence, body: BodyModel, fingers: np.ndarray, note: dict[str, str]) -> Sequence:
    """A copy whose ``pose`` holds the (T, 2, 15, 3) axis-angle ``fingers``; ``note`` is added to the provenance."""
    pose = seq.pose.copy()
    index = body.finger_joint_index().numpy() - 1  # pose holds joints 1..J-1
    pose[:, index.reshape(-1)] = np.asarray(fingers).reshape(seq.n_frames, 30, 3)
    return dataclasses.replace(seq, pose=pose, provenance=seq.provenance | note)
