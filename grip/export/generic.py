"""An upgraded sequence as a generic-format ``.npz`` (docs/generic_format.md) or as the canonical HDF5.

* generic: every generic field (``object_rotation`` as matrices, the object mesh as an
  absolute path, ``hands_gt`` / ``contact`` / ``phase`` when present, ``split`` when the
  provenance has one the generic format accepts) plus
  ``grip_provenance``, a JSON string the generic adapter ignores. No object arrays:
  the file loads with ``np.load(allow_pickle=False)``.
* hdf5: the canonical file (``grip.data.sequence``), the provenance as ``export_*``
  attributes, the object mesh path re-expressed from the new file's folder.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from grip.data.adapters.generic import SPLITS
from grip.data.sequence import Sequence, write_sequence
from grip.export.base import write_export_npz
from grip.files import portable_path


def mesh_path(seq: Sequence, sequence_file: Path) -> Path:
    """The object mesh of ``seq`` as an absolute path (relative ones are relative to the file's folder)."""
    path = Path(seq.object_mesh)
    return (path if path.is_absolute() else sequence_file.parent / path).resolve()


def generic_fields(seq: Sequence, sequence_file: Path, provenance: dict[str, str]) -> dict[str, np.ndarray | str]:
    """The generic-format fields of ``seq``."""
    fields: dict[str, np.ndarray | str] = {
        "body_model": seq.body_model,
        "gender": seq.gender,
        "shape": np.asarray(seq.shape, dtype=np.float64),
        "fps": np.float64(seq.fps),
        "root_orient": seq.root_orient.astype(np.float64),
        "root_transl": seq.root_transl.astype(np.float64),
        "pose": seq.pose.astype(np.float64),
        "object_id": seq.object_id,
        "object_mesh": str(mesh_path(seq, sequence_file)),
        "object_rotation": seq.object_rotation.astype(np.float64),
        "object_transl": seq.object_transl.astype(np.float64),
        "grip_provenance": json.dumps(provenance, sort_keys=True),
    }
    for name in ("hands_gt", "contact", "phase"):
        if getattr(seq, name) is not None:
            fields[name] = np.asarray(getattr(seq, name))
    if seq.provenance.get("split") in SPLITS:  # another name would make the file unreadable as generic
        fields["split"] = seq.provenance["split"]
    return fields


def write_generic(seq: Sequence, sequence_file: Path, out: Path, provenance: dict[str, str]) -> Path:
    """Write the generic ``.npz`` atomically."""
    fields = generic_fields(seq, sequence_file, provenance)
    return write_export_npz(out, fields)


def write_hdf5(seq: Sequence, sequence_file: Path, out: Path, provenance: dict[str, str]) -> Path:
    """Write the canonical HDF5 (atomic, validated by ``write_sequence``)."""
    mesh = portable_path(mesh_path(seq, sequence_file), out.parent)
    stamped = {**seq.provenance, **{f"export_{k}": v for k, v in provenance.items()}}
    return write_sequence(dataclasses.replace(seq, object_mesh=mesh, provenance=stamped), out)
