"""GRAB (Taheri et al., ECCV 2020): SMPL-X whole-body grasps of 51 objects, 120 fps.

Layout (``GRAB/`` as extracted by GRAB's ``unzip_grab.py``)::

    GRAB/grab/s1 .. s10/<object>_<intent>[_<n>].npz
    GRAB/tools/object_meshes/contact_meshes/<object>.ply
    GRAB/tools/subject_meshes/<gender>/<sbj>.ply, <sbj>_betas.npy

Each ``.npz`` value is a 0-d array whose item is the value (GRAB's own loader:
``np.load(allow_pickle=True)`` then ``.item()``); dictionaries are pickled object
arrays, read here by ``grip.data.safe_pickle`` (never ``allow_pickle=True``). Keys:
``gender``, ``sbj_id``, ``obj_name``, ``motion_intent``, ``framerate``, ``n_frames``,
``n_comps``, ``body``, ``lhand``, ``rhand``, ``object``, ``table``, ``contact``:

* ``body = {params: {transl (T,3), global_orient (T,3), body_pose (T,63), jaw_pose,
  leye_pose, reye_pose (T,3), left_hand_pose, right_hand_pose (T, n_comps) PCA,
  fullpose (T,165), expression (T,10)}, vtemp: <subject mesh, relative to GRAB/>}``;
* ``object = {params: {transl (T,3), global_orient (T,3)}, object_mesh: <relative to GRAB/>}``;
* ``contact = {body (T, n_body_verts), object (T, n_object_verts)}``: per-vertex
  contact part ids (0 none, 21 / 22 left / right hand, 26-40 left fingers, 41-55
  right fingers, GRAB ``tools/utils.py: contact_ids``).

Conversion:

* Body: SMPL-X, ``gender`` from the file, pose ``global_orient | body_pose | jaw |
  leye | reye | left hand | right hand``. Hands: ``pca @ hands_components[:n_comps]``
  plus ``hands_mean`` unless ``flat_hand_mean`` (GRAB builds its model with
  ``smplx.create`` defaults: ``use_pca=True, flat_hand_mean=False``), i.e. the
  absolute finger rotations that ``fullpose`` holds; a ``fullpose`` disagreeing with
  them is logged. Ground truth -> ``hands_gt`` (canonical order); the INPUT hands in
  ``pose`` are flat by default (``input_hands``: ``flat`` / ``mean`` / ``keep``).
* Shape: the subject's betas: an explicit ``betas_path``, else betas stored in the
  file (``body.params.betas`` / ``body.betas``, if a release has them), else
  ``<sbj>_betas.npy`` in ``betas_dir`` or ``GRAB/tools/subject_meshes/<gender>/``,
  else zeros with a warning. GRAB poses a personalised template mesh (``vtemp``);
  the betas approximate it.
* Object: GRAB poses vertices as row vectors ``v @ R + t`` with
  ``R = rotvec_to_matrix(global_orient)`` (``tools/objectmodel.py``); canonical is
  ``R_c @ v + t`` so ``R_c = R^T``.
* Contact: hand ``h`` is in contact in a frame when any object vertex carries one of
  its part ids. 120 -> 30 fps keeps every 4th frame (``grip.data.resample``).
* Metres and z-up already.

Verified against GRAB's public code (``tools/utils.py``, ``tools/objectmodel.py``,
``grab/grab_preprocessing.py``, ``examples/visualize_grab.py``): the key names, the
paths relative to ``GRAB/``, the object convention, the contact ids, the model
defaults. Not confirmed without the licensed files: the exact numpy types of the
scalar entries (both plain and object 0-d arrays are accepted), the shape of
``<sbj>_betas.npy`` (any (B,) or (1, B) is accepted), and that ``fullpose`` holds the
hands with the mean added.
"""

from __future__ import annotations

import logging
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
    positive_number,
    require,
    safe_relative_path,
    same_frames,
    text_value,
)
from grip.data.safe_pickle import PickleDataError, load_npy, load_npz_objects
from grip.data.sequence import Sequence

log = logging.getLogger(__name__)

# The GRIP paper's object split (the other 42 objects are training objects).
TEST_OBJECTS = ("mug", "camera", "binoculars", "apple", "toothpaste")
VAL_OBJECTS = ("fryingpan", "toothbrush", "elephant", "hand")
LEFT_PARTS = (21, *range(26, 41))
RIGHT_PARTS = (22, *range(41, 56))
DEFAULT_BETAS = 10
_FULLPOSE_TOLERANCE = 1e-3


def grab_split(object_id: str) -> str:
    """``test`` / ``val`` / ``train`` for a GRAB object name (GRIP's split)."""
    if object_id in TEST_OBJECTS:
        return "test"
    return "val" if object_id in VAL_OBJECTS else "train"


@dataclass
class GrabAdapter(Adapter):
    """GRAB ``.npz`` -> canonical SMPL-X sequences.

    Attributes:
        smplx_dir: folder with ``SMPLX_<GENDER>.npz`` (config ``body_model.smplx_dir``);
            None: ``GRIP_SMPLX_DIR``. Needed for the hand PCA basis.
        flat_hand_mean: True if the PCA coefficients are relative to the flat hand.
        input_hands: what ``pose`` gets for the fingers: ``flat``, ``mean`` or ``keep``.
        betas_dir: folder with ``<sbj>_betas.npy`` (or ``<gender>/<sbj>_betas.npy``).
        grab_root: the ``GRAB/`` folder; None: two levels above each file's subject folder.
    """

    smplx_dir: str | Path | None = None
    flat_hand_mean: bool = False
    input_hands: str = "flat"
    betas_dir: str | Path | None = None
    grab_root: str | Path | None = None
    _models: dict[str, SmplxModelInfo] = field(default_factory=dict, init=False, repr=False)

    name: ClassVar[str] = "grab"

    def __post_init__(self) -> None:
        if self.input_hands not in INPUT_HANDS:
            raise ValueError(f"input_hands must be one of {INPUT_HANDS}, got {self.input_hands!r}")

    # -- listing ------------------------------------------------------------------------------------------------------
    def list_sequences(self, root: str | Path) -> list[SequenceEntry]:
        """``<root>/grab/s*/*.npz`` (or ``<root>/s*/*.npz``), ids ``s1/mug_drink_1``; nothing is opened."""
        root = Path(root)
        base = root / "grab" if (root / "grab").is_dir() else root
        entries = []
        for path in sorted(base.glob("*/*.npz")):
            sequence_id = self.sequence_id_for(path)
            if not is_safe_id(sequence_id):
                log.warning("GRAB: skipping %s: its name is not a safe sequence id", path)
                continue
            object_id = path.stem.split("_")[0]
            entries.append(SequenceEntry(sequence_id, path, object_id, path.parent.name, grab_split(object_id)))
        return sorted(entries, key=lambda e: e.id)

    def sequence_id_for(self, path: Path) -> str:
        return f"{path.parent.name}/{path.stem}"

    # -- reading ------------------------------------------------------------------------------------------------------
    def _read(self, path: Path, sequence_id: str, betas_path: str | Path | None = None) -> Sequence:
        """``read(source, sequence_id, betas_path=...)``: ``betas_path`` names the subject's betas file."""
        try:
            raw = load_npz_objects(path)
        except PickleDataError as exc:
            raise pickle_error(exc) from exc
        fps = positive_number(require(raw, "framerate", path, "framerate"), path, "framerate")
        gender = text_value(require(raw, "gender", path, "gender"), path, "gender").lower()
        if gender not in SMPLX_GENDERS:
            raise AdapterError(path, "gender", f"{gender!r} is not one of {SMPLX_GENDERS}")
        body = _body_arrays(raw, path)
        n_frames = same_frames(body, path)
        obj_rotvec, obj_transl = _object_arrays(raw, path, n_frames)
        _check_counts(raw, path, n_frames, body["body.params.left_hand_pose"].shape[1])

        info = self._model(gender)
        hands = {
            side: hand_pca_to_pose(
                body[f"body.params.{side}_hand_pose"],
                info.hands_components[side],
                info.hands_mean[side],
                self.flat_hand_mean,
            )
            for side in ("left", "right")
        }
        _compare_fullpose(raw, path, hands, n_frames)
        left_in, right_in = input_hand_poses(self.input_hands, hands["left"], hands["right"], info)
        p = "body.params."
        pose = assemble_smplx_pose(
            body[p + "body_pose"], body[p + "jaw_pose"], body[p + "leye_pose"], body[p + "reye_pose"], left_in, right_in
        )
        mesh, digest = self._object_mesh(raw, path)
        rotation = roma.rotvec_to_rotmat(torch.as_tensor(obj_rotvec)).numpy()
        return Sequence(
            sequence_id=sequence_id,
            body_model="smplx",
            gender=gender,
            shape=self._betas(raw, path, gender, betas_path),
            root_orient=body[p + "global_orient"],
            root_transl=body[p + "transl"],
            pose=pose,
            fps=fps,
            object_id=_object_id(raw, path),
            object_mesh=mesh,
            object_mesh_sha256=digest,
            object_rotation=np.swapaxes(rotation, -1, -2),  # GRAB: v @ R + t  ->  R^T @ v + t
            object_transl=obj_transl,
            hands_gt=canonical_hands(hands["left"], hands["right"]),
            contact=_contact(raw, path, n_frames),
            provenance={
                "source_fps": f"{fps:g}",
                "flat_hand_mean": str(self.flat_hand_mean),
                "input_hands": self.input_hands,
                "smplx_model": str(info.path),
            },
        )

    def _model(self, gender: str) -> SmplxModelInfo:
        if gender not in self._models:
            self._models[gender] = SmplxModelInfo.load(self.smplx_dir, gender)
        return self._models[gender]

    def _root_of(self, path: Path) -> Path:
        return Path(self.grab_root) if self.grab_root is not None else path.resolve().parent.parent.parent

    def _object_mesh(self, raw: dict[str, Any], path: Path) -> tuple[str, str]:
        obj = require(raw, "object", path, "object")
        rel = safe_relative_path(require(obj, "object_mesh", path, "object.object_mesh"), path, "object.object_mesh")
        return existing_mesh(self._root_of(path).joinpath(*rel.parts), path, "object.object_mesh")

    def _betas(self, raw: dict[str, Any], path: Path, gender: str, explicit: str | Path | None) -> np.ndarray:
        """(B,) betas: explicit file, else in the sequence file, else the subject's side file, else zeros."""
        if explicit is not None:
            if not Path(explicit).is_file():
                raise AdapterError(explicit, "betas", "does not exist")
            return _read_betas(Path(explicit))
        in_file = _file_betas(raw, path)
        if in_file is not None:
            return in_file
        candidates = []
        subject = raw.get("sbj_id")
        subject = subject.item() if isinstance(subject, np.ndarray) and subject.ndim == 0 else subject
        if isinstance(subject, str) and is_safe_id(subject) and "/" not in subject:
            if self.betas_dir is not None:
                candidates += [Path(self.betas_dir) / f"{subject}_betas.npy"]
                candidates += [Path(self.betas_dir) / gender / f"{subject}_betas.npy"]
            candidates.append(self._root_of(path) / "tools" / "subject_meshes" / gender / f"{subject}_betas.npy")
        for candidate in candidates:
            if candidate.is_file():
                return _read_betas(candidate)
        log.warning("%s: no subject betas found (looked for %s); using zeros", path, [str(c) for c in candidates])
        return np.zeros(DEFAULT_BETAS)


def _body_arrays(raw: dict[str, Any], path: Path) -> dict[str, np.ndarray]:
    """The per-frame body parameters, keyed by their dotted field names."""
    body = require(raw, "body", path, "body")
    params = require(body, "params", path, "body.params")
    p = "body.params."
    out = {
        p + "transl": float_array(require(params, "transl", path, p + "transl"), path, p + "transl", (3,)),
        p + "global_orient": float_array(
            require(params, "global_orient", path, p + "global_orient"), path, p + "global_orient", (3,)
        ),
        p + "body_pose": float_array(require(params, "body_pose", path, p + "body_pose"), path, p + "body_pose", (63,)),
    }
    n_frames = out[p + "transl"].shape[0]
    for key in ("jaw_pose", "leye_pose", "reye_pose"):
        value = params.get(key)
        out[p + key] = np.zeros((n_frames, 3)) if value is None else float_array(value, path, p + key, (3,))
    for key in ("left_hand_pose", "right_hand_pose"):
        out[p + key] = float_array(require(params, key, path, p + key), path, p + key, (None,))
        if not 1 <= out[p + key].shape[1] <= 45:
            raise AdapterError(path, p + key, f"has {out[p + key].shape[1]} PCA components, expected 1..45")
    if out[p + "left_hand_pose"].shape[1] != out[p + "right_hand_pose"].shape[1]:
        raise AdapterError(path, p + "right_hand_pose", "has a different number of PCA components than the left hand")
    return out


def _object_arrays(raw: dict[str, Any], path: Path, n_frames: int) -> tuple[np.ndarray, np.ndarray]:
    """(T, 3) object axis-angle and translation, checked against the body's frame count."""
    params = require(require(raw, "object", path, "object"), "params", path, "object.params")
    p = "object.params."
    rotvec = float_array(require(params, "global_orient", path, p + "global_orient"), path, p + "global_orient", (3,))
    transl = float_array(require(params, "transl", path, p + "transl"), path, p + "transl", (3,))
    for name, array in ((p + "global_orient", rotvec), (p + "transl", transl)):
        if array.shape[0] != n_frames:
            raise AdapterError(path, name, f"has {array.shape[0]} frames, the body has {n_frames}")
    return rotvec, transl


def _check_counts(raw: dict[str, Any], path: Path, n_frames: int, n_comps: int) -> None:
    """``n_frames`` and ``n_comps``, where present, must match the arrays."""
    for key, actual in (("n_frames", n_frames), ("n_comps", n_comps)):
        if key in raw:
            value = numeric_array(raw[key], path, key)
            if value.size != 1 or float(value.reshape(-1)[0]) != actual:
                raise AdapterError(path, key, f"is {value.reshape(-1)[:4].tolist()}, the arrays have {actual}")


def _object_id(raw: dict[str, Any], path: Path) -> str:
    """``obj_name`` (checked to be a plain name), else the file name's first part."""
    name = text_value(raw["obj_name"], path, "obj_name") if "obj_name" in raw else path.stem.split("_")[0]
    if not is_safe_id(name) or "/" in name:
        raise AdapterError(path, "obj_name", f"{name!r} is not a plain object name")
    return name


def _compare_fullpose(raw: dict[str, Any], path: Path, hands: dict[str, np.ndarray], n_frames: int) -> None:
    """Log when ``body.params.fullpose`` disagrees with the hands reconstructed from PCA."""
    params = raw["body"]["params"]
    if "fullpose" not in params:
        return
    full = float_array(params["fullpose"], path, "body.params.fullpose", (165,))
    if full.shape[0] != n_frames:
        raise AdapterError(path, "body.params.fullpose", f"has {full.shape[0]} frames, the body has {n_frames}")
    gap = max(np.abs(full[:, 75:120] - hands["left"]).max(), np.abs(full[:, 120:165] - hands["right"]).max())
    if gap > _FULLPOSE_TOLERANCE:
        log.warning(
            "%s: body.params.fullpose hands differ from the PCA reconstruction by up to %.3g rad "
            "(check flat_hand_mean and that the SMPL-X model is the one GRAB used)",
            path,
            gap,
        )


def _contact(raw: dict[str, Any], path: Path, n_frames: int) -> np.ndarray | None:
    """(T, 2) bool per-hand contact from ``contact.object`` part ids, or None when absent."""
    contact = raw.get("contact")
    if contact is None:
        return None
    ids = require(contact, "object", path, "contact.object")
    ids = float_array(ids, path, "contact.object", (None,))
    if ids.shape[0] != n_frames:
        raise AdapterError(path, "contact.object", f"has {ids.shape[0]} frames, the body has {n_frames}")
    return np.stack([np.isin(ids, LEFT_PARTS).any(axis=1), np.isin(ids, RIGHT_PARTS).any(axis=1)], axis=1)


def _file_betas(raw: dict[str, Any], path: Path) -> np.ndarray | None:
    """(B,) betas stored in the sequence file itself (``body.params.betas`` per frame or ``body.betas``), if any."""
    body = raw["body"]
    if "betas" in body["params"]:
        betas = float_array(body["params"]["betas"], path, "body.params.betas", (None,))
        return betas[0] if np.array_equal(betas, np.broadcast_to(betas[0], betas.shape)) else betas.mean(0)
    if "betas" in body:
        betas = numeric_array(body["betas"], path, "body.betas").reshape(-1)
        if betas.size == 0 or not np.isfinite(betas).all():
            raise AdapterError(path, "body.betas", "must be a non-empty finite array")
        return betas
    return None


def _read_betas(path: Path) -> np.ndarray:
    """(B,) betas from a ``.npy`` file (shape (B,) or (1, B)), read without pickle."""
    try:
        value = load_npy(path)
    except PickleDataError as exc:
        raise AdapterError(path, "betas", f"is not a readable numeric .npy file ({exc.problem})") from exc
    if value.ndim not in (1, 2) or value.size == 0 or (value.ndim == 2 and value.shape[0] != 1):
        raise AdapterError(path, "betas", f"has shape {value.shape}, expected (B,) or (1, B)")
    betas = numeric_array(value, path, "betas").reshape(-1)
    if not np.isfinite(betas).all():
        raise AdapterError(path, "betas", "has non-finite values")
    return betas
