"""What every dataset adapter shares: the interface, the error type, input checks, SMPL-X helpers.

An adapter turns one dataset's files into canonical sequences
(``grip.data.sequence.Sequence``, docs/sequence_format.md):

* ``list_sequences(root)`` names the sequences under a dataset folder from file
  names alone (nothing is opened), as ``SequenceEntry`` rows for the workflow's
  sequence table. Ids are ``/``-separated names checked by ``check_sequence_id``,
  so an id can never lead a path outside the folder it is joined to.
* ``read(entry_or_path)`` reads one sequence, converts it to the canonical
  conventions (metres, z-up, ``v_world = R @ v + t``, 30 fps via
  ``grip.data.resample``) and validates it. Every problem with the input raises
  ``AdapterError`` (a ``SequenceFormatError``) naming the file and the field;
  missing SMPL-X model files raise ``SmplxModelError`` (what to download, config key
  ``body_model.smplx_dir``); a pickle asking for code raises ``UnsafePickleError``.

SMPL-X datasets (GRAB, InterCap) store the body as SMPL-X parameters with PCA hand
poses. ``SmplxModelInfo`` reads what ingestion needs from the user's model file
(hand PCA basis and mean, the pelvis regressor); ``hand_pca_to_pose`` expands PCA
coefficients to the absolute 45-d hand pose and ``assemble_smplx_pose`` builds the
canonical 55-joint layout (0 global orient, 1-21 body, 22 jaw, 23-24 eyes, 25-39
left hand, 40-54 right hand, hands absolute as with ``flat_hand_mean=True``).
"""

from __future__ import annotations

import logging
import re
from abc import ABC, abstractmethod
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any, ClassVar

import numpy as np
import roma
import torch

from grip.body.smplx_backend import (
    HAND_START,
    SmplxModelError,
    canonical_finger_joints,
    read_model_arrays,
    resolve_model_file,
)
from grip.data.adapters.units import UNITS, UP_AXES, frame_warnings, to_metres_z_up
from grip.data.adapters.units import up_axis_rotation as up_axis_rotation  # re-exported: its old home
from grip.data.resample import TARGET_FPS, resample_sequence
from grip.data.safe_pickle import PickleDataError
from grip.data.sequence import Sequence, SequenceFormatError, validate_sequence
from grip.files import portable_path, sha256_file

log = logging.getLogger(__name__)

INPUT_HANDS = ("flat", "mean", "keep")
SMPLX_GENDERS = ("neutral", "male", "female")
N_SMPLX_JOINTS = 55
_ID_PART = r"[A-Za-z0-9][A-Za-z0-9_.+-]*"
_SAFE_ID = re.compile(rf"{_ID_PART}(/{_ID_PART})*")
MAX_ID_LENGTH = 200
MAX_ABS_VALUE = 1e6  # larger per-frame values (metres, radians, PCA coefficients) are garbage or wrong units
FPS_RANGE = (1.0, 10_000.0)  # source frame rates accepted (resampling 0.001 fps to 30 would need 30000x frames)


class AdapterError(SequenceFormatError):
    """A dataset file cannot be turned into a canonical sequence; names the file and the field."""


@dataclass(frozen=True)
class SequenceEntry:
    """One sequence of a dataset, named without opening its files.

    Attributes:
        id: ``/``-separated, checked by ``check_sequence_id`` (e.g. ``s1/mug_drink_1``).
        path: the file (or folder) ``Adapter.read`` takes.
        object_id: the object's name where the file layout tells it, else None.
        subject: the subject's name where the layout tells it, else None.
        split: ``train`` / ``val`` / ``test`` where the dataset has a standard split, else None.
    """

    id: str
    path: Path
    object_id: str | None = None
    subject: str | None = None
    split: str | None = None


class Adapter(ABC):
    """A dataset reader: list sequences by name, read one into a canonical ``Sequence``.

    ``MESH_FROM_FILE``: the object mesh path is a field of the (untrusted) data file (generic), not built from
    the adapter's configured folders and a checked object name; ``read(mesh_roots=...)`` then keeps it inside.
    """

    name: ClassVar[str]
    MESH_FROM_FILE: ClassVar[bool] = False

    @abstractmethod
    def list_sequences(self, root: str | Path) -> list[SequenceEntry]:
        """The dataset's sequences under ``root``, sorted by id, without loading any."""

    @abstractmethod
    def sequence_id_for(self, path: Path) -> str:
        """The id of the sequence stored at ``path`` (as ``list_sequences`` names it)."""

    @abstractmethod
    def _read(self, path: Path, sequence_id: str, **options: Any) -> Sequence:
        """The sequence at ``path`` in canonical conventions, at its source frame rate."""

    def read(
        self,
        source: SequenceEntry | str | Path,
        sequence_id: str | None = None,
        *,
        units: str = "m",
        up_axis: str = "z",
        smplx_dir: str | Path | None = None,
        mesh_roots: Iterable[str | Path] | None = None,
        **options: Any,
    ) -> Sequence:
        """Read one sequence: canonical conventions, 30 fps, validated, its units and up axis checked.

        ``source`` is a ``SequenceEntry`` (its id is used) or a path (the id is
        derived from it unless ``sequence_id`` is given); ``options`` are the
        adapter's per-sequence options (e.g. GRAB's ``betas_path``). ``units``
        (``m``, ``cm``, ``mm``) and ``up_axis`` (``z``, ``y``, ``-y``) say what the
        adapter's output is in, converted to metres and z-up
        (``grip.data.adapters.units.to_metres_z_up``; ``grip ingest --units / --up-axis``);
        a y-up SMPL-X body rotates about its rest pelvis, read from ``smplx_dir``
        (default: the adapter's own, else ``GRIP_SMPLX_DIR``). Then every sequence
        is checked (``frame_warnings``): likely millimetres, centimetres or a y-up
        world are logged as warnings naming the file and the fix. ``mesh_roots``: the folders a mesh path that a
        data file names must resolve inside (``grip ingest``: the dataset root and ``--mesh-root``); None: no check.
        """
        if units not in UNITS or up_axis not in UP_AXES:
            raise ValueError(f"units must be one of {list(UNITS)} and up_axis one of {list(UP_AXES)}")
        if isinstance(source, SequenceEntry):
            path, sequence_id = Path(source.path), sequence_id or source.id
        else:
            path = Path(source)
        if not path.exists():
            raise AdapterError(path, "<file>", "does not exist")
        sequence_id = check_sequence_id(sequence_id or self.sequence_id_for(path), path)
        try:
            seq = self._read(path, sequence_id, **options)
            if self.MESH_FROM_FILE and mesh_roots is not None:
                check_inside(Path(seq.object_mesh), mesh_roots, path, "object_mesh")
            pivot = None if up_axis == "z" else self._root_pivot(seq, smplx_dir)
        except SmplxModelError as exc:  # same type (callers ask for the download), but say which sequence needs it
            raise SmplxModelError(f"{path}: {exc}") from exc
        seq = to_metres_z_up(seq, units, up_axis, pivot)
        if not FPS_RANGE[0] <= seq.fps <= FPS_RANGE[1]:
            raise AdapterError(path, "fps", f"{seq.fps:g} is outside the accepted {FPS_RANGE[0]:g}..{FPS_RANGE[1]:g}")
        seq = resample_sequence(seq, TARGET_FPS)
        seq.provenance.setdefault("adapter", self.name)
        seq.provenance.setdefault("source_file", portable_path(path))
        if isinstance(source, SequenceEntry) and source.split:
            seq.provenance.setdefault("split", source.split)  # what training and evaluation select by
        validate_sequence(seq, path)
        for warning in frame_warnings(seq):
            log.warning("%s: %s", path, warning)
        return seq

    def _root_pivot(self, seq: Sequence, smplx_dir: str | Path | None) -> np.ndarray:
        """(3,) the rest root joint the body rotates about: SMPL-X's pelvis of the sequence's betas (from the
        model file: ``smplx_dir``, else the adapter's ``smplx_dir``, else ``GRIP_SMPLX_DIR``); Anny's origin."""
        if seq.body_model != "smplx":
            return np.zeros(3)
        model_dir = smplx_dir if smplx_dir is not None else getattr(self, "smplx_dir", None)
        return SmplxModelInfo.load(model_dir, seq.gender).pelvis(np.asarray(seq.shape, dtype=np.float64))


# -- ids ---------------------------------------------------------------------------------------------------------------
def is_safe_id(raw: object) -> bool:
    """True for ``/``-separated names of letters, digits and ``_.+-`` (each starting with a letter or digit)."""
    return isinstance(raw, str) and len(raw) <= MAX_ID_LENGTH and _SAFE_ID.fullmatch(raw) is not None


def check_sequence_id(raw: object, source: str | Path = "<id>") -> str:
    """``raw`` if it is a safe sequence id, else ``AdapterError``.

    Rejected: empty, absolute, ``.`` / ``..`` parts, backslashes, spaces and other
    characters outside ``[A-Za-z0-9_.+-]``, more than ``MAX_ID_LENGTH`` characters.
    """
    if not is_safe_id(raw):
        raise AdapterError(
            source,
            "sequence_id",
            f"{raw!r} is not a safe id ('/'-separated parts of letters, digits and '_.+-', "
            f"each starting with a letter or digit, at most {MAX_ID_LENGTH} characters)",
        )
    return str(raw)


def sequence_path(folder: str | Path, sequence_id: str, suffix: str = ".h5") -> Path:
    """``folder / <id><suffix>``, checked to stay inside ``folder``."""
    check_sequence_id(sequence_id, folder)
    folder, parts = Path(folder), PurePosixPath(sequence_id).parts
    path = folder.joinpath(*parts[:-1], parts[-1] + suffix)
    if not path.resolve().is_relative_to(folder.resolve()):
        raise AdapterError(folder, "sequence_id", f"{sequence_id!r} leads outside {folder}")
    return path


def safe_relative_path(raw: object, source: Path, field: str) -> PurePosixPath:
    """A relative path from a data file (no absolute path, no ``..``), else ``AdapterError``."""
    if not isinstance(raw, str) or not raw or "\x00" in raw:
        raise AdapterError(source, field, f"must be a relative path, got {raw!r}")
    rel = PurePosixPath(raw.replace("\\", "/"))
    if rel.is_absolute() or ".." in rel.parts or re.match(r"^[A-Za-z]:", raw):
        raise AdapterError(source, field, f"{raw!r} must be a relative path inside the dataset folder")
    return rel


# -- field checks ------------------------------------------------------------------------------------------------------
def require(mapping: object, key: str, source: Path, field: str) -> Any:
    """``mapping[key]``; ``AdapterError`` when ``mapping`` is not a dict or lacks ``key``."""
    if not isinstance(mapping, Mapping):
        parent = field.rsplit(".", 1)[0] if "." in field else "<file>"
        raise AdapterError(source, parent, f"must be a dictionary, got {type(mapping).__name__}")
    if key not in mapping:
        raise AdapterError(source, field, "is missing")
    return mapping[key]


def float_array(value: object, source: Path, field: str, trailing: tuple[int | None, ...]) -> np.ndarray:
    """(T, *trailing) finite float64 array from ``value``; ``None`` entries of ``trailing`` are free.

    Accepts real numeric arrays (not bool, not complex, not objects or strings).
    ``AdapterError`` on wrong type, shape, zero frames, NaN or Inf, or values beyond
    ``MAX_ABS_VALUE``.
    """
    array = numeric_array(value, source, field)
    want = ("T", *("*" if t is None else t for t in trailing))
    if array.ndim != 1 + len(trailing) or any(
        t is not None and s != t for s, t in zip(array.shape[1:], trailing, strict=True)
    ):
        raise AdapterError(source, field, f"has shape {array.shape}, expected {want}")
    if array.shape[0] < 1:
        raise AdapterError(source, field, "has zero frames; a sequence needs at least 1")
    check_finite(array, source, field)
    if array.size and np.abs(array).max() > MAX_ABS_VALUE:
        bad = np.unravel_index(int(np.abs(array).argmax()), array.shape)
        raise AdapterError(source, field, f"has a value beyond +-{MAX_ABS_VALUE:g} at index {list(map(int, bad))}")
    return array


def list_array(value: list | tuple, source: Path, field: str) -> np.ndarray:
    """``np.asarray`` of a list read from a file; ``AdapterError`` when it is ragged or holds odd items."""
    try:
        return np.asarray(value)
    except (ValueError, TypeError, OverflowError) as exc:
        raise AdapterError(source, field, f"is not a regular array ({exc})") from exc


def numeric_array(value: object, source: Path, field: str) -> np.ndarray:
    """float64 copy of a real numeric array-like; ``AdapterError`` for anything else."""
    if isinstance(value, np.ndarray):
        array = value
    elif isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
        array = np.asarray(value)
    elif isinstance(value, (list, tuple)):
        array = list_array(value, source, field)
    else:
        raise AdapterError(source, field, f"must be a numeric array, got {type(value).__name__}")
    if array.dtype.kind not in "iuf":
        raise AdapterError(source, field, f"has dtype {array.dtype}, expected a real number type")
    return array.astype(np.float64)


def check_finite(array: np.ndarray, source: Path, field: str) -> None:
    """``AdapterError`` naming the first NaN / Inf entry."""
    if not np.isfinite(array).all():
        bad = np.argwhere(~np.isfinite(array))[0].tolist()
        raise AdapterError(source, field, f"has non-finite values (first at index {bad})")


def positive_number(value: object, source: Path, field: str) -> float:
    """A finite number > 0 (plain or a 1-element array)."""
    array = numeric_array(value, source, field)
    if array.size != 1 or not np.isfinite(array).all():
        raise AdapterError(source, field, f"must be one finite number, got {array.reshape(-1)[:4].tolist()}")
    number = float(array.reshape(-1)[0])
    if number <= 0:
        raise AdapterError(source, field, f"must be positive, got {number}")
    return number


def text_value(value: object, source: Path, field: str) -> str:
    """A non-empty string (plain, bytes, or a 0-d string array)."""
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "US":
        value = value[()]
    if isinstance(value, (bytes, np.bytes_)):
        try:
            value = bytes(value).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise AdapterError(source, field, "is not UTF-8 text") from exc
    if not isinstance(value, str) or not value.strip():
        raise AdapterError(source, field, f"must be a non-empty string, got {type(value).__name__}")
    return str(value).strip()


def same_frames(arrays: Mapping[str, np.ndarray], source: Path) -> int:
    """The common frame count of per-frame arrays; ``AdapterError`` naming the first that differs."""
    items = list(arrays.items())
    first, n_frames = items[0][0], items[0][1].shape[0]
    for field, array in items[1:]:
        if array.shape[0] != n_frames:
            raise AdapterError(source, field, f"has {array.shape[0]} frames, {first} has {n_frames}")
    return n_frames


def existing_mesh(path: Path, source: Path, field: str) -> tuple[str, str]:
    """(absolute path, sha256 digest) of an object mesh file; ``AdapterError`` when it is absent."""
    try:
        present = path.is_file()
    except (OSError, ValueError):  # e.g. an embedded NUL byte or an over-long name
        present = False
    if not present:
        raise AdapterError(source, field, f"object mesh {str(path)!r} does not exist")
    return str(path.resolve()), sha256_file(path, chars=16)


def check_inside(mesh: Path, roots: Iterable[str | Path], source: Path, field: str) -> None:
    """``AdapterError`` unless ``mesh`` (symlinks followed) lies inside one of ``roots``: a data file may not make
    grip read a file elsewhere on the machine (``/etc/passwd``, ``../other``)."""
    roots = [Path(root).resolve() for root in roots]
    resolved = mesh.resolve()
    if not any(resolved.is_relative_to(root) for root in roots):
        raise AdapterError(
            source,
            field,
            f"object mesh {str(mesh)!r} is outside the dataset's folders {[str(r) for r in roots]}; a mesh kept "
            "elsewhere needs its folder given as source.mesh_root (grip ingest --mesh-root)",
        )


def pickle_error(exc: PickleDataError) -> AdapterError:
    """The adapter-level error for unreadable pickled / npz data."""
    return AdapterError(exc.source, exc.member, exc.problem)


def check_rotations(rotmat: np.ndarray, source: Path, field: str, tolerance: float = 1e-3) -> None:
    """(T, 3, 3): ``AdapterError`` for the first frame that is not a rotation matrix."""
    err = np.abs(rotmat @ np.swapaxes(rotmat, -1, -2) - np.eye(3)).max(axis=(-1, -2))
    det = np.linalg.det(rotmat)
    bad = np.flatnonzero((err > tolerance) | (np.abs(det - 1.0) > tolerance))
    if bad.size:
        frame = int(bad[0])
        raise AdapterError(
            source,
            field,
            f"frame {frame} is not a rotation matrix (max |R R^T - I| = {err[frame]:.3g}, det = {det[frame]:.6g})",
        )


# -- SMPL-X ------------------------------------------------------------------------------------------------------------
@dataclass
class SmplxModelInfo:
    """What ingestion needs from a SMPL-X model file.

    Attributes:
        path: the ``SMPLX_<GENDER>.npz`` read.
        hands_components: side -> (45, 45) PCA basis, rows are components.
        hands_mean: side -> (45,) mean hand pose (axis-angle, SMPL-X joint order).
        pelvis_template: (3,) rest position of joint 0 at zero betas.
        pelvis_dirs: (3, B) change of joint 0 per beta.
    """

    path: Path
    hands_components: dict[str, np.ndarray]
    hands_mean: dict[str, np.ndarray]
    pelvis_template: np.ndarray
    pelvis_dirs: np.ndarray

    @classmethod
    def load(cls, model_dir: str | Path | None, gender: str) -> SmplxModelInfo:
        """Read ``SMPLX_<GENDER>.npz`` from ``model_dir``; ``SmplxModelError`` when absent or unusable."""
        path = resolve_model_file(model_dir, gender)
        arrays = read_model_arrays(path)
        regressor = arrays["J_regressor"][0].astype(np.float64)  # (V,)
        shapedirs = arrays["shapedirs"].astype(np.float64)  # (V, 3, B)
        return cls(
            path=path,
            hands_components={"left": arrays["hands_componentsl"], "right": arrays["hands_componentsr"]},
            hands_mean={"left": arrays["hands_meanl"], "right": arrays["hands_meanr"]},
            pelvis_template=regressor @ arrays["v_template"].astype(np.float64),
            pelvis_dirs=np.einsum("v,vcb->cb", regressor, shapedirs),
        )

    def pelvis(self, betas: np.ndarray) -> np.ndarray:
        """(S,) betas -> (3,) rest position of joint 0 (the root rotates about it)."""
        count = min(len(betas), self.pelvis_dirs.shape[1])
        return self.pelvis_template + self.pelvis_dirs[:, :count] @ np.asarray(betas, dtype=np.float64)[:count]


def hand_pca_to_pose(pca: np.ndarray, components: np.ndarray, mean: np.ndarray, flat_hand_mean: bool) -> np.ndarray:
    """(T, k) PCA coefficients -> (T, 45) absolute hand pose (identity = flat hand).

    ``pose = pca @ components[:k]``, plus ``mean`` unless the coefficients were fitted
    with ``flat_hand_mean=True`` (SMPL-X / MANO default: False, relative to the mean).
    """
    pose = pca @ np.asarray(components, dtype=np.float64)[: pca.shape[1]]
    return pose if flat_hand_mean else pose + np.asarray(mean, dtype=np.float64)


def canonical_hands(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """(T, 45) + (T, 45) hand poses in SMPL-X order -> (T, 2, 15, 3) canonical finger order, (left, right)."""
    out = []
    for side, pose in (("left", left), ("right", right)):
        order = canonical_finger_joints(side) - HAND_START[side]
        out.append(pose.reshape(-1, 15, 3)[:, order])
    return np.stack(out, axis=1)


def input_hand_poses(
    mode: str, left: np.ndarray, right: np.ndarray, info: SmplxModelInfo
) -> tuple[np.ndarray, np.ndarray]:
    """The INPUT hands for ``pose``: ``flat`` (identity), ``mean`` (the model's mean hand) or ``keep``."""
    if mode == "keep":
        return left, right
    if mode == "mean":
        mean = {s: np.asarray(info.hands_mean[s], dtype=np.float64) for s in ("left", "right")}
        return np.broadcast_to(mean["left"], left.shape).copy(), np.broadcast_to(mean["right"], right.shape).copy()
    if mode == "flat":
        return np.zeros_like(left), np.zeros_like(right)
    raise ValueError(f"input_hands must be one of {INPUT_HANDS}, got {mode!r}")


def assemble_smplx_pose(
    body_pose: np.ndarray,
    jaw: np.ndarray,
    leye: np.ndarray,
    reye: np.ndarray,
    left_hand: np.ndarray,
    right_hand: np.ndarray,
) -> np.ndarray:
    """(T, 63), (T, 3) x 3, (T, 45) x 2 -> (T, 54, 3): SMPL-X joints 1..54."""
    flat = np.concatenate([body_pose, jaw, leye, reye, left_hand, right_hand], axis=1)
    return flat.reshape(-1, N_SMPLX_JOINTS - 1, 3)


def rotate_smplx_world(
    rotation: np.ndarray, root_orient: np.ndarray, root_transl: np.ndarray, pelvis: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Re-express a SMPL-X body in a world rotated by ``rotation`` (3, 3).

    SMPL-X rotates the body about its rest pelvis ``j0`` (3,): ``v = R (v0 - j0) + j0 + t``.
    In the rotated world ``Q v = (Q R)(v0 - j0) + j0 + t'`` with ``t' = Q (j0 + t) - j0``.
    root_orient (T, 3) axis-angle and root_transl (T, 3) -> the new pair.
    """
    if np.array_equal(rotation, np.eye(3)):
        return np.array(root_orient, dtype=np.float64), np.array(root_transl, dtype=np.float64)
    matrices = roma.rotvec_to_rotmat(torch.as_tensor(root_orient, dtype=torch.float64))
    new_orient = roma.rotmat_to_rotvec(torch.as_tensor(rotation, dtype=torch.float64) @ matrices).numpy()
    new_transl = (pelvis + root_transl) @ rotation.T - pelvis
    return new_orient, new_transl
