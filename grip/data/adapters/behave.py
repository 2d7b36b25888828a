"""BEHAVE (Bhatnagar et al., CVPR 2022): SMPL-H bodies and one rigid object, 30 fps, in camera 1's frame.

Layout (the 30 fps parameter release ``behave-30fps-params-v1`` and ``objects.zip``)::

    <root>/sequences/<Date>_<Sub>_<object>_<action>/smpl_fit_all.npz     body (or <root>/<sequence>/...)
    <root>/sequences/<Date>_<Sub>_<object>_<action>/object_fit_all.npz   object pose
    <root>/sequences/<...>/info.json                                     optional: gender
    <root>/objects/<object>/<object>_f1000.ply                           registration templates (``TEMPLATES``)

* ``smpl_fit_all.npz``: ``poses`` (T, 156) SMPL-H axis-angles (root 3, body 21 x 3, left
  hand 15 x 3, right hand 15 x 3), ``betas`` (T, 10) or (10,), ``trans`` (T, 3),
  optionally ``gender`` and ``frame_times`` (one per frame, ``t0003.000`` names or seconds, strictly
  increasing: a repeated or earlier time is refused).
* ``object_fit_all.npz``: ``angles`` (T, 3) axis-angle, ``trans`` (T, 3), optionally
  ``frame_times``. The object is posed as ``v_cam = (v - mean(v)) R^T + t`` (row
  vectors; ``mean(v)``: the template's vertex mean) = ``R (v - c) + t`` for columns.

Both are read without executing pickles (``grip.data.safe_pickle``).

**World frame.** BEHAVE's frame is camera 1's: x right, y down, z forward (optical
axis). The canonical world is z-up: ``v_world = Q v_cam`` with
``Q = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]`` (-90 degrees about x: camera down -> -z,
forward -> +y, right stays +x). The camera is not exactly level, so the floor is tilted
by the camera's pitch (a few degrees): not corrected here. The object becomes
``R_world = Q R``, ``t_world = Q (t - R c)`` for the template as stored.

**The body needs SMPL-H**, which grip has no backend for. By default reading stops
with ``SmplhModelError`` saying what to download (the "Extended SMPL+H model", npz, from
mano.is.tue.mpg.de; config key ``body_model.smplh_dir``). With ``smplh_as_smplx=True``
the body is read with the SMPL-X backend as an explicit APPROXIMATION: SMPL-H joints
0-21 (root and body) become SMPL-X 0-21, the hands (SMPL-H 22-51) SMPL-X 25-54 (both
models order a hand index, middle, pinky, ring, thumb; taken as absolute, i.e. SMPL-X's
``flat_hand_mean=True``), jaw and eyes identity, and the betas are DROPPED (the two
models' shape spaces differ: the body becomes SMPL-X's mean shape of the file's gender;
the SMPL-H betas' mean goes to the provenance). Joint positions differ between the
models by up to a few centimetres, and so does the pelvis the root rotates about.

Confirmed from public code only (BEHAVE's loaders and third-party processing scripts),
NOT against real files: the key names and shapes above, ``gender`` inside
``smpl_fit_all.npz``, the template table, the object convention. Assumed: hand poses
absolute (no hand mean added), 30 fps, the SMPL-H file layout ``<gender>/model.npz``.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import roma
import torch
import trimesh

from grip.data.adapters.base import (
    INPUT_HANDS,
    SMPLX_GENDERS,
    Adapter,
    AdapterError,
    SequenceEntry,
    SmplxModelInfo,
    assemble_smplx_pose,
    canonical_hands,
    check_finite,
    existing_mesh,
    float_array,
    input_hand_poses,
    is_safe_id,
    list_array,
    numeric_array,
    pickle_error,
    rotate_smplx_world,
    same_frames,
    text_value,
)
from grip.data.adapters.units import up_axis_rotation
from grip.data.safe_pickle import PickleDataError, load_npz_objects
from grip.data.sequence import Sequence

log = logging.getLogger(__name__)

BEHAVE_FPS = 30.0
BODY_FILE, OBJECT_FILE, INFO_FILE = "smpl_fit_all.npz", "object_fit_all.npz", "info.json"
CAMERA_TO_WORLD = up_axis_rotation("-y")  # camera y down, z forward -> world z up
N_SMPLH_POSE = 156
# SMPL-H pose columns -> SMPL-X: root + 21 body joints keep their indices, the hands move from 22-51 to 25-54.
SMPLH_BODY, SMPLH_LEFT, SMPLH_RIGHT = slice(3, 66), slice(66, 111), slice(111, 156)
# The simplified templates BEHAVE registered (BEHAVE's code: ``_mesh_template``), relative to ``objects/``.
TEMPLATES = {
    "backpack": "backpack/backpack_f1000.ply",
    "basketball": "basketball/basketball_f1000.ply",
    "boxlarge": "boxlarge/boxlarge_f1000.ply",
    "boxtiny": "boxtiny/boxtiny_f1000.ply",
    "boxlong": "boxlong/boxlong_f1000.ply",
    "boxsmall": "boxsmall/boxsmall_f1000.ply",
    "boxmedium": "boxmedium/boxmedium_f1000.ply",
    "chairblack": "chairblack/chairblack_f2500.ply",
    "chairwood": "chairwood/chairwood_f2500.ply",
    "monitor": "monitor/monitor_closed_f1000.ply",
    "keyboard": "keyboard/keyboard_f1000.ply",
    "plasticcontainer": "plasticcontainer/plasticcontainer_f1000.ply",
    "stool": "stool/stool_f1000.ply",
    "tablesquare": "tablesquare/tablesquare_f2000.ply",
    "toolbox": "toolbox/toolbox_f1000.ply",
    "suitcase": "suitcase/suitcase_f1000.ply",
    "tablesmall": "tablesmall/tablesmall_f1000.ply",
    "yogamat": "yogamat/yogamat_f1000.ply",
    "yogaball": "yogaball/yogaball_f1000.ply",
    "trashbin": "trashbin/trashbin_f1000.ply",
}
SMPLH_HINT = (
    "BEHAVE bodies are SMPL-H (poses T x 156). Download the 'Extended SMPL+H model' (npz files, "
    "<gender>/model.npz) from https://mano.is.tue.mpg.de, unpack it and set the config key "
    "body_model.smplh_dir (or GRIP_SMPLH_DIR)."
)


class SmplhModelError(FileNotFoundError):
    """BEHAVE's SMPL-H bodies cannot be read: no SMPL-H model folder, or no SMPL-H backend in grip."""


@dataclass
class BehaveRecord:
    """One sequence's parameters, validated, in the camera frame (T frames).

    Attributes:
        poses: (T, 156) SMPL-H axis-angles; betas: (B,) their mean over frames;
        trans: (T, 3); gender; object_rotvec, object_transl: (T, 3).
    """

    poses: np.ndarray
    betas: np.ndarray
    trans: np.ndarray
    gender: str
    object_rotvec: np.ndarray
    object_transl: np.ndarray


def object_name(sequence: str) -> str:
    """``Date01_Sub01_boxsmall_hand`` -> ``boxsmall``."""
    parts = sequence.split("_")
    return parts[2] if len(parts) > 2 else sequence


def load_record(folder: Path) -> BehaveRecord:
    """Read and check ``smpl_fit_all.npz``, ``object_fit_all.npz`` (and ``info.json``) of a sequence folder."""
    body_file, object_file = folder / BODY_FILE, folder / OBJECT_FILE
    body, obj = _load(body_file), _load(object_file)
    poses = float_array(_get(body, "poses", body_file), body_file, "poses", (N_SMPLH_POSE,))
    trans = float_array(_get(body, "trans", body_file), body_file, "trans", (3,))
    same_frames({"poses": poses, "trans": trans}, body_file)
    angles = float_array(_get(obj, "angles", object_file), object_file, "angles", (3,))
    obj_trans = float_array(_get(obj, "trans", object_file), object_file, "trans", (3,))
    same_frames({"angles": angles, "trans": obj_trans}, object_file)
    if len(angles) != len(poses):
        raise AdapterError(object_file, "angles", f"has {len(angles)} frames, {BODY_FILE} has {len(poses)}")
    _check_frame_times(body, obj, body_file, object_file, len(poses))
    return BehaveRecord(poses, _betas(body, body_file, len(poses)), trans, _gender(body, folder), angles, obj_trans)


def _load(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise AdapterError(path, "<file>", "does not exist")
    try:
        return load_npz_objects(path)
    except PickleDataError as exc:
        raise pickle_error(exc) from exc


def _get(data: dict[str, Any], key: str, source: Path) -> Any:
    if key not in data:
        raise AdapterError(source, key, "is missing")
    return data[key]


def _betas(body: dict[str, Any], source: Path, n_frames: int) -> np.ndarray:
    """(B,) mean of per-frame (T, B) betas, or a single (B,) / (1, B) vector."""
    betas = numeric_array(_get(body, "betas", source), source, "betas")
    if betas.ndim == 1:
        betas = betas[None]
    if betas.ndim != 2 or betas.shape[1] == 0 or betas.shape[0] not in (1, n_frames):
        raise AdapterError(source, "betas", f"has shape {betas.shape}, expected (T, B), (1, B) or (B,)")
    return float_array(betas, source, "betas", (None,)).mean(0)


def _gender(body: dict[str, Any], folder: Path) -> str:
    """``gender`` of the body file, else of ``info.json``, else neutral (with a warning)."""
    source, value = folder / BODY_FILE, body.get("gender")
    info = folder / INFO_FILE
    if value is None and info.is_file():
        try:
            value, source = json.loads(info.read_text(encoding="utf-8")).get("gender"), info
        except (OSError, ValueError, AttributeError) as exc:
            raise AdapterError(info, "gender", f"is not readable JSON with a gender ({exc})") from exc
    if value is None:
        log.warning("%s: no gender; using the neutral model", folder)
        return "neutral"
    gender = text_value(value, source, "gender").lower()
    if gender not in SMPLX_GENDERS:
        raise AdapterError(source, "gender", f"{gender!r} is not one of {SMPLX_GENDERS}")
    return gender


def _check_frame_times(
    body: dict[str, Any], obj: dict[str, Any], body_file: Path, object_file: Path, n_frames: int
) -> None:
    """When both files name their frames, the names must agree (the tracks are paired frame by frame); each
    file's ``frame_times`` (where present) must name its ``n_frames`` frames in strictly increasing time."""
    if "frame_times" in body and "frame_times" in obj:
        ours = _frame_times_array(body["frame_times"], body_file)
        theirs = _frame_times_array(obj["frame_times"], object_file)
        if ours.shape != theirs.shape or not np.array_equal(ours, theirs):
            raise AdapterError(object_file, "frame_times", f"differ from those of {body_file.name}")
    for data, source in ((body, body_file), (obj, object_file)):
        if "frame_times" in data:
            frame_seconds(data["frame_times"], source, n_frames)


def _frame_times_array(value: object, source: Path) -> np.ndarray:
    """``frame_times`` as read (a list from JSON or an array), as an array; ragged lists are an error."""
    return list_array(value, source, "frame_times") if isinstance(value, list | tuple) else np.asarray(value)


def frame_seconds(value: object, source: Path, n_frames: int) -> np.ndarray:
    """(T,) seconds of BEHAVE ``frame_times``: numbers, or frame folder names ``t0003.000`` (seconds after
    the ``t``); ``AdapterError`` unless there is one per frame and they strictly increase."""
    array = _frame_times_array(value, source)
    if array.ndim != 1 or len(array) != n_frames:
        raise AdapterError(source, "frame_times", f"has shape {array.shape}, expected ({n_frames},): one per frame")
    if array.dtype.kind in "USO":
        seconds = np.array([_seconds(item, source) for item in array.tolist()])
    else:
        seconds = numeric_array(array, source, "frame_times")
    check_finite(seconds, source, "frame_times")
    back = np.flatnonzero(np.diff(seconds) <= 0)
    if back.size:
        frame = int(back[0]) + 1
        relation = "repeats" if seconds[frame] == seconds[frame - 1] else "is earlier than"
        raise AdapterError(
            source,
            "frame_times",
            f"must strictly increase: frame {frame} ({array[frame]}) {relation} frame {frame - 1} ({array[frame - 1]})",
        )
    return seconds


def _seconds(item: str | bytes, source: Path) -> float:
    """``t0003.000`` (or ``3.0``) -> 3.0; ``AdapterError`` naming the entry otherwise."""
    text = item.decode("utf-8", "replace") if isinstance(item, bytes) else str(item)
    try:
        return float(text[1:] if text[:1] in ("t", "T") else text)
    except ValueError:
        raise AdapterError(source, "frame_times", f"{text!r} is not a time (expected e.g. 't0003.000')") from None


def template_mean(path: Path, source: Path) -> np.ndarray:
    """(3,) vertex mean of an object template as stored (BEHAVE's ``mean(v)``)."""
    try:
        mesh = trimesh.load(path, process=False, force="mesh")
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
    except Exception as exc:  # trimesh raises many types on a corrupt file
        raise AdapterError(path, "<file>", f"is not a readable mesh ({type(exc).__name__}: {exc})") from exc
    if vertices.ndim != 2 or len(vertices) == 0 or not np.isfinite(vertices).all():
        raise AdapterError(source, "object_mesh", f"{path} has no finite vertices")
    return vertices.mean(0)


def camera_object_to_world(rotvec: np.ndarray, transl: np.ndarray, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """BEHAVE object axis-angle (T, 3), translation (T, 3), template centre (3,) -> world rotation (T, 3, 3) ``Q R``
    and translation (T, 3) ``Q (t - R c)``."""
    rotation = roma.rotvec_to_rotmat(torch.as_tensor(rotvec)).numpy()
    return CAMERA_TO_WORLD @ rotation, (transl - rotation @ centre) @ CAMERA_TO_WORLD.T


# -- the adapter -------------------------------------------------------------------------------------------------------
@dataclass
class BehaveAdapter(Adapter):
    """BEHAVE sequence folders -> canonical sequences (SMPL-X approximation of the SMPL-H bodies, opt-in).

    Attributes:
        smplh_dir: the SMPL-H model folder (config ``body_model.smplh_dir``); None: ``GRIP_SMPLH_DIR``.
        smplh_as_smplx: opt in to reading the SMPL-H bodies with SMPL-X (the module's approximation).
        smplx_dir: the SMPL-X model folder the approximation uses (config ``body_model.smplx_dir``).
        objects_dir: the templates' folder; None: ``objects/`` next to ``sequences/`` (or to the sequence).
        input_hands: ``flat``, ``mean`` or ``keep`` for the fingers in ``pose``.
        fps: the source frame rate.
    """

    smplh_dir: str | Path | None = None
    smplh_as_smplx: bool = False
    smplx_dir: str | Path | None = None
    objects_dir: str | Path | None = None
    input_hands: str = "flat"
    fps: float = BEHAVE_FPS
    _models: dict[str, SmplxModelInfo] = field(default_factory=dict, init=False, repr=False)

    name: ClassVar[str] = "behave"

    def __post_init__(self) -> None:
        if self.input_hands not in INPUT_HANDS:
            raise ValueError(f"input_hands must be one of {INPUT_HANDS}, got {self.input_hands!r}")

    # -- listing ------------------------------------------------------------------------------------------------------
    def list_sequences(self, root: str | Path) -> list[SequenceEntry]:
        """``<root>/sequences/*/smpl_fit_all.npz`` (or ``<root>/*/...``), ids = folder names; nothing is opened."""
        root = Path(root)
        base = root / "sequences" if (root / "sequences").is_dir() else root
        entries = []
        for body_file in sorted(base.glob(f"*/{BODY_FILE}")):
            sequence_id = body_file.parent.name
            if not is_safe_id(sequence_id):
                log.warning("BEHAVE: skipping %s: its name is not a safe sequence id", body_file.parent)
                continue
            parts = sequence_id.split("_")
            subject = parts[1] if len(parts) > 1 else None
            entries.append(SequenceEntry(sequence_id, body_file.parent, object_name(sequence_id), subject))
        return entries

    def sequence_id_for(self, path: Path) -> str:
        return (path.parent if path.is_file() else path).name

    # -- reading ------------------------------------------------------------------------------------------------------
    def _read(self, path: Path, sequence_id: str) -> Sequence:
        """``path``: a sequence folder or one of its two ``.npz`` files."""
        folder = path.parent if path.is_file() else path
        record = load_record(folder)
        obj = object_name(folder.name)
        mesh, digest, centre = self._template(obj, folder)
        info = self._body_model(record.gender, folder)
        left, right = record.poses[:, SMPLH_LEFT], record.poses[:, SMPLH_RIGHT]
        left_in, right_in = input_hand_poses(self.input_hands, left, right, info)
        zeros = np.zeros((len(record.poses), 3))
        pose = assemble_smplx_pose(record.poses[:, SMPLH_BODY], zeros, zeros, zeros, left_in, right_in)
        shape = np.zeros(10)  # SMPL-H betas do not transfer to SMPL-X: its mean body
        root_orient, root_transl = rotate_smplx_world(
            CAMERA_TO_WORLD, record.poses[:, :3], record.trans, info.pelvis(shape)
        )
        rotation, transl = camera_object_to_world(record.object_rotvec, record.object_transl, centre)
        return Sequence(
            sequence_id=sequence_id,
            body_model="smplx",
            gender=record.gender,
            shape=shape,
            root_orient=root_orient,
            root_transl=root_transl,
            pose=pose,
            fps=float(self.fps),
            object_id=obj,
            object_mesh=mesh,
            object_mesh_sha256=digest,
            object_rotation=rotation,
            object_transl=transl,
            hands_gt=canonical_hands(left, right),
            provenance={
                "source_fps": f"{self.fps:g}",
                "source_body_model": "smplh",
                "body_approximation": "smplh-as-smplx: joints 0-21 and hands copied, jaw/eyes identity, betas dropped",
                "smplh_betas": json.dumps(np.round(record.betas, 6).tolist()),
                "camera_to_world": json.dumps(CAMERA_TO_WORLD.tolist()),
                "input_hands": self.input_hands,
                "smplx_model": str(info.path),
            },
        )

    def _body_model(self, gender: str, source: Path) -> SmplxModelInfo:
        """The SMPL-X model of the approximation; without the opt-in, ``SmplhModelError`` saying what to do."""
        if not self.smplh_as_smplx:
            folder = self.smplh_dir if self.smplh_dir is not None else os.environ.get("GRIP_SMPLH_DIR")
            if folder is None or not Path(folder).is_dir():
                where = "No SMPL-H model folder configured" if folder is None else f"SMPL-H folder {folder} is absent"
                raise SmplhModelError(f"{source}: {where}. {SMPLH_HINT}")
            raise SmplhModelError(
                f"{source}: grip has no SMPL-H body backend yet (found {folder}). To ingest BEHAVE now, opt in to "
                "the SMPL-X approximation (smplh_as_smplx=True, with body_model.smplx_dir): bodies keep their "
                "joint rotations, not their shape."
            )
        if gender not in self._models:
            self._models[gender] = SmplxModelInfo.load(self.smplx_dir, gender)
        return self._models[gender]

    def _template(self, obj: str, folder: Path) -> tuple[str, str, np.ndarray]:
        """(mesh path, digest, vertex mean) of the object's registration template."""
        if self.objects_dir is not None:
            base = Path(self.objects_dir)
        else:
            candidates = [folder.parent.parent / "objects", folder.parent / "objects"]
            base = next((c for c in candidates if c.is_dir()), candidates[0])
        if not is_safe_id(obj) or "/" in obj:
            raise AdapterError(folder / OBJECT_FILE, "object_mesh", f"{obj!r} is not a plain object name")
        path = base / TEMPLATES.get(obj, f"{obj}/{obj}_f1000.ply")
        mesh, digest = existing_mesh(path, folder / OBJECT_FILE, "object_mesh")
        return mesh, digest, template_mean(path, folder / OBJECT_FILE)
