"""An upgraded SMPL-X sequence written back as a GRAB ``.npz`` (the inverse of ``grip.data.adapters.grab``).

The source GRAB file supplies everything the canonical sequence does not carry
(subject, intent, template paths, table, contact, the MANO hand fits ``lhand`` /
``rhand``, expression): every per-frame array of it is taken at the sequence's frames
(120 -> 30 fps: every 4th). Then, from the upgraded sequence:

* ``body.params``: ``transl``, ``global_orient``, ``body_pose``, ``jaw_pose``,
  ``leye_pose``, ``reye_pose``, and the NEW hands: ``left_hand_pose`` /
  ``right_hand_pose`` (T, 45) are coefficients in the model's full 45-component hand
  PCA basis with ``n_comps = 45`` (what GRAB's loader and ``smplx.create(use_pca=True,
  num_pca_comps=45)`` expand: ``hand = coeffs @ hands_components (+ hands_mean unless
  flat_hand_mean)``), and ``fullpose`` (T, 165) holds the absolute 45-d axis-angles;
* ``object.params``: ``global_orient`` of ``R^T`` (GRAB poses rows ``v @ R + t``) and
  ``transl``;
* ``framerate``, ``n_frames``, ``n_comps``; a ``grip`` dictionary: the provenance and
  the hand conventions (``flat_hand_mean``, what ``*_hand_pose`` and ``fullpose`` hold).

Values are stored as GRAB stores them: each a 0-d object array (a pickle; GRAB's own
readers use ``allow_pickle=True``, grip reads it with its restricted unpickler).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import roma
import torch

from grip.data.adapters.base import SmplxModelInfo
from grip.data.resample import frame_positions
from grip.data.safe_pickle import PickleDataError, load_npz_objects
from grip.data.sequence import Sequence
from grip.export.base import ExportError, hand_pca_coefficients, smplx_hands, write_export_npz
from grip.files import portable_path

HAND_POSE_NOTE = "45 coefficients in the SMPL-X model's full hand PCA basis (n_comps=45)"
FULLPOSE_NOTE = "absolute axis-angles, hands included (identity = flat hand)"


def _frames(value: Any, n_frames: int, index: np.ndarray) -> Any:
    """Every per-frame array (leading axis ``n_frames``) inside ``value`` taken at ``index``."""
    if isinstance(value, dict):
        return {k: _frames(v, n_frames, index) for k, v in value.items()}
    if isinstance(value, np.ndarray) and value.ndim >= 1 and value.shape[0] == n_frames:
        return value[index]
    return value


def _source_frames(raw: dict[str, Any], source: Path, seq: Sequence) -> tuple[int, np.ndarray]:
    """(source frame count, (T,) source frame of each sequence frame); ``ExportError`` if they do not pair up."""
    try:
        n_raw = int(np.asarray(raw["body"]["params"]["transl"]).shape[0])
        fps = float(np.asarray(raw["framerate"]).reshape(-1)[0])
    except (KeyError, TypeError, IndexError, ValueError) as exc:
        raise ExportError(f"{source}: not a GRAB sequence file ({type(exc).__name__}: {exc})") from exc
    positions = frame_positions(n_raw, fps, seq.fps)
    if len(positions) != seq.n_frames:
        raise ExportError(
            f"{source}: {n_raw} frames at {fps:g} fps give {len(positions)} at {seq.fps:g}, "
            f"the sequence has {seq.n_frames}: not the source of this sequence"
        )
    return n_raw, np.floor(positions + 0.5).astype(np.int64)


def grab_record(seq: Sequence, source: Path, smplx_dir: str | Path | None, provenance: dict[str, str]) -> dict:
    """The content of the exported GRAB file (python objects in GRAB's key layout)."""
    try:
        raw = load_npz_objects(source)
    except PickleDataError as exc:
        raise ExportError(f"{source}: {exc.member}: {exc.problem}") from exc
    n_raw, index = _source_frames(raw, source, seq)
    record = _frames(raw, n_raw, index)
    flat = seq.provenance.get("flat_hand_mean", "False") == "True"
    info = SmplxModelInfo.load(smplx_dir, seq.gender)
    left, right = smplx_hands(seq)
    n = seq.n_frames
    params = dict(record["body"]["params"])
    params.update(
        transl=seq.root_transl.astype(np.float64),
        global_orient=seq.root_orient.astype(np.float64),
        body_pose=seq.pose[:, :21].reshape(n, 63).astype(np.float64),
        jaw_pose=seq.pose[:, 21].astype(np.float64),
        leye_pose=seq.pose[:, 22].astype(np.float64),
        reye_pose=seq.pose[:, 23].astype(np.float64),
        left_hand_pose=hand_pca_coefficients(left, info.hands_components["left"], info.hands_mean["left"], flat),
        right_hand_pose=hand_pca_coefficients(right, info.hands_components["right"], info.hands_mean["right"], flat),
        fullpose=seq.joint_rotvec().reshape(n, 165).astype(np.float64),
    )
    rotation = torch.as_tensor(np.swapaxes(seq.object_rotation, -1, -2), dtype=torch.float64)
    obj = dict(record["object"])
    obj["params"] = {
        **obj["params"],
        "transl": seq.object_transl.astype(np.float64),
        "global_orient": roma.rotmat_to_rotvec(rotation).numpy(),
    }
    conventions = {"flat_hand_mean": str(flat), "hand_pose": HAND_POSE_NOTE, "fullpose": FULLPOSE_NOTE}
    record.update(
        body={**record["body"], "params": params},
        object=obj,
        framerate=float(seq.fps),
        n_frames=n,
        n_comps=45,
        grip={**provenance, **conventions, "smplx_model": portable_path(info.path)},
    )
    return record


def write_grab(seq: Sequence, source: Path, out: Path, smplx_dir: str | Path | None, provenance: dict) -> Path:
    """Write the GRAB ``.npz`` (every value a 0-d object array), atomically."""
    record = grab_record(seq, source, smplx_dir, provenance)
    arrays = {}
    for key, value in record.items():
        holder = np.empty((), dtype=object)
        holder[()] = value
        arrays[key] = holder
    return write_export_npz(out, arrays, allow_pickle=True)
