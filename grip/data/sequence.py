"""The canonical sequence file: HDF5, schema ``grip.sequence`` v1 (docs/sequence_format.md).

One file holds one sequence: a body (model id, shape, per-frame root orientation,
root translation and joint rotations), one rigid object (id, cleaned-mesh path and
hash, per-frame rotation and translation), the frame rate, and optionally the
ground-truth hands, per-hand contact labels and interaction phases. Units are
metres, seconds and radians; the world is z-up and right-handed.

``write_sequence`` writes to a temporary name and renames when complete;
``read_sequence`` validates everything and raises ``SequenceFormatError`` naming
the file and the field.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import torch

import grip
from grip.data.untrusted_hdf5 import open_untrusted, read_bounded
from grip.files import atomic_hdf5
from grip.geometry.rotations import axis_angle_to_matrix

SCHEMA = "grip.sequence"
SCHEMA_VERSION = 1
BODY_MODELS = ("anny", "smplx")
MODEL_JOINTS = {"anny": 104, "smplx": 55}  # joints of each body model, root included: pose is (T, J - 1, 3)
PHASES = ("rest", "approach", "grasp", "manipulation", "release", "retreat")
ROTATION_TOLERANCE = 1e-3
MAX_DATASET_BYTES = 2**31  # a declared array larger than this is refused before reading (10 h of Anny poses: 1.3 GB)


class SequenceFormatError(ValueError):
    """A sequence file violates the schema; the message names the file and the field."""

    def __init__(self, path: str | Path, field_name: str, problem: str) -> None:
        self.path, self.field, self.problem = str(path), field_name, problem
        super().__init__(f"{path}: field '{field_name}': {problem}")


@dataclass
class Sequence:
    """One interaction sequence (T frames; hands ordered (left, right)).

    Attributes:
        sequence_id: name of the sequence within its dataset.
        body_model: "anny" or "smplx"; gender: the model variant ("neutral" for Anny).
        shape: (S,) phenotype (Anny) or betas (SMPL-X).
        root_orient: (T, 3) axis-angle of joint 0; root_transl: (T, 3) metres.
        pose: (T, J - 1, 3) axis-angle of joints 1..J-1 in the model's convention
            (the hands' finger joints included: they are the INPUT hands).
        fps: frames per second (> 0).
        object_id, object_mesh (path, relative to the file's folder or absolute),
        object_mesh_sha256: the rigid object; object_rotation (T, 3, 3) and
            object_transl (T, 3) pose it as ``v_world = R @ v + t``.
        hands_gt: optional (T, 2, 15, 3) ground-truth finger axis-angles, canonical order.
        contact: optional (T, 2) bool, hand in contact with the object.
        phase: optional (T,) int8 index into ``PHASES``.
        provenance: str attributes (grip_version, source_file, config_hash, ...).
    """

    sequence_id: str
    body_model: str
    shape: np.ndarray
    root_orient: np.ndarray
    root_transl: np.ndarray
    pose: np.ndarray
    fps: float
    object_id: str
    object_mesh: str
    object_mesh_sha256: str
    object_rotation: np.ndarray
    object_transl: np.ndarray
    gender: str = "neutral"
    hands_gt: np.ndarray | None = None
    contact: np.ndarray | None = None
    phase: np.ndarray | None = None
    provenance: dict[str, str] = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(self.root_transl.shape[0])

    @property
    def n_joints(self) -> int:
        return int(self.pose.shape[1]) + 1

    def joint_rotvec(self) -> np.ndarray:
        """(T, J, 3) axis-angles with the root at index 0."""
        return np.concatenate([self.root_orient[:, None], self.pose], axis=1)

    def joint_rotations(self, dtype: torch.dtype | None = None, joints: list[int] | None = None) -> torch.Tensor:
        """(T, J, 3, 3) rotation matrices of ``joint_rotvec()`` (only ``joints`` when given), computed in
        ``dtype`` (default: the arrays' own)."""
        rotvec = self.joint_rotvec() if joints is None else self.joint_rotvec()[:, joints]
        return axis_angle_to_matrix(torch.as_tensor(rotvec, dtype=dtype))

    def check_body_model(self, body: Any) -> None:
        """ValueError unless this sequence was written for ``body``: its model name, joint count and (for a
        gendered model such as SMPL-X) gender. ``body`` is a ``grip.body.BodyModel``."""
        gender = getattr(body, "gender", self.gender)
        if self.body_model != body.name or self.n_joints != body.n_joints or self.gender != gender:
            raise ValueError(
                f"sequence {self.sequence_id!r} is a {self.body_model} ({self.gender}) sequence with {self.n_joints} "
                f"joints; the body model is {body.name} ({gender}) with {body.n_joints}"
            )


# field name -> (trailing shape, None entries are free; kind)
_ARRAYS = {
    "body/shape": ((None,), "f", False),
    "body/root_orient": ((3,), "f", True),
    "body/root_transl": ((3,), "f", True),
    "body/pose": ((None, 3), "f", True),
    "object/rotation": ((3, 3), "f", True),
    "object/transl": ((3,), "f", True),
}
_OPTIONAL = {
    "hands_gt/finger_rotvec": ((2, 15, 3), "f", True),
    "contact/in_contact": ((2,), "b", True),
    "contact/phase": ((), "i", True),
}


_FIELD_OF = {  # file field -> Sequence attribute
    "body/shape": "shape",
    "body/root_orient": "root_orient",
    "body/root_transl": "root_transl",
    "body/pose": "pose",
    "object/rotation": "object_rotation",
    "object/transl": "object_transl",
    "hands_gt/finger_rotvec": "hands_gt",
    "contact/in_contact": "contact",
    "contact/phase": "phase",
}


def _arrays_of(seq: Sequence) -> dict[str, np.ndarray | None]:
    return {name: getattr(seq, attribute) for name, attribute in _FIELD_OF.items()}


def validate_sequence(seq: Sequence, path: str | Path = "<memory>") -> None:
    """Raise ``SequenceFormatError`` for the first schema violation."""
    if seq.body_model not in BODY_MODELS:
        raise SequenceFormatError(path, "body/model", f"{seq.body_model!r} is not one of {BODY_MODELS}")
    if not (isinstance(seq.fps, int | float | np.floating | np.integer) and np.isfinite(seq.fps) and seq.fps > 0):
        raise SequenceFormatError(path, "fps", f"must be a positive number, got {seq.fps!r}")
    for name in ("sequence_id", "object_id", "object_mesh"):
        if not isinstance(getattr(seq, name), str) or not getattr(seq, name):
            raise SequenceFormatError(path, name, "must be a non-empty string")
    arrays = _arrays_of(seq)
    n_frames = None
    for name, (trailing, kind, per_frame) in {**_ARRAYS, **_OPTIONAL}.items():
        value = arrays[name]
        if value is None:
            if name in _ARRAYS:
                raise SequenceFormatError(path, name, "is missing")
            continue
        value = np.asarray(value)
        _check_kind(path, name, value, kind)
        body = value.shape[1:] if per_frame else value.shape
        if len(body) != len(trailing) or any(t is not None and s != t for s, t in zip(body, trailing, strict=True)):
            expect = ("T",) * per_frame + tuple("*" if t is None else t for t in trailing)
            raise SequenceFormatError(path, name, f"has shape {value.shape}, expected {expect}")
        if per_frame:
            if value.shape[0] < 1:
                raise SequenceFormatError(path, name, "has zero frames; a sequence needs at least 1")
            if n_frames is None:
                n_frames = value.shape[0]
            elif value.shape[0] != n_frames:
                raise SequenceFormatError(path, name, f"has {value.shape[0]} frames, other fields have {n_frames}")
        if kind == "f":
            _check_finite_float32(path, name, value)
    if np.asarray(seq.shape).size == 0:
        raise SequenceFormatError(path, "body/shape", "is empty")
    if seq.n_joints != MODEL_JOINTS[seq.body_model]:
        raise SequenceFormatError(
            path,
            "body/pose",
            f"has {seq.n_joints - 1} joints, a {seq.body_model} pose has {MODEL_JOINTS[seq.body_model] - 1} "
            "(joints 1..J-1; the root is body/root_orient)",
        )
    rot = np.asarray(seq.object_rotation, dtype=np.float64)
    err = np.abs(rot @ np.swapaxes(rot, -1, -2) - np.eye(3)).max(axis=(-1, -2))
    det = np.linalg.det(rot)
    if (err > ROTATION_TOLERANCE).any() or (np.abs(det - 1) > ROTATION_TOLERANCE).any():
        frame = int(np.argmax(np.maximum(err, np.abs(det - 1))))
        raise SequenceFormatError(path, "object/rotation", f"frame {frame} is not a rotation matrix")
    if seq.phase is not None and (np.asarray(seq.phase) < 0).any() | (np.asarray(seq.phase) >= len(PHASES)).any():
        raise SequenceFormatError(path, "contact/phase", f"values must index {PHASES}")


def _check_finite_float32(path, name: str, value: np.ndarray) -> None:
    """Every value finite, and finite once stored as float32 (the file's dtype: 1e39 would be written as inf)."""
    if not np.isfinite(value).all():
        bad = np.argwhere(~np.isfinite(value))[0].tolist()
        raise SequenceFormatError(path, name, f"has non-finite values (first at index {bad})")
    beyond = np.abs(value) > np.finfo(np.float32).max
    if beyond.any():
        bad = np.argwhere(beyond)[0].tolist()
        raise SequenceFormatError(
            path,
            name,
            f"has values beyond float32's range, which the file stores (first at index {bad}: {value[tuple(bad)]:.3g})",
        )


def _check_kind(path, name: str, value: np.ndarray, kind: str) -> None:
    ok = {
        "f": np.issubdtype(value.dtype, np.floating),
        "b": value.dtype == np.bool_,
        "i": np.issubdtype(value.dtype, np.integer),
    }[kind]
    if not ok:
        want = {"f": "floating point", "b": "bool", "i": "integer"}[kind]
        raise SequenceFormatError(path, name, f"has dtype {value.dtype}, expected {want}")


def as_written(seq: Sequence) -> Sequence:
    """``seq`` with every array in the dtype the file stores (floats as float32), as a reader will see it."""
    arrays = {name: None if v is None else np.asarray(v) for name, v in _arrays_of(seq).items()}
    with np.errstate(over="ignore"):  # an overflow becomes inf, which validation then names
        stored = {
            name: v.astype(np.float32) if v is not None and np.issubdtype(v.dtype, np.floating) else v
            for name, v in arrays.items()
        }
    return dataclasses.replace(seq, **{_FIELD_OF[name]: value for name, value in stored.items()})


def write_sequence(seq: Sequence, path: str | Path) -> Path:
    """Validate ``seq`` as it will be stored (float32: a value that overflows fails here, not at reading) and
    write it to ``path`` atomically (``grip.files.atomic_hdf5``: a full disk is one clean ``OSError``).

    The file holds no time of writing, so the same sequence gives the same bytes; ``created_utc`` is written
    only when ``seq.provenance`` gives it (the synth engine states there that it records none).
    """
    path = Path(path)
    stored = as_written(seq)
    validate_sequence(stored, path)
    with atomic_hdf5(path) as f:
        f.attrs.update(
            {
                "schema": SCHEMA,
                "schema_version": SCHEMA_VERSION,
                "sequence_id": seq.sequence_id,
                "fps": float(seq.fps),
                "n_frames": seq.n_frames,
            }
        )
        if "created_utc" in seq.provenance:
            f.attrs["created_utc"] = seq.provenance["created_utc"]
        f.attrs["grip_version"] = seq.provenance.get("grip_version", grip.__version__)
        for key, value in seq.provenance.items():
            if key not in ("grip_version", "created_utc"):
                f.attrs[f"provenance_{key}"] = str(value)
        body = f.create_group("body")
        body.attrs.update({"model": seq.body_model, "gender": seq.gender, "n_joints": seq.n_joints})
        obj = f.create_group("object")
        obj.attrs.update({"id": seq.object_id, "mesh": seq.object_mesh, "mesh_sha256": seq.object_mesh_sha256})
        for name, value in _arrays_of(stored).items():
            if value is None:
                continue
            chunks = value.ndim > 0 and value.shape[0] > 1
            f.create_dataset(name, data=value, compression="gzip" if chunks else None, chunks=True if chunks else None)
    return path


def _read_open_file(path: Path, f: h5py.File) -> tuple[dict[str, Any], dict[str, Any], dict[str, str]]:
    """(attributes, arrays, provenance) of an open sequence file; ``SequenceFormatError`` for a schema problem."""
    if f.attrs.get("schema") != SCHEMA:
        raise SequenceFormatError(path, "schema", f"is {f.attrs.get('schema')!r}, expected {SCHEMA!r}")
    if int(f.attrs.get("schema_version", -1)) != SCHEMA_VERSION:
        raise SequenceFormatError(
            path, "schema_version", f"is {f.attrs.get('schema_version')}, this grip reads {SCHEMA_VERSION}"
        )
    data = {}
    for name in (*_ARRAYS, *_OPTIONAL):
        if name not in f:
            if name in _ARRAYS:
                raise SequenceFormatError(path, name, "is missing")
            data[name] = None
            continue
        data[name] = read_bounded(f[name], path, name, SequenceFormatError, MAX_DATASET_BYTES)
    attrs = {
        "fps": _attr(path, f, "fps"),
        "sequence_id": str(_attr(path, f, "sequence_id")),
        "body_model": str(_attr(path, f, "model", "body")),
        "gender": str(f["body"].attrs.get("gender", "neutral")),
        "object_id": str(_attr(path, f, "id", "object")),
        "object_mesh": str(_attr(path, f, "mesh", "object")),
        "object_mesh_sha256": str(_attr(path, f, "mesh_sha256", "object")),
    }
    provenance = {"grip_version": str(f.attrs.get("grip_version", ""))}
    provenance |= {k[len("provenance_") :]: str(v) for k, v in f.attrs.items() if k.startswith("provenance_")}
    return attrs, data, provenance


def read_sequence(path: str | Path) -> Sequence:
    """Read and validate a sequence file; every problem names the file and the field."""
    path = Path(path)
    if not path.is_file():
        raise SequenceFormatError(path, "<file>", "does not exist")
    with open_untrusted(path, SequenceFormatError) as f:
        try:
            attrs, data, provenance = _read_open_file(path, f)
        except SequenceFormatError:
            raise
        except (OSError, KeyError, RuntimeError, TypeError, ValueError, MemoryError, SystemError) as exc:
            # a damaged object header, a dangling or looping link, an attribute of the wrong kind
            raise SequenceFormatError(path, "<file>", f"is damaged ({type(exc).__name__}: {exc})") from exc
    try:
        fps = float(attrs.pop("fps"))
    except (TypeError, ValueError) as exc:
        raise SequenceFormatError(path, "fps", "is not a number") from exc
    seq = Sequence(
        **attrs,
        fps=fps,
        shape=data["body/shape"],
        root_orient=data["body/root_orient"],
        root_transl=data["body/root_transl"],
        pose=data["body/pose"],
        object_rotation=data["object/rotation"],
        object_transl=data["object/transl"],
        hands_gt=data["hands_gt/finger_rotvec"],
        contact=data["contact/in_contact"],
        phase=data["contact/phase"],
        provenance=provenance,
    )
    validate_sequence(seq, path)
    return seq


def read_sequence_id(path: str | Path) -> str:
    """The ``sequence_id`` of a sequence file, without reading its arrays."""
    with open_untrusted(path, SequenceFormatError) as f:
        return str(_attr(Path(path), f, "sequence_id"))


def _attr(path: Path, f: h5py.File, key: str, group: str | None = None):
    node = f if group is None else f.get(group)
    where = key if group is None else f"{group}/{key}"
    if node is None:
        raise SequenceFormatError(path, group, "is missing")
    try:
        if key not in node.attrs:
            raise SequenceFormatError(path, where, "is missing")
        return node.attrs[key]
    except (OSError, ValueError, TypeError, RuntimeError, SystemError, KeyError) as exc:  # a damaged attribute
        raise SequenceFormatError(path, where, f"is unreadable ({exc})") from exc
