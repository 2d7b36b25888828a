"""Which joints of a dataset's body model stand for which of Anny's (the body the shipped networks know).

``SMPLX_JOINTS`` is SMPL-X's joint order (55 joints: body, jaw, eyes, then 15 joints per hand in MANO's
finger order index, middle, pinky, ring, thumb). ``SMPLX_TO_ANNY`` pairs each joint with the Anny bone whose
head sits at the same anatomical place; ``smplx_fit_map()`` turns the pairs into the fit's ``JointMap``.

What the body fit weighs (``grip.data.fit``): the arms and hands most (the hands are placed from the
wrists, so the shoulders, elbows, wrists and the index, middle and pinky bases carry weight 1 to 2 and the
bases fix the wrist's orientation); the trunk, head and legs a quarter to a half, because the two models
place those joints differently (a hip or a neck joint is not at the same point of the body in both) and
fitting them hard would pull the arms.
"""

from __future__ import annotations

from grip.data.fit import FreeJoint, JointMap, anny_free_joints

_SIDES = (("left", ".L"), ("right", ".R"))
_FINGERS = ("index", "middle", "pinky", "ring", "thumb")  # MANO / SMPL-X order
_ANNY_FINGERS = {"thumb": "finger1", "index": "finger2", "middle": "finger3", "ring": "finger4", "pinky": "finger5"}

SMPLX_JOINTS: tuple[str, ...] = (
    *("pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2", "left_ankle"),
    *("right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar", "right_collar", "head"),
    *("left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist"),
    *("jaw", "left_eye", "right_eye"),
    *(f"{side}_{finger}{k}" for side, _ in _SIDES for finger in _FINGERS for k in (1, 2, 3)),
)

_BODY = {
    "pelvis": "root",
    "spine1": "spine05",
    "spine2": "spine03",
    "spine3": "spine01",
    "neck": "neck01",
    "head": "head",
    "jaw": "neck03",
}
_PER_SIDE = {
    "hip": "upperleg01",
    "knee": "lowerleg01",
    "ankle": "foot",
    "foot": "toe1-1",
    "collar": "clavicle",
    "shoulder": "upperarm01",
    "elbow": "lowerarm01",
    "wrist": "wrist",
    "eye": "eye",
}


def _anny_pairs() -> dict[str, str]:
    pairs = dict(_BODY)
    for side, suffix in _SIDES:
        pairs |= {f"{side}_{joint}": f"{bone}{suffix}" for joint, bone in _PER_SIDE.items()}
        for finger in _FINGERS:
            pairs |= {f"{side}_{finger}{k}": f"{_ANNY_FINGERS[finger]}-{k}{suffix}" for k in (1, 2, 3)}
    return pairs


SMPLX_TO_ANNY: dict[str, str] = _anny_pairs()

_WEIGHTS = {
    "pelvis": 1.0,
    "spine1": 0.25,
    "spine2": 0.25,
    "spine3": 0.25,
    "neck": 0.25,
    "head": 0.25,
    "hip": 0.5,
    "knee": 0.5,
    "ankle": 0.5,
    "foot": 0.25,
    "collar": 0.25,
    "shoulder": 1.0,
    "elbow": 1.0,
    "wrist": 2.0,
    "index1": 1.0,
    "middle1": 1.0,
    "pinky1": 1.0,
}


def smplx_fit_map() -> JointMap:
    """SMPL-X joints (targets, named as in ``SMPLX_JOINTS``) -> Anny joints, with the weights above; the fit moves
    the spine, neck, collars, arms (elbow flexion and forearm twist as hinges), wrists and legs."""
    targets = []
    for name in SMPLX_JOINTS:
        key = name.split("_", 1)[1] if name.startswith(("left_", "right_")) else name
        if key in _WEIGHTS:
            targets.append((name, SMPLX_TO_ANNY[name], _WEIGHTS[key]))
    names, joints, weights = zip(*targets, strict=True)
    trunk = ("pelvis", "left_hip", "right_hip", "spine1", "neck", "left_collar", "right_collar")
    return JointMap(names, joints, weights, anny_free_joints(), trunk)


def anny_fit_map() -> JointMap:
    """The other way: Anny's joints (targets, named by their Anny bones) -> SMPL-X joints (``joint<k>``, the
    backend's names), for posing an SMPL-X body like an Anny sequence; every body joint of SMPL-X is free."""
    forward = smplx_fit_map()
    joints = tuple(f"joint{SMPLX_JOINTS.index(name)}" for name in forward.names)
    targets = tuple(SMPLX_TO_ANNY[name] for name in forward.names)
    free = tuple(FreeJoint(f"joint{k}") for k in range(1, 22))  # hips .. wrists (not the jaw, eyes and fingers)
    trunk = tuple(SMPLX_TO_ANNY[name] for name in forward.trunk)
    return JointMap(targets, joints, forward.weights, free, trunk, shape_bounds=(-3.0, 3.0))
