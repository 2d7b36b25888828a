"""Skeleton mocap (joint positions, any joint set) -> canonical Anny sequences (``skeleton`` adapter).

A file per sequence in the generic layout (docs/generic_format.md: ``.npz`` or HDF5, the same object, label
and split fields), whose body is given as joint positions instead of model parameters:

=================  ==================  ============================================================
field              shape / type        meaning
=================  ==================  ============================================================
joints             (T, K, 3) float     joint positions (the world of the object fields)
joint_names        (K,) str, optional  each joint's name; without it, the joint map's ``order``
fps                float > 0           frames per second
(object fields)                        as in the generic format: object_id, object_mesh, object_rotation
                                       or object_rotvec, object_transl; contact, phase, split optional
=================  ==================  ============================================================

Or a BVH file: ``<name>.bvh`` next to ``<name>.npz`` (or ``.h5``) holding the object fields (no ``joints``): the
joints, their names and (unless the object file gives ``fps``) the frame rate come from the BVH
(``grip.data.adapters.bvh``; BVH files are often centimetres, y up: set ``units`` / ``up_axis``).

The joint map (adapter option ``joint_map``: a shipped map ``smpl22``, ``smplh52``, ``mogaze``, ``mixamo``, or a
YAML file; ``grip.data.joint_maps``) says which of the user's joints stands for which Anny joint, with weights; the
targets a file lacks are left out of its fit (the trunk and both wrists must be there). Anny is fitted with
``grip.data.fit`` (phenotype once per sequence, pose per frame); the fit's error per joint goes into the
provenance (``fit_joint_error_mm``, ``fit_mean_error_mm``, ``fit_max_error_mm``). The input fingers are flat:
a skeleton carries no hands. ``units`` / ``up_axis`` (``grip ingest --units / --up-axis``) are applied to the
joints before the fit, so the fit runs in metres and z-up.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from grip.body import load_body_model
from grip.data.adapters.base import AdapterError, SequenceEntry, float_array, require, same_frames, text_value
from grip.data.adapters.bvh import read_bvh
from grip.data.adapters.generic import FIELDS, GenericAdapter, read_fields, scene_from_fields
from grip.data.adapters.units import to_metres_z_up, unit_factor, up_axis_rotation
from grip.data.fit import FitConfig, JointMap, fit_joints
from grip.data.joint_maps import JointMapError, NamedJointMap, load_joint_map
from grip.data.sequence import Sequence

SKELETON_FIELDS = (*FIELDS, "joints", "joint_names")
WRISTS = ("wrist.L", "wrist.R")  # the targets on Anny's wrists must be there: the hands are placed from them


@dataclass
class SkeletonAdapter(GenericAdapter):
    """Joint-position files + a joint map -> canonical Anny sequences (module docstring)."""

    name: ClassVar[str] = "skeleton"
    joint_map: str = "smplh52"
    fit_config: FitConfig | None = None

    def read(
        self,
        source: SequenceEntry | str | Path,
        sequence_id: str | None = None,
        *,
        units: str = "m",
        up_axis: str = "z",
        **options: Any,
    ) -> Sequence:
        """As ``Adapter.read``; the units and up axis are applied to the joints before the fit (then none are
        left to convert)."""
        options |= {"joint_units": units, "joint_up_axis": up_axis}
        return super().read(source, sequence_id, units="m", up_axis="z", **options)

    def _read(self, path: Path, sequence_id: str, joint_units: str = "m", joint_up_axis: str = "z") -> Sequence:
        fields = read_fields(path, SKELETON_FIELDS)
        try:
            named = load_joint_map(self.joint_map)
        except JointMapError as exc:
            raise AdapterError(path, "joint_map", str(exc)) from exc
        motion = path.with_suffix(".bvh")
        if "joints" not in fields and motion.is_file():  # the body from <name>.bvh, the object from this file
            names, joints, bvh_fps = read_bvh(motion)
            fields.setdefault("fps", bvh_fps)
        else:
            joints = float_array(require(fields, "joints", path, "joints"), path, "joints", (None, 3))
            names = _joint_names(fields, path, joints.shape[1], named)
        scene, arrays = scene_from_fields(fields, path)
        same_frames({"joints": joints, **arrays}, path)
        fit_map, targets = _present(named.fit, tuple(named.data_name(n) for n in names), joints, path)
        rotation, scale = up_axis_rotation(joint_up_axis), unit_factor(joint_units)
        targets = np.einsum("ij,tkj->tki", rotation, targets) * scale
        anny = load_body_model("anny")
        fps = float(scene["provenance"]["source_fps"])
        placeholder = Sequence(
            sequence_id=sequence_id,
            body_model="anny",
            shape=np.zeros(anny.shape_dim),
            root_orient=np.zeros((len(joints), 3)),
            root_transl=np.zeros((len(joints), 3)),
            pose=np.zeros((len(joints), anny.n_joints - 1, 3)),
            fps=fps,
            **scene,
        )
        scene_seq = to_metres_z_up(placeholder, joint_units, joint_up_axis)  # the object in metres, z-up
        fit = fit_joints(anny, targets, fit_map, self.fit_config)
        provenance = scene_seq.provenance | {
            "joint_map": named.name,
            "fit_joint_error_mm": json.dumps({k: round(v, 3) for k, v in fit.joint_error_mm.items()}),
            "fit_mean_error_mm": f"{fit.mean_error_mm:.3f}",
            "fit_max_error_mm": f"{fit.max_error_mm:.3f}",
            "fit_joint_offset_mm": json.dumps({k: round(v, 3) for k, v in fit.offset_mm.items()}),
        }
        return dataclasses.replace(
            scene_seq,
            shape=fit.shape,
            root_orient=fit.rotvec[:, 0],
            root_transl=fit.translation,
            pose=fit.rotvec[:, 1:],  # fingers at rest: flat input hands
            provenance=provenance,
        )


def _joint_names(fields: dict[str, Any], path: Path, count: int, named: NamedJointMap) -> tuple[str, ...]:
    """The file's ``joint_names`` (K,), else the joint map's ``order``; AdapterError naming the field."""
    if "joint_names" in fields:
        raw = np.asarray(fields["joint_names"])
        if raw.dtype.kind not in "US" or raw.shape != (count,):
            raise AdapterError(path, "joint_names", f"expected ({count},) strings, got {raw.dtype} {raw.shape}")
        names = tuple(text_value(v, path, "joint_names") for v in raw.tolist())
    else:
        if named.order is None or len(named.order) != count:
            have = "no order" if named.order is None else f"an order of {len(named.order)} joints"
            raise AdapterError(path, "joint_names", f"missing, and joint map {named.name!r} has {have}")
        names = named.order
    if len(set(names)) != len(names):
        raise AdapterError(path, "joint_names", "has repeated names")
    return names


def _present(joint_map: JointMap, names: tuple[str, ...], joints: np.ndarray, path: Path):
    """The map restricted to the targets ``names`` holds, and their positions (T, K', 3)."""
    kept = [k for k, name in enumerate(joint_map.names) if name in names]
    missing_trunk = [t for t in joint_map.trunk if t not in names]
    wrists = [t for t, joint in zip(joint_map.names, joint_map.joints, strict=True) if joint in WRISTS]
    missing_hands = [t for t in wrists if t not in names]
    if len(joint_map.trunk) - len(missing_trunk) < 3 or missing_hands:
        raise AdapterError(
            path, "joint_names", f"lacks joints the fit needs: {missing_hands + missing_trunk} (joint map targets)"
        )
    fit_map = dataclasses.replace(
        joint_map,
        names=tuple(joint_map.names[k] for k in kept),
        joints=tuple(joint_map.joints[k] for k in kept),
        weights=tuple(joint_map.weights[k] for k in kept),
        trunk=tuple(t for t in joint_map.trunk if t in names),
    )
    index = [names.index(joint_map.names[k]) for k in kept]
    return fit_map, joints[:, index]
