"""Units and up axis of an adapter's output: the conversion (``to_metres_z_up``) and the check (``frame_warnings``).

Export undoes the conversion (``from_metres_z_up``, from the ``source_units`` / ``source_up_axis`` the
sequence's provenance records), so an upgraded dataset goes back in its own units and up axis.

Every adapter's sequences pass through both in ``Adapter.read`` (``grip ingest --units / --up-axis``, the
workflow's ``source.units`` / ``source.up_axis``), after the adapter's own conversion.

* ``to_metres_z_up(seq, units, up_axis, pivot)``: translations (body root, object) times the unit's
  factor, then the world rotated by the fixed rotation ``Q`` taking ``up_axis`` to +z
  (``up_axis_rotation``): root orientation ``Q R``, object ``Q R_o`` and ``Q t_o``, and the root
  translation about the rest root joint ``p`` the body rotates about (``pivot``: SMPL-X's rest pelvis,
  Anny's is the origin): ``t' = Q (p + t) - p``. Joint rotations below the root and the hands are
  relative to their parents and do not change. Object mesh vertices are not touched here: the mesh is
  a file, converted where it is cleaned (``grip clean-mesh --units``).
* ``frame_warnings(seq)``: what looks wrong, with the likely fix. Up axis: the body's feet-to-head axis
  (the body model's rest up, ``MODEL_UP``, turned by each frame's root orientation) should point along
  +z; along +y or -y it says ``--up-axis y`` / ``-y``. Units, from the translations against what a
  body in metres does (no body model is loaded, so SMPL-X data is checked without its model files):
  with the floor at height 0 the root (pelvis) is about 0.9 m up (``ROOT_HEIGHT``), and at some frame
  the object is within reach of it (``REACH``). A root height or a closest approach about 100x or
  1000x those says ``--units cm`` / ``mm``. Data whose floor is elsewhere (a camera's frame, the demo's
  root at the origin) gives no height cue, and then only a closest approach of ``FAR`` or more speaks.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import roma
import torch

from grip.data.sequence import Sequence

UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}  # unit -> metres per unit
UP_AXES = ("z", "y", "-y")
MODEL_UP = {"anny": (0.0, 0.0, 1.0), "smplx": (0.0, 1.0, 0.0)}  # feet -> head in the model's rest pose
ROOT_HEIGHT = 0.9  # m: a standing body's root above the floor (seated about 0.5)
REACH = 0.45  # m: a typical root-to-object distance while the object is handled
FAR = 10.0  # in the data's units: a closest approach this large cannot be metres
UNIT_DECADES = {"m": 0, "cm": 2, "mm": 3}  # log10(value in the unit / value in metres)
DECADE_TOLERANCE = 0.6  # log10 distance from a unit's decade still counted as that unit (about 4x)
UP_SHARE = 0.6  # share of frames whose body axis is within 45 degrees of a world axis to name it


def up_axis_rotation(up_axis: str) -> np.ndarray:
    """(3, 3) proper rotation taking the source's up axis (``z``, ``y``, ``-y``) to +z."""
    table = {
        "z": np.eye(3),
        "y": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),  # +90 deg about x: y -> z
        "-y": np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),  # -90 deg about x: -y -> z
    }
    if up_axis not in table:
        raise ValueError(f"up_axis must be one of {sorted(table)}, got {up_axis!r}")
    return table[up_axis]


def unit_factor(units: str) -> float:
    """Metres per unit of ``units`` (``m``, ``cm``, ``mm``); ValueError otherwise."""
    if units not in UNITS:
        raise ValueError(f"units must be one of {list(UNITS)}, got {units!r}")
    return UNITS[units]


def to_metres_z_up(seq: Sequence, units: str = "m", up_axis: str = "z", pivot: np.ndarray | None = None) -> Sequence:
    """``seq`` (translations in ``units``, world ``up_axis`` up) in metres and z-up (module docstring);
    ``seq`` itself when there is nothing to convert. ``pivot``: (3,) the rest root joint, metres (default 0)."""
    scale = unit_factor(units)
    if scale == 1.0 and up_axis == "z":
        return seq
    seq = _scaled(seq, scale)
    if up_axis != "z":
        seq = _world_turned(seq, up_axis_rotation(up_axis), pivot)
    provenance = dict(seq.provenance) | {"source_units": units, "source_up_axis": up_axis}
    return dataclasses.replace(seq, provenance=provenance)


def _scaled(seq: Sequence, scale: float) -> Sequence:
    """``seq`` with its body root and object translations times ``scale`` (float64)."""
    return dataclasses.replace(
        seq,
        root_transl=np.asarray(seq.root_transl, dtype=np.float64) * scale,
        object_transl=np.asarray(seq.object_transl, dtype=np.float64) * scale,
    )


def _world_turned(seq: Sequence, rotation: np.ndarray, pivot: np.ndarray | None) -> Sequence:
    """``seq`` with the world turned by the (3, 3) ``rotation``: root orientation ``Q R``, root translation
    about the rest root joint ``p`` (``t' = Q (p + t) - p``), object ``Q R_o`` and ``Q t_o``."""
    p = np.zeros(3) if pivot is None else np.asarray(pivot, dtype=np.float64)
    q = torch.as_tensor(rotation)
    root_orient = torch.as_tensor(np.asarray(seq.root_orient, dtype=np.float64))
    return dataclasses.replace(
        seq,
        root_orient=roma.rotmat_to_rotvec(q @ roma.rotvec_to_rotmat(root_orient)).numpy(),
        root_transl=(np.asarray(seq.root_transl, dtype=np.float64) + p) @ rotation.T - p,
        object_rotation=rotation @ np.asarray(seq.object_rotation, dtype=np.float64),
        object_transl=np.asarray(seq.object_transl, dtype=np.float64) @ rotation.T,
    )


def source_frame(seq: Sequence) -> tuple[str, str]:
    """(units, up axis) ``seq`` was converted from at reading (its ``source_units`` / ``source_up_axis``
    provenance; metres and z-up when it records none)."""
    units, up_axis = seq.provenance.get("source_units", "m"), seq.provenance.get("source_up_axis", "z")
    if units not in UNITS or up_axis not in UP_AXES:
        raise ValueError(
            f"source_units {units!r} / source_up_axis {up_axis!r}: expected one of {list(UNITS)} / {UP_AXES}"
        )
    return units, up_axis


def from_metres_z_up(seq: Sequence, pivot: np.ndarray | None = None) -> Sequence:
    """The inverse of ``to_metres_z_up``: ``seq`` back in the units and up axis its provenance says it came in
    (``source_frame``), for export in the dataset's own frame; ``seq`` itself when it came in metres, z-up.
    ``pivot``: the same rest root joint (metres) as at reading."""
    units, up_axis = source_frame(seq)
    if units == "m" and up_axis == "z":
        return seq
    if up_axis != "z":
        seq = _world_turned(seq, up_axis_rotation(up_axis).T, pivot)
    return _scaled(seq, 1.0 / unit_factor(units))


def frame_warnings(seq: Sequence) -> list[str]:
    """Likely wrong units or up axis of a sequence meant to be in metres and z-up, each with its likely fix."""
    warnings, up = [], np.array([0.0, 0.0, 1.0])
    axis = body_up_axis(seq)
    if axis is not None and axis[0] != "z":
        name, share, up = axis
        fix = {"y": "--up-axis y (source.up_axis: y)", "-y": "--up-axis -y (source.up_axis: -y)"}.get(name)
        how = f"likely fix: {fix}" if fix else "rotate the data so that z is up (--up-axis takes z, y, -y)"
        warnings.append(
            f"the world looks {name}-up, not z-up (the body's feet-to-head axis is within 45 degrees of {name} "
            f"in {share:.0%} of frames); {how}"
        )
    units = likely_units(seq, up)
    if units is not None and units[0] != "m":
        name, why = units
        warnings.append(
            f"translations look like {'centimetres' if name == 'cm' else 'millimetres'}, not metres ({why}); "
            f"likely fix: --units {name} (source.units: {name})"
        )
    return warnings


def body_up_axis(seq: Sequence) -> tuple[str, float, np.ndarray] | None:
    """(world axis ``"z"``, ``"-y"``, ..., share of frames, unit vector) the body's feet-to-head axis points
    along in at least ``UP_SHARE`` of the frames; None when no axis holds that many (or the model is unknown)."""
    if seq.body_model not in MODEL_UP:
        return None
    rotations = roma.rotvec_to_rotmat(torch.as_tensor(np.asarray(seq.root_orient, dtype=np.float64))).numpy()
    body_up = rotations @ np.asarray(MODEL_UP[seq.body_model])  # (T, 3)
    for index, letter in enumerate("xyz"):
        for sign in (1.0, -1.0):
            share = float(np.mean(sign * body_up[:, index] > np.cos(np.pi / 4)))
            if share >= UP_SHARE:
                vector = np.zeros(3)
                vector[index] = sign
                return f"{'' if sign > 0 else '-'}{letter}", share, vector
    return None


def likely_units(seq: Sequence, up: np.ndarray) -> tuple[str, str] | None:
    """(``m``, ``cm`` or ``mm``, the evidence) of the translations, judged along the world direction ``up``
    (module docstring); None when neither cue speaks."""
    root = np.asarray(seq.root_transl, dtype=np.float64)
    height = float(np.median(root @ up))
    closest = float(np.min(np.linalg.norm(np.asarray(seq.object_transl, dtype=np.float64) - root, axis=1)))
    by_height = _unit_of(height / ROOT_HEIGHT) if height > 0 else None
    by_reach = _unit_of(closest / REACH) if closest > 0 else None
    evidence = f"the body root is a median {height:.4g} above height 0 and comes within {closest:.4g} of the object"
    if by_height is not None:  # the tighter cue: a root is 0.2-2 m above the floor, an object 0-2 m away
        return by_height, evidence
    if closest >= FAR and by_reach in ("cm", "mm"):
        return by_reach, evidence
    return None


def _unit_of(ratio: float) -> str | None:
    """The unit whose decade is nearest ``log10(ratio)``, if within ``DECADE_TOLERANCE`` of it, else None."""
    decade = float(np.log10(ratio))
    units = min(UNIT_DECADES, key=lambda name: abs(decade - UNIT_DECADES[name]))
    return units if abs(decade - UNIT_DECADES[units]) <= DECADE_TOLERANCE else None
