"""MoGaze (Kratzer et al., RA-L 2020): full-body pick-and-place motion capture with eye gaze, 120 Hz.

Layout (the dataset download, one folder)::

    <root>/p<n>_<k>_human_data.hdf5    dataset ``data`` (T, 66): joint values of a URDF skeleton
    <root>/p<n>_<k>_object_data.hdf5   group ``bodies``: one (T, 7) dataset per tracked rigid body
    <root>/scene.xml                   humoro's scene: ``<body id=.. name=..>`` (names the bodies)
    (gaze and segmentation files are not read)

Metres, z-up (+x is the subject's left and -y forward at the zero pose), 120 Hz. The
skeleton has no fingers and no parametric body, so the adapter fits one (Anny by
default, ``grip.data.fit``) to the skeleton's joint positions.

**The skeleton** (humoro's ``human.urdf``; the 66 columns as humoro's ``Trajectory``
stores them, the FK as third-party loaders compute it). ``data`` = ``baseTransX/Y/Z``
(root translation), ``baseRotX/Y/Z``, then ``<joint>RotX/Y/Z`` for the 20 joints of
``JOINTS`` in that order. Each joint's three angles are chained revolute joints about
x, then y, then z: the local rotation is ``Rx(a) Ry(b) Rz(c)`` (intrinsic XYZ Euler).
A joint sits at ``offset`` in its parent's frame; the offsets are the URDF's prismatic
joints ``<joint>Trans<axis>`` whose values humoro stores on the dataset as the
attributes ``keys_fixed`` (names) and ``values_fixed`` (metres); axes a joint has no
key for are 0. World frames: ``R_j = R_parent Rx Ry Rz``, ``p_j = p_parent + R_parent
offset_j``, the base at ``(baseTrans, baseRot)``. When ``data`` carries the attribute
``description`` (humoro: the column names), the columns are taken by name.

Assumed, not confirmed without the real files: the column order above when there is
no ``description``; that ``keys_fixed`` / ``values_fixed`` hold every bone offset;
that the zero pose is a T-pose with the palms down (thumbs forward), which places the
two hand markers of ``HAND_MARKERS`` (index and little-finger knuckles, given in the
wrist frame, from Anny's hand proportions) that give the fit the wrist's orientation.

**Objects**: ``bodies/<key>`` (T, 7) = position xyz, then the orientation as a unit
quaternion in ``x, y, z, w`` order (humoro: ``rot_x .. rot_w``); the pose is
``v_world = R(q) v + t`` (humoro hands the pair to pybullet's base pose). A quaternion
whose norm is off by more than ``QUAT_TOLERANCE`` is an error; the others are
normalised. The sequence's object is named in the entry (``p1_1/cup_red``); a name
that is not a key of ``bodies`` is looked up in ``scene.xml`` (humoro's loader reads
the body id as the key's second word, ``int(key.split()[1])``, and the scene maps
``<body id=.. name=..>``). The object meshes are not part of the download:
``mesh_dir`` must hold ``<object>.ply`` (or ``.obj`` / ``.stl`` / ``.off``).

**Body model**: ``ANNY_MAP`` (``_anny_map``) ties each skeleton joint or hand marker to
an Anny joint (weight 1 where the joints coincide anatomically, 0.5 where they only
roughly do: pelvis / spine04, head, inner shoulder / clavicle, hand markers, toes).
The fit (``grip.data.fit``) optimises Anny's phenotype and the map's joint offsets (the
base, pelvis, neck, head, inner shoulders and hips are matched up to a constant offset:
the two skeletons place them apart) once per person (``p<n>``: the first sequence read
fits them, later ones reuse them, ``fit_shape_from`` in the provenance) and per frame the
rotations of ``ANNY_MAP.free`` (spine04 / spine02 for MoGaze's pelvis / torso, neck01,
clavicles, upper arms, elbows and knees as hinges
about Anny's flexion axis x, the forearm twist bone about its own axis y, wrists,
hips, ankles) plus the root; the other Anny joints keep their rest rotation. The
torso joint has no Anny counterpart at its height (between spine02 and spine01) and
is not a target. Fingers stay at Anny's rest hand (the INPUT hands are flat). The fit
error per target (mean over frames, mm) goes to the provenance (``fit_error_mm``,
``fit_mean_error_mm``, ``fit_max_error_mm``). 120 -> 30 fps happens before the fit
(``grip.data.resample``: every 4th frame of the targets and of the object track).
"""

from __future__ import annotations

import json
import logging
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import h5py
import numpy as np
import roma
import torch

from grip.body import load_body_model
from grip.body.base import BodyModel
from grip.data.adapters.base import (
    Adapter,
    AdapterError,
    SequenceEntry,
    check_finite,
    existing_mesh,
    float_array,
    is_safe_id,
)
from grip.data.fit import FitConfig, fit_joints
from grip.data.joint_maps import load_joint_map
from grip.data.resample import TARGET_FPS, frame_positions, sample_linear, sample_rotmat
from grip.data.sequence import Sequence
from grip.data.untrusted_hdf5 import open_untrusted, read_bounded

log = logging.getLogger(__name__)

MOGAZE_FPS = 120.0
# The 20 rotating joints in the column order of ``data``, with their parents ("base" is the root).
JOINTS = (
    ("pelvis", "base"),
    ("torso", "pelvis"),
    ("neck", "torso"),
    ("head", "neck"),
    ("linnerShoulder", "torso"),
    ("lShoulder", "linnerShoulder"),
    ("lElbow", "lShoulder"),
    ("lWrist", "lElbow"),
    ("rinnerShoulder", "torso"),
    ("rShoulder", "rinnerShoulder"),
    ("rElbow", "rShoulder"),
    ("rWrist", "rElbow"),
    ("lHip", "base"),
    ("lKnee", "lHip"),
    ("lAnkle", "lKnee"),
    ("lToe", "lAnkle"),
    ("rHip", "base"),
    ("rKnee", "rHip"),
    ("rAnkle", "rKnee"),
    ("rToe", "rAnkle"),
)
SKELETON = ("base", *(name for name, _ in JOINTS))  # (21,) joint order of the FK output
PARENTS = (-1, *(SKELETON.index(parent) for _, parent in JOINTS))
COLUMNS = (
    *(f"baseTrans{a}" for a in "XYZ"),
    *(f"{joint}Rot{a}" for joint in SKELETON for a in "XYZ"),
)  # the 66 columns of ``data``
# Points fixed in a wrist frame (metres, zero pose = T-pose, palm down): knuckles of the index and little finger.
HAND_MARKERS = (
    ("lIndexMCP", "lWrist", (0.095, -0.03, 0.0)),
    ("lPinkyMCP", "lWrist", (0.085, 0.03, 0.0)),
    ("rIndexMCP", "rWrist", (-0.095, -0.03, 0.0)),
    ("rPinkyMCP", "rWrist", (-0.085, 0.03, 0.0)),
)
QUAT_TOLERANCE = 1e-3
MAX_OFFSET = 2.0  # metres: a bone offset beyond this is not a human skeleton
MAX_DATASET_BYTES = 4 << 30
# The pickable objects (third-party MoGaze loaders); the default object list of ``list_sequences``.
DYNAMIC_OBJECTS = (
    "cup_red",
    "cup_green",
    "cup_blue",
    "cup_pink",
    "plate_red",
    "plate_green",
    "plate_blue",
    "plate_pink",
    "jug",
    "bowl",
)
MESH_SUFFIXES = (".ply", ".obj", ".stl", ".off")
_RECORDING = re.compile(r"(p\d+)_\d+")


ANNY_MAP = load_joint_map("mogaze").fit  # grip/data/joint_maps/mogaze.yaml
BODY_MAPS = {"anny": ANNY_MAP}


# -- the skeleton ------------------------------------------------------------------------------------------------------
def euler_xyz_to_matrix(angles: np.ndarray) -> np.ndarray:
    """(..., 3) angles (a, b, c) -> (..., 3, 3) ``Rx(a) @ Ry(b) @ Rz(c)`` (chained revolute x, y, z)."""
    out = np.broadcast_to(np.eye(3), (*angles.shape[:-1], 3, 3)).copy()
    for axis in range(3):
        out = out @ axis_rotation(angles[..., axis], axis)
    return out


def axis_rotation(angle: np.ndarray, axis: int) -> np.ndarray:
    """(...,) angles -> (..., 3, 3) rotations about coordinate ``axis`` (0 x, 1 y, 2 z)."""
    c, s = np.cos(angle), np.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    out = np.broadcast_to(np.eye(3), (*np.shape(angle), 3, 3)).copy()
    out[..., i, i], out[..., i, j], out[..., j, i], out[..., j, j] = c, -s, s, c
    return out


def skeleton_fk(
    parents: tuple[int, ...], offsets: np.ndarray, local: np.ndarray, translation: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Forward kinematics of a joint tree (parents before children, root at 0).

    Args:
        parents: (J,) parent index per joint, -1 for the root.
        offsets: (J, 3) joint position in its parent's frame (the root's is ignored).
        local: (T, J, 3, 3) local rotations.
        translation: (T, 3) root position.
    Returns:
        (T, J, 3) world positions and (T, J, 3, 3) world rotations.
    """
    rotations = np.empty_like(local)
    positions = np.empty((*local.shape[:2], 3))
    rotations[:, 0], positions[:, 0] = local[:, 0], translation
    for j in range(1, len(parents)):
        p = parents[j]
        positions[:, j] = positions[:, p] + rotations[:, p] @ offsets[j]
        rotations[:, j] = rotations[:, p] @ local[:, j]
    return positions, rotations


def skeleton_points(positions: np.ndarray, rotations: np.ndarray) -> dict[str, np.ndarray]:
    """FK output (T, 21, 3), (T, 21, 3, 3) -> name -> (T, 3) for the skeleton joints and the hand markers."""
    points = {name: positions[:, j] for j, name in enumerate(SKELETON)}
    for name, wrist, offset in HAND_MARKERS:
        j = SKELETON.index(wrist)
        points[name] = positions[:, j] + rotations[:, j] @ np.asarray(offset)
    return points


# -- reading -----------------------------------------------------------------------------------------------------------
@dataclass
class MogazeRecording:
    """One recording's skeleton and one object's track, validated, at the source rate.

    Attributes:
        positions: (T, 21, 3) world joint positions, ``SKELETON`` order.
        rotations: (T, 21, 3, 3) world joint frames.
        offsets: (21, 3) bone offsets (row 0, the base, is zero).
        object_key: the ``bodies`` dataset read.
        object_rotation: (T, 3, 3); object_transl: (T, 3).
    """

    positions: np.ndarray
    rotations: np.ndarray
    offsets: np.ndarray
    object_key: str
    object_rotation: np.ndarray
    object_transl: np.ndarray

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])


def load_recording(human_file: Path, object_file: Path, body: str, scene_file: Path | None = None) -> MogazeRecording:
    """Read and check ``*_human_data.hdf5`` and the body ``body`` of ``*_object_data.hdf5``; ``AdapterError`` naming
    the file and the field for every problem."""
    data, attrs = _read_dataset(human_file, "data")
    data = float_array(data, human_file, "data", (len(COLUMNS),))
    data = data[:, _column_order(attrs.get("description"), human_file)]
    offsets = _bone_offsets(attrs, human_file)
    angles = data[:, 3:].reshape(-1, len(SKELETON), 3)
    positions, rotations = skeleton_fk(PARENTS, offsets, euler_xyz_to_matrix(angles), data[:, :3])
    key = _body_key(object_file, body, scene_file)
    track, _ = _read_dataset(object_file, f"bodies/{key}")
    track = float_array(track, object_file, f"bodies/{key}", (7,))
    if track.shape[0] != data.shape[0]:
        raise AdapterError(object_file, f"bodies/{key}", f"has {track.shape[0]} frames, the human data has {len(data)}")
    return MogazeRecording(
        positions, rotations, offsets, key, quaternion_rotation(track[:, 3:], object_file, key), track[:, :3]
    )


def quaternion_rotation(quat: np.ndarray, source: Path, key: str) -> np.ndarray:
    """(T, 4) unit quaternions ``x, y, z, w`` -> (T, 3, 3); ``AdapterError`` for a norm off by > QUAT_TOLERANCE."""
    norm = np.linalg.norm(quat, axis=-1)
    bad = np.flatnonzero(np.abs(norm - 1.0) > QUAT_TOLERANCE)
    if bad.size:
        frame = int(bad[0])
        raise AdapterError(source, f"bodies/{key}", f"frame {frame}: quaternion norm {norm[frame]:.6g} is not 1")
    return roma.unitquat_to_rotmat(torch.as_tensor(quat / norm[:, None])).numpy()


def _open(path: Path) -> h5py.File:
    return open_untrusted(path, AdapterError)


def _read_dataset(path: Path, name: str) -> tuple[np.ndarray, dict[str, Any]]:
    """A dataset's values and attributes; ``AdapterError`` when absent, not a dataset, oversized or unreadable."""
    if not path.is_file():
        raise AdapterError(path, "<file>", "does not exist")
    with _open(path) as f:
        try:
            node = f.get(name)
            if node is None:
                raise AdapterError(path, name, "is missing")
            return read_bounded(node, path, name, AdapterError, MAX_DATASET_BYTES), dict(node.attrs)
        except AdapterError:
            raise
        except (OSError, KeyError, TypeError, ValueError, RuntimeError) as exc:
            raise AdapterError(path, name, f"cannot be read ({type(exc).__name__}: {exc})") from exc


def _names(value: Any, source: Path, field: str) -> list[str]:
    """A list of names from an HDF5 attribute (str or bytes entries)."""
    items = value.tolist() if isinstance(value, np.ndarray) else value
    if not isinstance(items, list | tuple) or not all(isinstance(v, str | bytes) for v in items):
        raise AdapterError(source, field, f"must be a list of names, got {type(value).__name__}")
    try:
        return [v.decode("utf-8") if isinstance(v, bytes) else v for v in items]
    except UnicodeDecodeError as exc:
        raise AdapterError(source, field, "is not UTF-8 text") from exc


def _column_order(description: Any, source: Path) -> np.ndarray:
    """(66,) column index of each of ``COLUMNS``: by name when ``description`` is there, else as stored."""
    if description is None:
        return np.arange(len(COLUMNS))
    names = _names(description, source, "data.attrs.description")
    missing = [c for c in COLUMNS if c not in names]
    if len(names) != len(COLUMNS) or missing:
        raise AdapterError(
            source, "data.attrs.description", f"does not name the 66 columns of the skeleton (missing {missing[:4]})"
        )
    return np.array([names.index(c) for c in COLUMNS])


def _bone_offsets(attrs: dict[str, Any], source: Path) -> np.ndarray:
    """(21, 3) offsets from ``keys_fixed`` / ``values_fixed`` (``<joint>Trans<axis>``, metres)."""
    for key in ("keys_fixed", "values_fixed"):
        if key not in attrs:
            raise AdapterError(source, f"data.attrs.{key}", "is missing (the bone offsets)")
    keys = _names(attrs["keys_fixed"], source, "data.attrs.keys_fixed")
    values = float_array(np.asarray(attrs["values_fixed"]).reshape(-1), source, "data.attrs.values_fixed", ())
    if len(values) != len(keys):
        raise AdapterError(source, "data.attrs.values_fixed", f"has {len(values)} values for {len(keys)} keys")
    if np.abs(values).max() > MAX_OFFSET:
        raise AdapterError(source, "data.attrs.values_fixed", f"has an offset beyond {MAX_OFFSET} m")
    table = dict(zip(keys, values, strict=True))
    offsets = np.zeros((len(SKELETON), 3))
    for j, joint in enumerate(SKELETON[1:], start=1):
        present = [f"{joint}Trans{a}" in table for a in "XYZ"]
        if not any(present):
            raise AdapterError(source, "data.attrs.keys_fixed", f"has no offset for joint {joint!r} ({joint}Trans*)")
        offsets[j] = [table.get(f"{joint}Trans{a}", 0.0) for a in "XYZ"]
    return offsets


def _body_key(object_file: Path, body: str, scene_file: Path | None) -> str:
    """The ``bodies`` key of object ``body``: itself, or the key whose id ``scene.xml`` gives that name."""
    if not object_file.is_file():
        raise AdapterError(object_file, "<file>", "does not exist")
    with _open(object_file) as f:
        try:
            group = f.get("bodies")
            keys = list(group.keys()) if isinstance(group, h5py.Group) else None
        except (OSError, KeyError, TypeError, ValueError, RuntimeError) as exc:
            raise AdapterError(object_file, "bodies", f"cannot be read ({type(exc).__name__}: {exc})") from exc
    if keys is None:
        raise AdapterError(object_file, "bodies", "is missing" if group is None else "is not a group")
    if body in keys:
        return body
    ids = scene_ids(scene_file) if scene_file is not None and scene_file.is_file() else {}
    matches = [k for k in keys if body in ids and k.split()[1:2] == [ids[body]]]
    if not matches:
        raise AdapterError(object_file, f"bodies/{body}", f"is missing (bodies: {keys[:12]}, scene ids: {len(ids)})")
    return matches[0]


def scene_ids(scene_file: Path) -> dict[str, str]:
    """humoro ``scene.xml``: object name -> body id (``<body id=".." name="..">``)."""
    try:
        root = ET.parse(scene_file).getroot()
    except (ET.ParseError, OSError) as exc:
        raise AdapterError(scene_file, "<file>", f"is not a readable scene XML ({exc})") from exc
    return {b.attrib["name"]: b.attrib["id"] for b in root.iter("body") if {"id", "name"} <= set(b.attrib)}


# -- the adapter -------------------------------------------------------------------------------------------------------
@dataclass
class MogazeAdapter(Adapter):
    """MoGaze recordings -> canonical sequences of a fitted body (Anny) and one object.

    Attributes:
        mesh_dir: folder with ``<object>.ply`` (the meshes are not in the download);
            None: ``<data folder>/meshes``.
        objects: the object bodies ``list_sequences`` names per recording.
        body_model: the fitted model (``BODY_MAPS``: Anny).
        fps: the source frame rate.
        scene_file: humoro's ``scene.xml``; None: ``scene.xml`` next to the data.
        fit: fitting settings (``grip.data.fit.FitConfig``).
    """

    mesh_dir: str | Path | None = None
    objects: tuple[str, ...] = DYNAMIC_OBJECTS
    body_model: str = "anny"
    fps: float = MOGAZE_FPS
    scene_file: str | Path | None = None
    fit: FitConfig = field(default_factory=FitConfig)
    _body: BodyModel | None = field(default=None, init=False, repr=False)
    _shapes: dict[str, tuple[str, np.ndarray, np.ndarray]] = field(default_factory=dict, init=False, repr=False)

    name: ClassVar[str] = "mogaze"

    def __post_init__(self) -> None:
        if self.body_model not in BODY_MAPS:
            raise ValueError(f"MoGaze fits {sorted(BODY_MAPS)}; got body_model={self.body_model!r}")

    # -- listing ------------------------------------------------------------------------------------------------------
    def list_sequences(self, root: str | Path) -> list[SequenceEntry]:
        """``<root>/p<n>_<k>_human_data.hdf5`` x ``objects``, ids ``p1_1/cup_red``; nothing is opened."""
        entries = []
        for path in sorted(Path(root).glob("p*_*_human_data.hdf5")):
            recording = self.sequence_id_for(path)
            if not _RECORDING.fullmatch(recording):
                log.warning("MoGaze: skipping %s: not a p<n>_<k> recording name", path)
                continue
            for obj in self.objects:
                if is_safe_id(obj) and "/" not in obj:
                    entries.append(SequenceEntry(f"{recording}/{obj}", path, obj, recording.split("_")[0]))
        return sorted(entries, key=lambda e: e.id)

    def sequence_id_for(self, path: Path) -> str:
        return path.name.removesuffix("_human_data.hdf5")

    # -- reading ------------------------------------------------------------------------------------------------------
    def _read(self, path: Path, sequence_id: str, body: str | None = None) -> Sequence:
        """``read(entry)``, or ``read(human_file, body="cup_red")``: the object body to pair with the skeleton."""
        recording_id = path.name.removesuffix("_human_data.hdf5")
        body = body or (sequence_id.split("/")[-1] if "/" in sequence_id else None)
        if body is None:
            raise AdapterError(path, "sequence_id", "name the object: an id like 'p1_1/cup_red' or read(..., body=)")
        object_file = path.with_name(f"{recording_id}_object_data.hdf5")
        scene = Path(self.scene_file) if self.scene_file is not None else path.with_name("scene.xml")
        recording = load_recording(path, object_file, body, scene)
        mesh, digest = self._mesh(body, path)
        positions = frame_positions(recording.n_frames, self.fps, TARGET_FPS)
        points = skeleton_points(recording.positions, recording.rotations)
        joint_map = BODY_MAPS[self.body_model]
        targets = sample_linear(np.stack([points[n] for n in joint_map.names], axis=1), positions)
        check_finite(targets, path, "data")
        person = recording_id.split("_")[0]
        known = self._shapes.get(person)
        shape, offsets = (None, None) if known is None else known[1:]
        fit = fit_joints(self._model(), targets, joint_map, self.fit, shape, offsets)
        self._shapes.setdefault(person, (f"{recording_id}/{body}", fit.shape, fit.offsets))
        log.info("%s: body fit mean %.1f mm, max %.1f mm", path, fit.mean_error_mm, fit.max_error_mm)
        return Sequence(
            sequence_id=f"{recording_id}/{body}",
            body_model=self.body_model,
            shape=fit.shape,
            root_orient=fit.rotvec[:, 0],
            root_transl=fit.translation,
            pose=fit.rotvec[:, 1:],
            fps=TARGET_FPS,
            object_id=body,
            object_mesh=mesh,
            object_mesh_sha256=digest,
            object_rotation=sample_rotmat(recording.object_rotation, positions),
            object_transl=sample_linear(recording.object_transl, positions),
            provenance={
                "source_fps": f"{self.fps:g}",
                "object_body": recording.object_key,
                "fit_body_model": self.body_model,
                "fit_error_mm": json.dumps({k: round(v, 2) for k, v in fit.joint_error_mm.items()}),
                "fit_mean_error_mm": f"{fit.mean_error_mm:.2f}",
                "fit_max_error_mm": f"{fit.max_error_mm:.2f}",
                "fit_joint_offset_mm": json.dumps({k: round(v, 2) for k, v in fit.offset_mm.items()}),
                "fit_shape_from": self._shapes[person][0],
                "input_hands": "flat",
            },
        )

    def _model(self) -> BodyModel:
        if self._body is None:
            self._body = load_body_model(self.body_model, dtype=torch.float64)
        return self._body

    def _mesh(self, body: str, source: Path) -> tuple[str, str]:
        if not is_safe_id(body) or "/" in body:
            raise AdapterError(source, "object_mesh", f"{body!r} is not a plain object name")
        folder = Path(self.mesh_dir) if self.mesh_dir is not None else source.parent / "meshes"
        for suffix in MESH_SUFFIXES:
            if (folder / f"{body}{suffix}").is_file():
                return existing_mesh(folder / f"{body}{suffix}", source, "object_mesh")
        return existing_mesh(folder / f"{body}.ply", source, "object_mesh")  # raises, naming the file
