"""Joint maps: a skeleton's joint names -> the body model's joints, with the fit's weights (``load_joint_map``).

A map is a YAML file: ``targets`` (the user's joint name -> ``[Anny joint, weight]``), ``trunk`` (the targets
aligned rigidly to start the root), optionally ``offsets`` (targets the data's skeleton places at a constant
offset from Anny's joint: matched up to an offset fitted with the phenotype, ``grip.data.fit``), ``order`` (the
joint names of data that come without names: SMPL's 22, SMPL-H's 52) and ``strip_prefix`` (dropped from the
data's joint names, e.g. ``mixamorig:``).
Shipped: ``smpl22``, ``smplh52`` (also the map that fits Anny to SMPL-X bodies when retargeting), ``mogaze`` and
``mixamo`` (Mixamo / Unity-humanoid names, common in BVH exports). Every map fits Anny with
``grip.data.fit.anny_free_joints``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import yaml

from grip.data.fit import JointMap, anny_free_joints

SHIPPED = ("smpl22", "smplh52", "mogaze", "mixamo")
FOLDER = Path(__file__).resolve().parent


class JointMapError(ValueError):
    """A joint map cannot be used (the message names the file and the field)."""


@dataclass(frozen=True)
class NamedJointMap:
    """A loaded map: the fit's ``JointMap``, the joint order of unnamed data (None without one), and the prefix
    dropped from the data's joint names (empty: none)."""

    name: str
    fit: JointMap
    order: tuple[str, ...] | None
    strip_prefix: str = ""

    def data_name(self, name: str) -> str:
        """A joint name of the data as the map's targets spell it."""
        return name.removeprefix(self.strip_prefix) if self.strip_prefix else name


def joint_map_path(name_or_path: str | Path) -> Path:
    """A shipped map's file (by name), else the given path."""
    if str(name_or_path) in SHIPPED:
        return FOLDER / f"{name_or_path}.yaml"
    return Path(name_or_path)


def load_joint_map(name_or_path: str | Path, anny_joints: list[str] | None = None) -> NamedJointMap:
    """Read a joint map; ``anny_joints`` (the body's joint names), when given, checks every target exists."""
    path = joint_map_path(name_or_path)
    if not path.is_file():
        raise JointMapError(f"{path}: no such joint map (shipped: {', '.join(SHIPPED)}; or give a YAML file)")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise JointMapError(f"{path}: is not YAML ({exc})") from exc
    targets = data.get("targets") if isinstance(data, dict) else None
    if not isinstance(targets, dict) or not targets:
        raise JointMapError(f"{path}: targets: expected a mapping of joint name -> [body joint, weight]")
    names, joints, weights = [], [], []
    for name, value in targets.items():
        if not (isinstance(value, list) and len(value) == 2 and isinstance(value[1], int | float) and value[1] > 0):
            raise JointMapError(f"{path}: targets.{name}: expected [body joint, weight > 0], got {value!r}")
        if anny_joints is not None and value[0] not in anny_joints:
            raise JointMapError(f"{path}: targets.{name}: {value[0]!r} is not a joint of the body model")
        names.append(str(name))
        joints.append(str(value[0]))
        weights.append(float(value[1]))
    trunk = tuple(str(t) for t in data.get("trunk") or ())
    unknown = [t for t in trunk if t not in names]
    if len(trunk) < 3 or unknown:
        raise JointMapError(f"{path}: trunk: needs at least 3 of the targets (unknown: {unknown})")
    offsets = tuple(str(t) for t in data.get("offsets") or ())
    if unknown := [t for t in offsets if t not in names]:
        raise JointMapError(f"{path}: offsets: not targets of the map: {unknown}")
    order = data.get("order")
    if order is not None and (not isinstance(order, list) or len(set(order)) != len(order)):
        raise JointMapError(f"{path}: order: expected a list of distinct joint names")
    fit = JointMap(tuple(names), tuple(joints), tuple(weights), anny_free_joints(), trunk, offsets=offsets)
    prefix = data.get("strip_prefix") or ""
    if not isinstance(prefix, str):
        raise JointMapError(f"{path}: strip_prefix: expected a string, got {prefix!r}")
    order = None if order is None else tuple(map(str, order))
    return NamedJointMap(str(data.get("name", path.stem)), fit, order, prefix)
