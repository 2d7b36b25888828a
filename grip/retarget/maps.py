"""Which joints of a dataset's body model stand for which of Anny's (the body the shipped networks know).

``SMPLX_JOINTS`` is SMPL-X's joint order (55 joints: body, jaw, eyes, then 15 joints per hand in MANO's
finger order index, middle, pinky, ring, thumb). The body fit uses the shipped ``smplh52`` joint map
(``grip/data/joint_maps/smplh52.yaml``: SMPL-X's joints minus the jaw and eyes are SMPL-H's 52), whose
weights favour the arms and hands: the hands are placed from the wrists, and the index, middle and pinky
bases fix the wrist's orientation; the trunk, head and legs weigh a quarter to a half, and the hips, spine,
neck, collars and head are matched up to a constant offset fitted once per subject (the map's ``offsets``), because
the two models place those joints differently and fitting their positions would pull the arms.
"""

from __future__ import annotations

from grip.data.fit import FreeJoint, JointMap
from grip.data.joint_maps import load_joint_map

_SIDES = ("left", "right")
_FINGERS = ("index", "middle", "pinky", "ring", "thumb")  # MANO / SMPL-X order

SMPLX_JOINTS: tuple[str, ...] = (
    *("pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2", "left_ankle"),
    *("right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar", "right_collar", "head"),
    *("left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist"),
    *("jaw", "left_eye", "right_eye"),
    *(f"{side}_{finger}{k}" for side in _SIDES for finger in _FINGERS for k in (1, 2, 3)),
)


def smplx_fit_map() -> JointMap:
    """SMPL-X joints (targets, named as in ``SMPLX_JOINTS``) -> Anny joints: the shipped ``smplh52`` map."""
    return load_joint_map("smplh52").fit


def anny_fit_map() -> JointMap:
    """The other way: Anny's joints (targets, named by their Anny bones) -> SMPL-X joints (``joint<k>``, the
    backend's names), for posing an SMPL-X body like an Anny sequence; every body joint of SMPL-X is free."""
    forward = smplx_fit_map()
    joints = tuple(f"joint{SMPLX_JOINTS.index(name)}" for name in forward.names)
    anny = dict(zip(forward.names, forward.joints, strict=True))
    free = tuple(FreeJoint(f"joint{k}") for k in range(1, 22))  # hips .. wrists (not the jaw, eyes and fingers)
    trunk = tuple(anny[name] for name in forward.trunk)
    offsets = tuple(anny[name] for name in forward.offsets)
    return JointMap(forward.joints, joints, forward.weights, free, trunk, shape_bounds=(-3.0, 3.0), offsets=offsets)
