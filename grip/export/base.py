"""What every export shares: the error type, provenance, the source-file lookup, safe atomic writes.

* ``export_provenance``: grip version, weights and config hashes (from the upgraded
  file's ``predict_*`` provenance), the source file and its sha256, the exported
  sequence file and its sha256, the format, the time.
* ``resolve_source``: the raw dataset file a canonical sequence came from: ``--source``,
  else the file's ``source_file`` provenance, followed through intermediate canonical
  files (ingest -> prepare -> predict each record the previous file).
* ``check_target``: an export never replaces its source or the sequence it reads.
* ``in_source_frame``: the sequence back in the units and up axis it was read in (``source.units`` /
  ``up_axis``, ``grip ingest --units / --up-axis``), for the dataset formats.
* ``atomic_write``: a temporary name in the target's folder, renamed when complete.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

import numpy as np

import grip
from grip.data.adapters.base import SmplxModelInfo
from grip.data.adapters.units import from_metres_z_up, source_frame
from grip.data.sequence import SCHEMA, Sequence, SequenceFormatError
from grip.data.untrusted_hdf5 import open_untrusted
from grip.files import atomic_path, portable_path, sha256_file, write_npz

NETWORKS = ("cnet", "rnet", "anet")
MAX_SOURCE_HOPS = 8


class ExportError(ValueError):
    """An export cannot be written (names the file and what is wrong)."""


def in_source_frame(seq: Sequence, smplx_dir: str | Path | None) -> Sequence:
    """``seq`` in the units and up axis it was read in (``from_metres_z_up``); a y-up SMPL-X body turns about
    its rest pelvis as at reading, from the model files in ``smplx_dir`` (else ``GRIP_SMPLX_DIR``)."""
    try:
        _, up_axis = source_frame(seq)
    except ValueError as exc:
        raise ExportError(f"{seq.sequence_id}: provenance {exc}") from exc
    pivot = None
    if up_axis != "z" and seq.body_model == "smplx":
        pivot = SmplxModelInfo.load(smplx_dir, seq.gender).pelvis(np.asarray(seq.shape, dtype=np.float64))
    return from_metres_z_up(seq, pivot)


def source_digest(source: Path | None) -> str:
    """sha256 of the source file; of a source folder (an InterCap segment), JSON {file name: sha256}."""
    if source is None or not source.exists():
        return "unavailable"
    if source.is_dir():
        return json.dumps({p.name: sha256_file(p) for p in sorted(source.iterdir()) if p.is_file()})
    return sha256_file(source)


def export_provenance(seq: Sequence, sequence_file: Path, source: Path | None, fmt: str) -> dict[str, str]:
    """The provenance every export carries (str -> str)."""
    weights = {n: seq.provenance[f"predict_{n}_sha256"] for n in NETWORKS if f"predict_{n}_sha256" in seq.provenance}
    config_hash = seq.provenance.get("predict_config_hash", seq.provenance.get("config_hash", "unknown"))
    return {
        "grip_version": grip.__version__,
        "format": fmt,
        "weights_sha256": json.dumps(weights) if weights else "unknown",
        "config_hash": config_hash,
        "hands": seq.provenance.get("hands", "input"),
        "sequence_file": portable_path(sequence_file),
        "sequence_sha256": sha256_file(sequence_file),
        "source_file": portable_path(source) if source is not None else "unavailable",
        "source_sha256": source_digest(source),
    }


def _canonical_source(path: Path) -> str | None:
    """The ``source_file`` provenance of a canonical sequence file, or None for any other file."""
    try:
        with open_untrusted(path, SequenceFormatError) as f:
            if f.attrs.get("schema") != SCHEMA:
                return None
            value = f.attrs.get("provenance_source_file")
            return None if value is None else str(value)
    except (OSError, ValueError):  # SequenceFormatError is one: not a canonical file we may read
        return None


def _existing(raw: str, relative_to: Path) -> Path | None:
    path = Path(raw)
    for candidate in (path, relative_to / path):
        if candidate.exists():
            return candidate
    return None


def resolve_source(seq: Sequence, sequence_file: Path, explicit: str | Path | None) -> Path | None:
    """The dataset file behind ``seq``: ``explicit``, else its provenance followed through canonical files."""
    if explicit is not None:
        if not Path(explicit).exists():
            raise ExportError(f"{explicit}: the source file does not exist")
        return Path(explicit)
    raw, base = seq.provenance.get("source_file"), sequence_file.parent
    for _ in range(MAX_SOURCE_HOPS):
        path = None if raw is None else _existing(raw, base)
        if path is None:
            return None
        upstream = _canonical_source(path) if path.is_file() else None
        if upstream is None:
            return path
        raw, base = upstream, path.parent
    return None


def check_target(out: Path, protected: list[Path]) -> None:
    """``ExportError`` when ``out`` is (or is a link to) one of the ``protected`` files."""
    for path in protected:
        same = path.exists() and out.exists() and os.path.samefile(out, path)
        if same or out.resolve() == path.resolve():
            raise ExportError(f"{out}: refusing to overwrite {path} (write the export next to it, under another name)")


def atomic_write(path: Path, write: Callable[[BinaryIO], None]) -> Path:
    """Call ``write(file)`` on a temporary file next to ``path``, then rename it to ``path``."""
    if path.is_dir():
        raise ExportError(f"{path} is a folder; give a file name")
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        write(fh)
    return path


def write_export_npz(path: Path, arrays: dict[str, np.ndarray], allow_pickle: bool = False) -> Path:
    """An uncompressed ``.npz`` as ``np.savez`` writes it, but byte-reproducible (``grip.files.write_npz``)."""
    if path.is_dir():
        raise ExportError(f"{path} is a folder; give a file name")
    return write_npz(path, arrays, compressed=False, allow_pickle=allow_pickle)


def hand_pca_coefficients(
    pose: np.ndarray, components: np.ndarray, mean: np.ndarray, flat_hand_mean: bool
) -> np.ndarray:
    """(T, 45) absolute hand pose -> (T, 45) coefficients in the model's FULL PCA basis.

    The exact inverse of ``grip.data.adapters.base.hand_pca_to_pose`` with all 45
    components: ``pose = coeffs @ components (+ mean unless flat_hand_mean)``.
    """
    basis = np.asarray(components, dtype=np.float64)
    if basis.shape != (45, 45) or np.linalg.cond(basis) > 1e8:
        raise ExportError(f"the model's hand PCA basis is not an invertible 45 x 45 matrix (shape {basis.shape})")
    relative = pose if flat_hand_mean else pose - np.asarray(mean, dtype=np.float64)
    return np.linalg.solve(basis.T, relative.T).T


def smplx_hands(seq: Sequence) -> tuple[np.ndarray, np.ndarray]:
    """(T, 45) left and right hand of a SMPL-X sequence's ``pose`` (absolute, SMPL-X joint order)."""
    return seq.pose[:, 24:39].reshape(-1, 45), seq.pose[:, 39:54].reshape(-1, 45)
