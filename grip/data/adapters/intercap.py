"""InterCap (Huang et al., GCPR 2022): markerless SMPL-X + object tracking, 10 subjects x 10 objects.

Layout (the dataset download, ``<root>/``)::

    <root>/Res/<subject>/<object 01-10>/Seg_<k>/res_1.pkl   body, one SMPL-X fit per frame
    <root>/Res/<subject>/<object 01-10>/Seg_<k>/res_2.pkl   object pose
    <root>/objs/<object 01-10>.ply                         object meshes

* ``res_1.pkl``: a list of per-frame dicts of arrays of shape (1, n): ``transl``,
  ``global_orient``, ``body_pose`` (63), ``left_hand_pose`` / ``right_hand_pose``
  (12 PCA components), ``betas``, ``jaw_pose``, ``leye_pose``, ``reye_pose``,
  ``expression``. A dict of (T, n) arrays is accepted too.
* ``res_2.pkl``: ``ob_pose`` (T, 3) axis-angle and ``ob_trans`` (T, 3), as a dict or
  a list of per-frame dicts; when it is absent, per-frame ``ob_pose`` / ``ob_trans``
  in ``res_1.pkl`` are used (the ``res_tuned.pkl`` layout).
* Objects: 01 suitcase1, 02 skateboard, 03 ball, 04 umbrella, 05 tennis racket,
  06 suitcase2, 07 chair1, 08 bottle, 09 cup, 10 chair2. 30 fps.

Both pickles are read with ``grip.data.safe_pickle`` (numpy arrays and plain
containers only; a pickle of torch tensors or other classes is refused).

Conversion: SMPL-X with the subject's gender; betas = the mean of the per-frame
betas; hands ``pca @ hands_components[:12]`` plus ``hands_mean`` unless
``flat_hand_mean`` into ``hands_gt`` (canonical order), the INPUT hands flat by
default (``input_hands``). The object is posed as ``v R^T + t`` with row vectors,
``R = rotvec_to_matrix(ob_pose)``, which is ``R v + t`` for column vectors: the
canonical rotation is ``R`` itself. The world is rotated so that ``up_axis``
becomes +z (root orientation, root translation about the rest pelvis, object).

Confirmed from public code only (the InterCap repository, and third-party loaders:
StackFLOW's ``intercap_metadata.py`` and a HOI preprocessing script), NOT against
real files: the ``Res`` layout and key names, (1, n) per-frame arrays, 12 hand PCA
components fitted with ``smplx`` defaults (``flat_hand_mean=False``), the object
names and ``objs/<NN>.ply`` meshes, ``v R^T + t``. Could not be confirmed: the file
names ``res_1.pkl`` / ``res_2.pkl`` and their split of body / object; whether the
meshes must be centred first (StackFLOW subtracts the vertex mean, this adapter
uses them as stored); the world frame (``up_axis="-y"`` follows the third-party
script, which treats -y as up, i.e. a camera-like frame); the subjects' genders
(sources disagree on subject 09, which therefore defaults to neutral with a
warning; give ``genders`` to override); the frame rate (30 fps assumed).
"""

from __future__ import annotations

import logging
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import roma
import torch

from grip.data.adapters.base import (
    INPUT_HANDS,
    SMPLX_GENDERS,
    Adapter,
    AdapterError,
    SequenceEntry,
    SmplxModelInfo,
    assemble_smplx_pose,
    canonical_hands,
    existing_mesh,
    float_array,
    hand_pca_to_pose,
    input_hand_poses,
    is_safe_id,
    numeric_array,
    pickle_error,
    rotate_smplx_world,
    same_frames,
)
from grip.data.adapters.units import up_axis_rotation
from grip.data.safe_pickle import PickleDataError, safe_load
from grip.data.sequence import Sequence

log = logging.getLogger(__name__)

OBJECTS = {
    "01": "suitcase1",
    "02": "skateboard",
    "03": "ball",
    "04": "umbrella",
    "05": "tennis_racket",
    "06": "suitcase2",
    "07": "chair1",
    "08": "bottle",
    "09": "cup",
    "10": "chair2",
}
# Subject genders as two third-party loaders agree on them (they disagree on "09").
GENDERS = {"01": "male", "02": "male", "03": "female", "04": "male", "05": "male"}
GENDERS |= {"06": "female", "07": "female", "08": "female", "10": "male"}
INTERCAP_FPS = 30.0
BODY_FILE, OBJECT_FILE = "res_1.pkl", "res_2.pkl"
_REQUIRED = {"transl": 3, "global_orient": 3, "body_pose": 63, "left_hand_pose": None, "right_hand_pose": None}
_OPTIONAL = {"jaw_pose": 3, "leye_pose": 3, "reye_pose": 3}
_SEGMENT = re.compile(r"Seg_\d+")


@dataclass
class InterCapAdapter(Adapter):
    """InterCap ``Res`` segments -> canonical SMPL-X sequences.

    Attributes:
        smplx_dir: folder with ``SMPLX_<GENDER>.npz`` (config ``body_model.smplx_dir``).
        flat_hand_mean: True if the PCA coefficients are relative to the flat hand.
        input_hands: ``flat``, ``mean`` or ``keep`` for the fingers in ``pose``.
        mesh_dir: folder with ``<NN>.ply``; None: ``<root>/objs`` next to ``Res``.
        up_axis: the source's up axis (``-y``, ``y`` or ``z``), rotated to +z.
        fps: the source frame rate.
        genders: subject -> gender, overriding ``GENDERS``.
    """

    smplx_dir: str | Path | None = None
    flat_hand_mean: bool = False
    input_hands: str = "flat"
    mesh_dir: str | Path | None = None
    up_axis: str = "-y"
    fps: float = INTERCAP_FPS
    genders: dict[str, str] = field(default_factory=dict)
    _models: dict[str, SmplxModelInfo] = field(default_factory=dict, init=False, repr=False)

    name: ClassVar[str] = "intercap"

    def __post_init__(self) -> None:
        if self.input_hands not in INPUT_HANDS:
            raise ValueError(f"input_hands must be one of {INPUT_HANDS}, got {self.input_hands!r}")
        self._world = up_axis_rotation(self.up_axis)

    # -- listing ------------------------------------------------------------------------------------------------------
    def list_sequences(self, root: str | Path) -> list[SequenceEntry]:
        """``<root>/Res/<subject>/<object>/Seg_<k>/res_1.pkl``, ids ``01/01/Seg_0``; nothing is opened."""
        root = Path(root)
        base = root / "Res" if (root / "Res").is_dir() else root
        entries = []
        for body_file in sorted(base.glob(f"*/*/Seg_*/{BODY_FILE}")):
            segment = body_file.parent
            sequence_id = self.sequence_id_for(segment)
            if not is_safe_id(sequence_id) or not _SEGMENT.fullmatch(segment.name):
                log.warning("InterCap: skipping %s: its name is not a safe sequence id", segment)
                continue
            subject, number = segment.parent.parent.name, segment.parent.name
            entries.append(SequenceEntry(sequence_id, segment, object_name(number), subject))
        return sorted(entries, key=lambda e: e.id)

    def sequence_id_for(self, path: Path) -> str:
        segment = path.parent if path.is_file() else path
        return f"{segment.parent.parent.name}/{segment.parent.name}/{segment.name}"

    # -- reading ------------------------------------------------------------------------------------------------------
    def _read(self, path: Path, sequence_id: str) -> Sequence:
        """``path``: a ``Seg_<k>`` folder or its ``res_1.pkl``."""
        segment = path.parent if path.is_file() else path
        body_file = segment / BODY_FILE
        frames = _load_pickle(body_file)
        body = _per_frame_arrays(frames, body_file, {**_REQUIRED, **_OPTIONAL, "betas": None})
        for key in _REQUIRED:
            if key not in body:
                raise AdapterError(body_file, key, "is missing")
        n_frames = same_frames(body, body_file)
        for key in _OPTIONAL:
            body.setdefault(key, np.zeros((n_frames, 3)))
        ob_pose, ob_trans = self._object_pose(segment, frames, n_frames)
        n_comps = body["left_hand_pose"].shape[1]
        if not 1 <= n_comps <= 45 or body["right_hand_pose"].shape[1] != n_comps:
            raise AdapterError(body_file, "right_hand_pose", "the hands need the same number (1..45) of PCA components")

        subject, number = segment.parent.parent.name, segment.parent.name
        gender = self._gender(subject, body_file)
        betas = _betas(body, body_file)
        info = self._model(gender)
        hands = {
            side: hand_pca_to_pose(
                body[f"{side}_hand_pose"], info.hands_components[side], info.hands_mean[side], self.flat_hand_mean
            )
            for side in ("left", "right")
        }
        left_in, right_in = input_hand_poses(self.input_hands, hands["left"], hands["right"], info)
        pose = assemble_smplx_pose(
            body["body_pose"], body["jaw_pose"], body["leye_pose"], body["reye_pose"], left_in, right_in
        )
        root_orient, root_transl = rotate_smplx_world(
            self._world, body["global_orient"], body["transl"], info.pelvis(betas)
        )
        rotation = self._world @ roma.rotvec_to_rotmat(torch.as_tensor(ob_pose)).numpy()  # v R^T + t == R v + t
        mesh, digest = self._mesh(segment, number, body_file)
        return Sequence(
            sequence_id=sequence_id,
            body_model="smplx",
            gender=gender,
            shape=betas,
            root_orient=root_orient,
            root_transl=root_transl,
            pose=pose,
            fps=float(self.fps),
            object_id=object_name(number),
            object_mesh=mesh,
            object_mesh_sha256=digest,
            object_rotation=rotation,
            object_transl=ob_trans @ self._world.T,
            hands_gt=canonical_hands(hands["left"], hands["right"]),
            provenance={
                "source_fps": f"{self.fps:g}",
                "flat_hand_mean": str(self.flat_hand_mean),
                "input_hands": self.input_hands,
                "up_axis": self.up_axis,
                "smplx_model": str(info.path),
            },
        )

    def _object_pose(self, segment: Path, frames: Any, n_frames: int) -> tuple[np.ndarray, np.ndarray]:
        """(T, 3) ``ob_pose`` and ``ob_trans`` from ``res_2.pkl``, else from the body file's frames."""
        object_file = segment / OBJECT_FILE
        source = _load_pickle(object_file) if object_file.is_file() else frames
        where = object_file if object_file.is_file() else segment / BODY_FILE
        arrays = _per_frame_arrays(source, where, {"ob_pose": 3, "ob_trans": 3})
        for key in ("ob_pose", "ob_trans"):
            if key not in arrays:
                raise AdapterError(object_file, key, "is missing (no res_2.pkl, and no per-frame object pose)")
            if arrays[key].shape[0] != n_frames:
                raise AdapterError(where, key, f"has {arrays[key].shape[0]} frames, the body has {n_frames}")
        return arrays["ob_pose"], arrays["ob_trans"]

    def _gender(self, subject: str, source: Path) -> str:
        gender = self.genders.get(subject) or GENDERS.get(subject)
        if gender is None:
            log.warning("%s: gender of InterCap subject %r unknown; using the neutral model", source, subject)
            gender = "neutral"
        if gender not in SMPLX_GENDERS:
            raise AdapterError(source, "gender", f"{gender!r} is not one of {SMPLX_GENDERS}")
        return gender

    def _model(self, gender: str) -> SmplxModelInfo:
        if gender not in self._models:
            self._models[gender] = SmplxModelInfo.load(self.smplx_dir, gender)
        return self._models[gender]

    def _mesh(self, segment: Path, number: str, source: Path) -> tuple[str, str]:
        if self.mesh_dir is not None:
            folder = Path(self.mesh_dir)
        else:  # <root>/Res/<subject>/<object>/Seg_<k> -> <root>/objs
            parents = segment.resolve().parents
            folder = (parents[3] if len(parents) > 3 else segment) / "objs"
        return existing_mesh(folder / f"{_object_number(number)}.ply", source, "object_mesh")


def object_name(number: str) -> str:
    """InterCap object folder (``01`` .. ``10``) -> object id (``suitcase1`` ...)."""
    return OBJECTS.get(_object_number(number), f"object{number}")


def _object_number(number: str) -> str:
    return number.zfill(2) if number.isdigit() else number


def _load_pickle(path: Path) -> Any:
    """Restricted unpickling of one file; ``AdapterError`` when it is absent or unreadable."""
    if not path.is_file():
        raise AdapterError(path, "<file>", "does not exist")
    try:
        with open(path, "rb") as fh:
            return safe_load(fh, path)
    except PickleDataError as exc:
        raise pickle_error(exc) from exc
    except OSError as exc:
        raise AdapterError(path, "<file>", f"cannot be read ({exc})") from exc


def _per_frame_arrays(data: Any, source: Path, widths: dict[str, int | None]) -> dict[str, np.ndarray]:
    """``{key: (T, width)}`` for the keys present, from a list of per-frame dicts or a dict of arrays."""
    if isinstance(data, Mapping):
        columns = {key: data[key] for key in widths if key in data}
        out = {key: _frames_array(value, source, key, widths[key]) for key, value in columns.items()}
    elif isinstance(data, (list, tuple)):
        if not data:
            raise AdapterError(source, "<frames>", "has zero frames; a sequence needs at least 1")
        out = {}
        for key, width in widths.items():
            present = [isinstance(frame, Mapping) and key in frame for frame in data]
            if not any(present):
                continue
            if not all(present):
                raise AdapterError(source, key, f"is missing in frame {present.index(False)}")
            rows = [numeric_array(frame[key], source, f"{key}[{i}]").reshape(1, -1) for i, frame in enumerate(data)]
            if len({row.shape[1] for row in rows}) != 1:
                raise AdapterError(source, key, "has a different size in different frames")
            out[key] = _frames_array(np.concatenate(rows), source, key, width)
    else:
        raise AdapterError(source, "<file>", f"must hold a list of frames or a dict, got {type(data).__name__}")
    return out


def _frames_array(value: Any, source: Path, key: str, width: int | None) -> np.ndarray:
    """(T, width) from (T, width), (T, 1, width) or (T, width / 3, 3)."""
    array = numeric_array(value, source, key)
    if array.ndim >= 2 and array.shape[0] >= 1 and width is not None and array[0].size == width:
        array = array.reshape(array.shape[0], width)
    elif array.ndim == 3 and array.shape[1] == 1:
        array = array[:, 0]
    return float_array(array, source, key, (width,))


def _betas(body: dict[str, np.ndarray], source: Path) -> np.ndarray:
    """(B,) mean of the per-frame betas, or zeros with a warning when absent."""
    if "betas" not in body:
        log.warning("%s: no betas; using zeros", source)
        return np.zeros(10)
    betas = body["betas"]
    if betas.shape[0] != body["transl"].shape[0]:
        raise AdapterError(source, "betas", f"has {betas.shape[0]} frames, the body has {body['transl'].shape[0]}")
    spread = float(np.abs(betas - betas[0]).max())
    if spread == 0:
        return betas[0]
    log.info("%s: per-frame betas vary by up to %.3g; using their mean", source, spread)
    return betas.mean(0)
