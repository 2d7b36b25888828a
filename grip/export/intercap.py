"""An upgraded SMPL-X sequence written back as an InterCap segment (the inverse of ``grip.data.adapters.intercap``).

Into the folder ``out`` (a ``Seg_<k>`` folder of its own, e.g. ``<root>/Res_grip/<subject>/<object>/Seg_<k>``):

* ``res_1.pkl``: a plain dict of (T, n) float arrays: ``transl``, ``global_orient``,
  ``body_pose`` (63), ``left_hand_pose`` / ``right_hand_pose`` (45: coefficients in the
  model's full hand PCA basis, ``hand = coeffs @ hands_components (+ hands_mean unless
  flat_hand_mean)``, the NEW hands), ``betas`` (the sequence's shape on every frame),
  ``jaw_pose``, ``leye_pose``, ``reye_pose``, ``expression`` (the source's when given,
  else zeros), and ``grip_provenance`` (str -> str, with the hand convention);
* ``res_2.pkl``: ``ob_pose``, ``ob_trans`` (T, 3) and ``grip_provenance``.

The world goes back to InterCap's: the canonical file is rotated by ``Q`` (its
``up_axis`` provenance, ``-y`` by default) and the export by ``Q^T`` (root about the rest
pelvis, object rotation ``Q^T R``, translation ``Q^T t``). Pickle protocol 4; numpy
arrays and plain containers only, which grip's restricted unpickler reads back.
``res_2.pkl`` is written before ``res_1.pkl`` (the file listing finds a segment by it).
"""

from __future__ import annotations

import pickle
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import roma
import torch

from grip.data.adapters.base import SmplxModelInfo, rotate_smplx_world, up_axis_rotation
from grip.data.safe_pickle import PickleDataError, safe_load
from grip.data.sequence import Sequence
from grip.export.base import ExportError, atomic_write, hand_pca_coefficients, smplx_hands

BODY_FILE, OBJECT_FILE = "res_1.pkl", "res_2.pkl"
N_EXPRESSION = 10


def source_expression(source: Path | None, n_frames: int) -> np.ndarray:
    """(T, E) ``expression`` of the source segment's ``res_1.pkl`` (list of frames or dict), else zeros (T, 10)."""
    path = None if source is None else source / BODY_FILE
    if path is None or not path.is_file():
        return np.zeros((n_frames, N_EXPRESSION))
    try:
        with open(path, "rb") as fh:
            data = safe_load(fh, path)
        if isinstance(data, Mapping):
            rows = np.asarray(data["expression"], dtype=np.float64).reshape(n_frames, -1)
        else:
            rows = np.concatenate([np.asarray(f["expression"], dtype=np.float64).reshape(1, -1) for f in data])
    except (OSError, PickleDataError, KeyError, TypeError, ValueError) as exc:
        raise ExportError(f"{path}: no usable per-frame expression ({type(exc).__name__}: {exc})") from exc
    if rows.shape[0] != n_frames or not np.isfinite(rows).all():
        raise ExportError(f"{path}: expression has {rows.shape[0]} frames, the sequence has {n_frames}")
    return rows


def intercap_files(
    seq: Sequence, smplx_dir: str | Path | None, provenance: dict[str, str], source: Path | None
) -> tuple[dict, dict]:
    """(res_1 content, res_2 content)."""
    info = SmplxModelInfo.load(smplx_dir, seq.gender)
    flat = seq.provenance.get("flat_hand_mean", "False") == "True"
    back = up_axis_rotation(seq.provenance.get("up_axis", "-y")).T
    shape = seq.shape.astype(np.float64)
    root_orient, transl = rotate_smplx_world(back, seq.root_orient, seq.root_transl, info.pelvis(shape))
    left, right = smplx_hands(seq)
    stamp = {
        **provenance,
        "flat_hand_mean": str(flat),
        "hand_pose": "45 coefficients in the SMPL-X model's full hand PCA basis",
    }
    n = seq.n_frames
    body = {
        "transl": transl,
        "global_orient": root_orient,
        "body_pose": seq.pose[:, :21].reshape(n, 63).astype(np.float64),
        "left_hand_pose": hand_pca_coefficients(left, info.hands_components["left"], info.hands_mean["left"], flat),
        "right_hand_pose": hand_pca_coefficients(right, info.hands_components["right"], info.hands_mean["right"], flat),
        "betas": np.tile(shape, (n, 1)),
        "jaw_pose": seq.pose[:, 21].astype(np.float64),
        "leye_pose": seq.pose[:, 22].astype(np.float64),
        "reye_pose": seq.pose[:, 23].astype(np.float64),
        "expression": source_expression(source, n),
        "grip_provenance": stamp,
    }
    rotation = torch.as_tensor(back @ seq.object_rotation.astype(np.float64))
    objects = {
        "ob_pose": roma.rotmat_to_rotvec(rotation).numpy(),
        "ob_trans": seq.object_transl.astype(np.float64) @ back.T,
        "grip_provenance": stamp,
    }
    return body, objects


def write_intercap(
    seq: Sequence, out: Path, smplx_dir: str | Path | None, provenance: dict[str, str], source: Path | None
) -> Path:
    """Write ``out/res_2.pkl`` then ``out/res_1.pkl`` (each atomically); returns ``out``."""
    body, objects = intercap_files(seq, smplx_dir, provenance, source)
    atomic_write(out / OBJECT_FILE, lambda fh: pickle.dump(objects, fh, protocol=4))
    atomic_write(out / BODY_FILE, lambda fh: pickle.dump(body, fh, protocol=4))
    return out
