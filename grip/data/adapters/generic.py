"""The generic input format: one ``.npz`` (no object arrays) or HDF5 file per sequence.

The recommended way to bring any dataset in: write the fields below (docs/generic_format.md)
and point the workflow at the folder. Units metres / radians, z-up world, object pose
``v_world = R @ v + t`` (column vectors), any frame rate (resampled to 30 fps).

=================  ==================  ============================================================
field              shape / type        meaning
=================  ==================  ============================================================
body_model         str                 ``anny`` (104 joints) or ``smplx`` (55 joints)
gender             str, optional       ``neutral`` (default; Anny), ``male`` / ``female`` (SMPL-X)
shape              (S,) float          Anny phenotype or SMPL-X betas
fps                float > 0           frames per second of the arrays below
root_orient        (T, 3) float        axis-angle of joint 0
root_transl        (T, 3) float        root translation (the model's convention)
pose               (T, J-1, 3) float   axis-angle of joints 1..J-1, fingers included (the INPUT hands)
object_id          str                 object name (letters, digits, ``_.+-``)
object_mesh        str                 mesh path, relative to the file's folder or absolute
object_rotation    (T, 3, 3) float     object rotation matrices, or instead:
object_rotvec      (T, 3) float        object axis-angles (give exactly one of the two)
object_transl      (T, 3) float        object translation
hands_gt           (T, 2, 15, 3), opt  ground-truth fingers, (left, right), thumb..pinky
contact            (T, 2) bool, opt    hand in contact with the object (0/1 integers accepted)
phase              (T,) int, opt       index into (rest, approach, grasp, manipulation, release, retreat)
split              str, optional       ``train``, ``val`` / ``validation`` or ``test`` (provenance ``split``)
=================  ==================  ============================================================

``.npz`` files are read member by member without pickle (``allow_pickle=False``
semantics); strings are 0-d unicode arrays (``np.savez(f, body_model="smplx", ...)``).
In HDF5 the arrays are datasets at the root and the strings / ``fps`` either root
attributes or scalar datasets.

``list_sequences`` reads only ``object_id``, ``object_mesh`` and ``split`` of each file,
so the workflow can share one cleaned mesh per object and select sequences by split;
a file whose fields cannot be read is still listed (no object id, no split) and fails
in its own jobs with the reader's error.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import h5py
import numpy as np
import roma
import torch

from grip.data.adapters.base import (
    SMPLX_GENDERS,
    Adapter,
    AdapterError,
    SequenceEntry,
    check_rotations,
    existing_mesh,
    float_array,
    is_safe_id,
    numeric_array,
    pickle_error,
    positive_number,
    require,
    same_frames,
    text_value,
)
from grip.data.safe_pickle import PickleDataError, load_npz_arrays
from grip.data.sequence import MODEL_JOINTS, PHASES, Sequence
from grip.data.untrusted_hdf5 import open_untrusted, read_bounded
from grip.files import sha256_file

log = logging.getLogger(__name__)

FIELDS = (
    "body_model",
    "gender",
    "shape",
    "fps",
    "root_orient",
    "root_transl",
    "pose",
    "object_id",
    "object_mesh",
    "object_rotation",
    "object_rotvec",
    "object_transl",
    "hands_gt",
    "contact",
    "phase",
    "split",
)
SPLITS = ("train", "val", "validation", "test")
LISTED_FIELDS = ("object_id", "object_mesh", "split")  # what list_sequences reads of each file
MAX_LISTED_BYTES = 1 << 16  # a listed string field larger than this is treated as unreadable
SUFFIXES = (".npz", ".h5", ".hdf5")
MAX_DATASET_BYTES = 4 << 30  # a dataset declaring more is refused before it is read


@dataclass
class GenericAdapter(Adapter):
    """Generic ``.npz`` / HDF5 files (docs/generic_format.md) -> canonical sequences."""

    name: ClassVar[str] = "generic"
    MESH_FROM_FILE: ClassVar[bool] = True  # ``object_mesh`` is a path the file names

    def list_sequences(self, root: str | Path) -> list[SequenceEntry]:
        """Every ``.npz`` / ``.h5`` / ``.hdf5`` under ``root``; id = relative path without suffix.

        Each entry carries the file's ``object_id`` and ``split`` where they can be read
        (else None). ``AdapterError`` for two files with the same id, and for two files
        whose ``object_id`` is the same but whose ``object_mesh`` files differ.
        """
        root = Path(root)
        paths: dict[str, Path] = {}
        for path in sorted(p for p in root.rglob("*") if p.suffix in SUFFIXES and p.is_file()):
            sequence_id = path.relative_to(root).with_suffix("").as_posix()
            if not is_safe_id(sequence_id):
                log.warning("generic: skipping %s: its name is not a safe sequence id", path)
                continue
            if sequence_id in paths:
                raise AdapterError(path, "sequence_id", f"{sequence_id!r} is also {paths[sequence_id]}")
            paths[sequence_id] = path
        listed = [_listed_entry(key, paths[key]) for key in sorted(paths)]
        _check_one_mesh_per_object(listed)
        return [entry for entry, _ in listed]

    def sequence_id_for(self, path: Path) -> str:
        return path.stem

    def _read(self, path: Path, sequence_id: str) -> Sequence:
        fields = read_fields(path)
        return sequence_from_fields(fields, path, sequence_id)


def _listed_entry(sequence_id: str, path: Path) -> tuple[SequenceEntry, Path | None]:
    """The entry of one file and its resolved mesh; object id / split None where unreadable or invalid.

    The object id is kept only with an existing mesh file: the workflow cleans an
    object's mesh from its first sequence, which must therefore name a usable mesh.
    """
    fields = listed_fields(path)
    object_id, split = fields.get("object_id"), fields.get("split")
    mesh = _listed_mesh(path, fields.get("object_mesh"))
    if object_id is not None and (not is_safe_id(object_id) or "/" in object_id or mesh is None):
        object_id = None
    entry = SequenceEntry(sequence_id, path, object_id=object_id, split=split if split in SPLITS else None)
    return entry, mesh if object_id is not None else None


def listed_fields(path: Path) -> dict[str, str]:
    """The ``LISTED_FIELDS`` of a file that read as text; never raises (unreadable fields are left out)."""
    out: dict[str, str] = {}
    try:
        if path.suffix == ".npz":
            raw = {key: _npz_member(path, key) for key in LISTED_FIELDS}
        else:
            with open_untrusted(path, AdapterError) as f:
                raw = {key: _hdf5_small_value(f, key) for key in LISTED_FIELDS}
    except Exception as exc:  # untrusted files: any failure to open leaves the entry without fields
        log.debug("generic: %s: cannot read its listed fields (%s)", path, exc)
        return out
    for key, value in raw.items():
        try:
            out[key] = text_value(value, path, key)
        except AdapterError:
            continue
    return out


def _npz_member(path: Path, key: str) -> object:
    """One small member of an ``.npz`` (no pickle), or None when absent, too large or unreadable."""
    try:
        return load_npz_arrays(path, members=(key,), max_member_bytes=MAX_LISTED_BYTES).get(key)
    except PickleDataError:
        return None


def _hdf5_small_value(f: h5py.File, key: str) -> object:
    """A small root dataset or attribute ``key``, or None when absent, too large or unreadable."""
    try:
        if key in f:
            node = f[key]
            if isinstance(node, h5py.Dataset) and node.size * node.dtype.itemsize <= MAX_LISTED_BYTES:
                return node[()]
            return None
        return f.attrs.get(key)
    except Exception:  # a damaged object header or an attribute type h5py cannot read
        return None


def _listed_mesh(path: Path, mesh_field: str | None) -> Path | None:
    """The resolved ``object_mesh`` of a file when it names an existing file, else None."""
    if mesh_field is None:
        return None
    try:
        mesh = (path.parent / Path(mesh_field)).resolve()
        return mesh if mesh.is_file() else None
    except (OSError, ValueError, RuntimeError):  # NUL bytes, over-long names, symlink loops
        return None


def _check_one_mesh_per_object(listed: list[tuple[SequenceEntry, Path | None]]) -> None:
    """``AdapterError`` when two files give one ``object_id`` but different mesh files (path and content)."""
    first: dict[str, tuple[SequenceEntry, Path]] = {}
    for entry, mesh in listed:
        if entry.object_id is None or mesh is None:
            continue
        if entry.object_id not in first:
            first[entry.object_id] = (entry, mesh)
            continue
        other, other_mesh = first[entry.object_id]
        if mesh != other_mesh and not _same_content(mesh, other_mesh):
            raise AdapterError(
                entry.path,
                "object_mesh",
                f"is {str(mesh)!r}, but {other.path} with the same object_id {entry.object_id!r} has "
                f"{str(other_mesh)!r}; an object_id names one mesh (give the files one mesh, or different ids)",
            )


def _same_content(a: Path, b: Path) -> bool:
    """True when both files read and hold the same bytes (sha256)."""
    try:
        return sha256_file(a, chars=16) == sha256_file(b, chars=16)
    except OSError:
        return False


def read_fields(path: Path, known: tuple[str, ...] = FIELDS) -> dict[str, Any]:
    """The ``known`` fields present in an ``.npz`` or HDF5 file."""
    if path.suffix == ".npz":
        try:
            data = load_npz_arrays(path)
        except PickleDataError as exc:
            raise pickle_error(exc) from exc
        return {key: value for key, value in data.items() if key in known}
    try:
        with open_untrusted(path, AdapterError) as f:
            out = {}
            for key in known:
                if key in f:
                    out[key] = read_bounded(f[key], path, key, AdapterError, MAX_DATASET_BYTES)
                elif key in f.attrs:
                    out[key] = f.attrs[key]
            return out
    except AdapterError:
        raise
    except (OSError, KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise AdapterError(path, "<file>", f"is not a readable HDF5 file ({exc})") from exc


def sequence_from_fields(fields: dict[str, Any], path: Path, sequence_id: str) -> Sequence:
    """A canonical sequence (at the source rate) from generic fields; ``AdapterError`` naming the field."""
    body_model = text_value(require(fields, "body_model", path, "body_model"), path, "body_model")
    if body_model not in MODEL_JOINTS:
        raise AdapterError(path, "body_model", f"{body_model!r} is not one of {tuple(MODEL_JOINTS)}")
    gender = text_value(fields["gender"], path, "gender") if "gender" in fields else "neutral"
    allowed = SMPLX_GENDERS if body_model == "smplx" else ("neutral",)
    if gender not in allowed:
        raise AdapterError(path, "gender", f"{gender!r} is not one of {allowed} for {body_model}")
    shape = numeric_array(require(fields, "shape", path, "shape"), path, "shape")
    if shape.ndim != 1 or shape.size == 0 or not np.isfinite(shape).all():
        raise AdapterError(path, "shape", f"must be a non-empty finite (S,) array, got shape {shape.shape}")
    fps = positive_number(require(fields, "fps", path, "fps"), path, "fps")

    def per_frame(key: str, trailing: tuple[int | None, ...]) -> np.ndarray:
        return float_array(require(fields, key, path, key), path, key, trailing)

    arrays = {
        "root_orient": per_frame("root_orient", (3,)),
        "root_transl": per_frame("root_transl", (3,)),
        "pose": per_frame("pose", (MODEL_JOINTS[body_model] - 1, 3)),
    }
    if "hands_gt" in fields:
        arrays["hands_gt"] = per_frame("hands_gt", (2, 15, 3))
    scene, scene_arrays = scene_from_fields(fields, path)
    same_frames({**arrays, **scene_arrays}, path)
    return Sequence(
        sequence_id=sequence_id,
        body_model=body_model,
        gender=gender,
        shape=shape,
        root_orient=arrays["root_orient"],
        root_transl=arrays["root_transl"],
        pose=arrays["pose"],
        fps=fps,
        hands_gt=arrays.get("hands_gt"),
        **scene,
    )


def scene_from_fields(fields: dict[str, Any], path: Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The object, its motion, the labels and the split of a generic file: (``Sequence`` keyword arguments, the
    per-frame arrays to check for one frame count); ``AdapterError`` naming the field."""

    def per_frame(key: str, trailing: tuple[int | None, ...]) -> np.ndarray:
        return float_array(require(fields, key, path, key), path, key, trailing)

    arrays = {"object_transl": per_frame("object_transl", (3,))}
    if ("object_rotation" in fields) == ("object_rotvec" in fields):
        raise AdapterError(path, "object_rotation", "give exactly one of object_rotation (T,3,3) / object_rotvec (T,3)")
    if "object_rotation" in fields:
        rotation = per_frame("object_rotation", (3, 3))
        check_rotations(rotation, path, "object_rotation")
        arrays["object_rotation"] = rotation
    else:
        rotvec = per_frame("object_rotvec", (3,))
        arrays["object_rotvec"] = rotvec
        rotation = roma.rotvec_to_rotmat(torch.as_tensor(rotvec)).numpy()
    contact = _contact(fields["contact"], path) if "contact" in fields else None
    phase = _phase(fields["phase"], path) if "phase" in fields else None
    arrays |= {} if contact is None else {"contact": contact}
    arrays |= {} if phase is None else {"phase": phase}
    object_id = text_value(require(fields, "object_id", path, "object_id"), path, "object_id")
    if not is_safe_id(object_id) or "/" in object_id:
        raise AdapterError(path, "object_id", f"{object_id!r} is not a plain name (letters, digits, '_.+-')")
    mesh_field = text_value(require(fields, "object_mesh", path, "object_mesh"), path, "object_mesh")
    mesh, digest = existing_mesh(path.parent / Path(mesh_field), path, "object_mesh")
    fps = positive_number(require(fields, "fps", path, "fps"), path, "fps")
    provenance = {"source_fps": f"{fps:g}"}
    if "split" in fields:
        provenance["split"] = _split(fields["split"], path)
    scene = {
        "object_id": object_id,
        "object_mesh": mesh,
        "object_mesh_sha256": digest,
        "object_rotation": rotation,
        "object_transl": arrays["object_transl"],
        "contact": contact,
        "phase": phase,
        "provenance": provenance,
    }
    return scene, arrays


def _contact(value: Any, path: Path) -> np.ndarray:
    """(T, 2) bool from bool or 0/1 integers."""
    if isinstance(value, np.ndarray) and value.dtype == np.bool_:
        array = value
    else:
        numbers = numeric_array(value, path, "contact")
        if not np.isin(numbers, (0.0, 1.0)).all():
            raise AdapterError(path, "contact", "must be bool (or 0/1)")
        array = numbers.astype(bool)
    if array.ndim != 2 or array.shape[1] != 2 or array.shape[0] < 1:
        raise AdapterError(path, "contact", f"has shape {array.shape}, expected (T, 2)")
    return array


def _split(value: Any, path: Path) -> str:
    """One of ``SPLITS``."""
    split = text_value(value, path, "split")
    if split not in SPLITS:
        raise AdapterError(path, "split", f"{split!r} is not one of {SPLITS}")
    return split


def _phase(value: Any, path: Path) -> np.ndarray:
    """(T,) int8 indices into ``PHASES``."""
    if not isinstance(value, np.ndarray) or value.dtype.kind not in "iu":
        raise AdapterError(path, "phase", "must be an integer array")
    if value.ndim != 1 or value.shape[0] < 1:
        raise AdapterError(path, "phase", f"has shape {value.shape}, expected (T,)")
    if ((value < 0) | (value >= len(PHASES))).any():
        raise AdapterError(path, "phase", f"values must index {PHASES}")
    return value.astype(np.int8)
