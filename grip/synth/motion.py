"""Compose one interaction sequence from accepted grasps: timeline, keys, IK, interpolation.

Timeline (30 fps): rest -> approach (the hand pre-shapes wider than the grasp and
moves in along the palm normal) -> grasp (fingers close onto the surface) ->
manipulation (lift, optionally tilt about the forearm as if to inspect or pour,
tilt back, put down somewhere else) -> release (fingers open) -> retreat -> rest.

The arms are solved by IK at key poses only (``grip.synth.ik``), each key warm-started
from the one before, and interpolated in joint space with a minimum-jerk profile
(quaternion slerp per joint); fingers are interpolated in anatomical angles. While
the object is held it follows the grasping wrist rigidly, ``T_obj(t) = W(t) G^-1``
with ``G`` the grasp's wrist frame in the object frame: it never moves without the
grasping hand. With two hands, the second arm is solved per frame so its wrist keeps
its own grasp on the moving object.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import roma
import torch

from grip.body.base import HANDS, BodyModel
from grip.data.sequence import PHASES, Sequence
from grip.geometry.rotations import matrix_to_axis_angle
from grip.geometry.trajectory import min_jerk
from grip.synth.adjust import AdjustmentRequest, FingerAdjustment, apply_adjustment, draw_adjustment
from grip.synth.grasp import GraspCandidate, preshape_angles
from grip.synth.grasp_types import grasp_type
from grip.synth.hand import GraspHand
from grip.synth.ik import ArmIK
from grip.synth.use import (
    UseRequest,
    about,
    axis_rotation,
    inspect_poses,
    pass_pose,
    placed_pose,
    pour_poses,
    turn_wrists,
)


class CompositionError(RuntimeError):
    """This placement cannot be realised (e.g. out of reach); the caller resamples."""


@dataclass(frozen=True)
class MotionConfig:
    """Ranges every sequence samples from (seconds, metres, radians)."""

    fps: float = 30.0
    table_height: tuple[float, float] = (0.70, 0.90)
    table_distance: tuple[float, float] = (0.28, 0.40)  # object in front of the pelvis
    side_offset: tuple[float, float] = (0.05, 0.25)  # towards the grasping hand's side
    rest: tuple[float, float] = (0.4, 1.0)
    approach: tuple[float, float] = (0.8, 1.3)
    grasp: tuple[float, float] = (0.3, 0.5)
    lift: tuple[float, float] = (0.6, 1.0)
    hold: tuple[float, float] = (0.3, 2.0)
    tilt: tuple[float, float] = (0.6, 1.1)
    put_down: tuple[float, float] = (0.6, 1.0)
    release: tuple[float, float] = (0.3, 0.5)
    retreat: tuple[float, float] = (0.8, 1.2)
    rest_end: tuple[float, float] = (0.3, 1.0)
    lift_height: tuple[float, float] = (0.10, 0.22)
    carry_shift: tuple[float, float] = (0.0, 0.12)
    tilt_angle: tuple[float, float] = (0.35, 0.7)
    tilt_probability: float = 0.6
    open_amount: float = 0.35  # rad less flexion than the grasp, while approaching / releasing
    pre_distance: float = 0.09  # wrist distance from the grasp at the pre-grasp key
    max_ik_position: float = 0.005
    max_ik_rotation: float = 0.15
    # use motions (grip.synth.use): their lift and turn take these times instead of ``lift`` and ``tilt``
    use_lift: tuple[float, float] = (1.0, 1.5)
    use_tilt: tuple[float, float] = (0.8, 1.3)
    pour_angle: tuple[float, float] = (0.9, 1.5)  # rad the object tips when pouring
    inspect_height: tuple[float, float] = (0.45, 0.6)  # m above the table top, the object's centre: chest to face
    inspect_distance: tuple[float, float] = (0.15, 0.22)  # m from the pelvis to the object's near side
    inspect_angle: tuple[float, float] = (0.7, 1.3)  # rad the object turns to show another side
    # an in-hand turn (use motion "turn"): rad per step, how many steps, the seconds of the hold it takes
    turn_step: tuple[float, float] = (0.15, 0.3)
    turn_steps: tuple[int, int] = (2, 3)
    turn_hold: tuple[float, float] = (1.6, 2.4)
    # passing (held out to a point) and placing (set down elsewhere): use motions "pass" and "place"
    pass_reach: tuple[float, float] = (0.45, 0.55)  # m from the pelvis to the object's centre, in front
    pass_height: tuple[float, float] = (0.25, 0.4)  # m above the table top
    place_distance: tuple[float, float] = (0.15, 0.3)  # m across the table
    place_turn: tuple[float, float] = (0.0, 0.8)  # rad about its vertical, either way
    # a touch (grip.synth.grasp_types.TOUCH): the seconds of its press and release, and of its hold between
    touch_press: tuple[float, float] = (0.1, 0.2)
    touch_hold: tuple[float, float] = (0.2, 0.6)
    # a push (grip.synth.grasp_types.PUSH): how far the object slides, in how many seconds
    push_distance: tuple[float, float] = (0.06, 0.15)
    push_time: tuple[float, float] = (0.6, 1.0)


@dataclass
class Composed:
    """A composed sequence and what the gates need."""

    sequence: Sequence
    table_height: float
    carried: np.ndarray  # (T,) bool: object lifted off the table
    keys: dict[str, int] = field(default_factory=dict)
    tilt: float = 0.0
    adjustment: FingerAdjustment | None = None  # the fingers' adjustment while held (grip.synth.adjust)


def _u(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return float(rng.uniform(*bounds))


def _translate(frame: np.ndarray, offset: np.ndarray) -> np.ndarray:
    out = frame.copy()
    out[:3, 3] += offset
    return out


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def stand_height(body: BodyModel, shape: torch.Tensor) -> float:
    """Root height that puts the lowest vertex of the identity pose on the floor (z = 0)."""
    with torch.no_grad():
        out = body.forward(shape, body.identity_rotations(1), torch.zeros(1, 3, dtype=body.dtype))
    return float(-out.vertices[0, :, 2].min())


class Timeline:
    """Key names and their frames; phases between them."""

    ORDER = (
        "start",
        "rest",
        "pre",
        "contact",
        "closed",
        "lifted",
        "tilted",
        "untilted",
        "down",
        "released",
        "back",
        "end",
    )

    def __init__(self, config: MotionConfig, rng: np.random.Generator, tilt: bool) -> None:
        seconds = {"rest": _u(rng, config.rest), "pre": 0.6 * _u(rng, config.approach)}
        seconds["contact"] = seconds["pre"] / 0.6 * 0.4
        seconds |= {"closed": _u(rng, config.grasp), "lifted": _u(rng, config.lift)}
        hold = _u(rng, config.hold)
        seconds |= {
            "tilted": _u(rng, config.tilt) if tilt else hold / 2,
            "untilted": _u(rng, config.tilt) if tilt else hold / 2,
        }
        seconds |= {"down": _u(rng, config.put_down), "released": _u(rng, config.release)}
        seconds |= {
            "back": 0.5 * _u(rng, config.retreat),
            "end": 0.5 * _u(rng, config.retreat) + _u(rng, config.rest_end),
        }
        self.frames = {"start": 0}
        t = 0.0
        for name in self.ORDER[1:]:
            t += seconds[name]
            self.frames[name] = max(round(t * config.fps), self.frames[list(self.frames)[-1]] + 2)
        self.n_frames = self.frames["end"] + 1

    def phases(self) -> np.ndarray:
        """(T,) phase index into ``PHASES``."""
        f = self.frames
        bounds = [
            (f["rest"], "rest"),
            (f["contact"], "approach"),
            (f["closed"], "grasp"),
            (f["down"], "manipulation"),
            (f["released"], "release"),
            (f["end"] + 1, "retreat"),
        ]
        out = np.zeros(self.n_frames, dtype=np.int8)
        start = 0
        for end, name in bounds:
            out[start:end] = PHASES.index(name)
            start = end
        return out


def _interpolate_keys(key_frames: list[int], key_rot: torch.Tensor, n_frames: int) -> torch.Tensor:
    """Joint rotations (K, J, 3, 3) at ``key_frames`` -> (T, J, 3, 3), min-jerk slerp between keys."""
    quats = roma.rotmat_to_unitquat(key_rot)
    out = torch.empty(n_frames, *key_rot.shape[1:], dtype=key_rot.dtype)
    for k in range(len(key_frames) - 1):
        a, b = key_frames[k], key_frames[k + 1]
        s = torch.as_tensor(min_jerk((np.arange(a, b + 1) - a) / max(b - a, 1)), dtype=key_rot.dtype)
        q = roma.utils.unitquat_slerp(quats[k], quats[k + 1], s, shortest_arc=True)  # (S, J, 4)
        out[a : b + 1] = roma.unitquat_to_rotmat(q)
    return out


def _interpolate_angles(key_frames: list[int], key_angles: np.ndarray, n_frames: int) -> np.ndarray:
    """(K, 2, 15, 3) finger angles at keys -> (T, 2, 15, 3), min-jerk between keys."""
    out = np.empty((n_frames, *key_angles.shape[1:]))
    for k in range(len(key_frames) - 1):
        a, b = key_frames[k], key_frames[k + 1]
        s = min_jerk((np.arange(a, b + 1) - a) / max(b - a, 1))[:, None, None, None]
        out[a : b + 1] = (1 - s) * key_angles[k] + s * key_angles[k + 1]
    return out


@dataclass
class Scene:
    """What one sequence is made from: a subject, an object and the grasps for the hands that hold it."""

    sequence_id: str
    body: BodyModel
    shape: torch.Tensor  # (S,)
    ik: ArmIK
    hands: dict[str, GraspHand]
    grasps: dict[str, GraspCandidate]  # side -> grasp in the object frame
    object_id: str
    object_mesh: str
    object_sha256: str
    object_vertices: np.ndarray  # (V, 3) object frame
    across: np.ndarray | None = None  # two hands: (3,) object-frame axis from the right palm to the left
    input_hands: str = "flat"  # what ``pose`` carries as fingers: "flat", "mean" or "gt"


def rest_pose(ik: ArmIK, body: BodyModel, transl: torch.Tensor) -> torch.Tensor:
    """(1, J, 3, 3) arms hanging beside the body (IK on wrist positions only)."""
    base = body.identity_rotations(1).double()
    frames = ik.wrist_frames(base, transl[None])
    rig = ik.rig.forward(base[:, ik._kept], transl[None])
    targets = frames.clone()
    for h, side in enumerate(HANDS):
        shoulder = rig[0, ik.kept.index(body.arm_joints(side).shoulder), :3, 3]
        length = float((frames[0, h, :3, 3] - shoulder).norm())
        outward = 1.0 if side == "left" else -1.0  # the body's left is +x
        targets[0, h, :3, 3] = shoulder + torch.tensor([0.04 * outward, -0.05, -0.97 * length], dtype=torch.float64)
    result = ik.solve(targets, torch.ones(1, 2, dtype=torch.bool), base, transl[None], rotation_weight=0.0)
    return result.rotations


def _placement(scene: Scene, rng: np.random.Generator, config: MotionConfig, table: float) -> np.ndarray:
    """(4, 4) object pose on the table, turned so the grasping palm(s) face away from the body."""
    sides = list(scene.grasps)
    if len(sides) == 2:  # two hands: the object's ``across`` axis along the body's left (+x)
        yaw = -np.arctan2(scene.across[1], scene.across[0])
        x = 0.0
    else:
        x = (1.0 if sides[0] == "left" else -1.0) * _u(rng, config.side_offset)
        yaw = _natural_yaw(scene, sides[0], np.array([x, -np.mean(config.table_distance), table]), rng)
    rotation = _rot_z(yaw)
    lowest = float((scene.object_vertices @ rotation.T)[:, 2].min())
    pose = np.eye(4)
    pose[:3, :3] = rotation
    pose[:3, 3] = [x, -_u(rng, config.table_distance), table - lowest]
    return pose


def _natural_yaw(scene: Scene, side: str, where: np.ndarray, rng: np.random.Generator) -> float:
    """The object's turn about z that best points the grasping palm and fingers away from the shoulder."""
    g = scene.grasps[side]
    hand = scene.hands[side]
    shoulder = np.array([0.17 if side == "left" else -0.17, 0.0, where[2] + 0.45])  # about, for scoring only
    best, best_score = 0.0, -np.inf
    for yaw in np.linspace(-np.pi, np.pi, 24, endpoint=False):
        rot = _rot_z(yaw)
        wrist = where + rot @ g.wrist[:3, 3]
        reach = (wrist - shoulder) / np.linalg.norm(wrist - shoulder)
        score = reach @ (rot @ g.wrist[:3, :3] @ hand.distal) + 0.5 * reach @ (rot @ g.wrist[:3, :3] @ hand.volar)
        if score > best_score:
            best, best_score = yaw, score
    return best + rng.uniform(-0.25, 0.25)


def _key_targets(
    scene: Scene, place: np.ndarray, rng: np.random.Generator, config: MotionConfig, tilt: float
) -> dict[str, dict[str, np.ndarray]]:
    """Wrist targets (world 4x4) per key and grasping side; also the object poses under ``"object"``."""
    sides = list(scene.grasps)
    primary = sides[0]
    lift = np.array([*rng.uniform(-1, 1, 2) * config.carry_shift[1] * 0.5, _u(rng, config.lift_height)])
    shift = rng.uniform(-1, 1, 2)
    shift = shift / max(np.linalg.norm(shift), 1e-9) * _u(rng, config.carry_shift)
    lifted = _translate(place, lift)
    grasp_world = lifted @ scene.grasps[primary].wrist
    if len(sides) == 1:  # turn about the forearm (the hand's distal axis) through the wrist
        turn = np.eye(4)
        turn[:3, :3] = axis_rotation(scene.hands[primary].distal, tilt)
        tilted = grasp_world @ turn @ np.linalg.inv(scene.grasps[primary].wrist)
    else:  # tip the object towards the body about the across-body axis through its centre
        tilted = lifted.copy()
        tilted[:3, :3] = axis_rotation(np.array([1.0, 0.0, 0.0]), tilt) @ lifted[:3, :3]
    down = _translate(place, np.array([shift[0], shift[1], 0.0]))
    return _wrist_keys(scene, {"contact": place, "lifted": lifted, "tilted": tilted, "down": down}, config)


def _wrist_keys(scene: Scene, objects: dict[str, np.ndarray], config: MotionConfig) -> dict[str, dict[str, np.ndarray]]:
    """Wrist targets per key and grasping side for the object poses ``objects`` (also kept under "object")."""
    sides = list(scene.grasps)
    keys: dict[str, dict[str, np.ndarray]] = {"object": objects}
    for name, pose in objects.items():
        keys[name] = {side: pose @ scene.grasps[side].wrist for side in sides}
    for name, ref in (("pre", "contact"), ("back", "down")):
        keys[name] = {}
        for side in sides:
            target = keys[ref][side]
            volar = target[:3, :3] @ scene.hands[side].volar
            keys[name][side] = _translate(target, -volar * config.pre_distance + np.array([0.0, 0.0, 0.03]))
    return keys


def _pushed(scene: Scene, place: np.ndarray, rng: np.random.Generator, config: MotionConfig) -> np.ndarray:
    """The object's pose once pushed: ``place`` moved ``config.push_distance`` along the table, the way the
    (one) grasping palm faces."""
    side = next(iter(scene.grasps))
    palm = (place @ scene.grasps[side].wrist)[:3, :3] @ scene.hands[side].volar
    along = np.array([palm[0], palm[1], 0.0])
    return _translate(place, along / max(np.linalg.norm(along), 1e-9) * _u(rng, config.push_distance))


def _use_keys(
    scene: Scene, keys: dict, use: UseRequest, config: MotionConfig, table: float
) -> tuple[dict[str, dict[str, np.ndarray]], float]:
    """``keys`` with the lifted and tilted object poses of the use motion ``use`` (``grip.synth.use``), and the
    angle it turns the object by."""
    sides = list(scene.grasps)
    wrist = scene.grasps[sides[0]].wrist
    place, rng = keys["object"]["contact"], use.rng
    sign = float(rng.choice([-1.0, 1.0]))
    if use.kind == "pour":
        angle = _u(rng, config.pour_angle)
        lifted, tilted = pour_poses(place, wrist, scene.object_vertices, sides, _u(rng, config.lift_height), angle)
    elif use.kind == "pass":
        angle = 0.0
        height, reach = _u(rng, config.pass_height), _u(rng, config.pass_reach)
        lifted = tilted = pass_pose(place, scene.object_vertices, table, height, reach)
    elif use.kind == "place":
        angle, lifted = 0.0, keys["object"]["lifted"]
        heading, turn = rng.uniform(-np.pi, 0.0), sign * _u(rng, config.place_turn)  # away from the body, or aside
        down = placed_pose(place, scene.object_vertices, _u(rng, config.place_distance), heading, turn)
        return _wrist_keys(scene, keys["object"] | {"tilted": lifted, "down": down}, config), angle
    else:
        angle = sign * _u(rng, config.inspect_angle)
        height, distance = _u(rng, config.inspect_height), _u(rng, config.inspect_distance)
        distal, vertices = scene.hands[sides[0]].distal, scene.object_vertices
        lifted, tilted = inspect_poses(place, wrist, distal, vertices, sides, table, height, distance, angle)
    return _wrist_keys(scene, keys["object"] | {"lifted": lifted, "tilted": tilted}, config), angle


def _check_natural(scene: Scene, keys: dict, rest: torch.Tensor, transl: torch.Tensor) -> None:
    """Fingers must point away from the shoulder at the grasp (no arm reaching across or around)."""
    frames = scene.ik.rig.forward(rest[:, scene.ik._kept], transl[None])[0]
    for side, target in keys["contact"].items():
        shoulder = frames[scene.ik.kept.index(scene.body.arm_joints(side).shoulder), :3, 3].numpy()
        reach = target[:3, 3] - shoulder
        distal = target[:3, :3] @ scene.hands[side].distal
        if distal @ reach / np.linalg.norm(reach) < 0.0:
            raise CompositionError(f"the {side} grasp would need the fingers to point back towards the shoulder")


def _solve_keys(
    scene: Scene, keys: dict, rest: torch.Tensor, transl: torch.Tensor, config: MotionConfig
) -> dict[str, torch.Tensor]:
    """Joint rotations per key, all keys solved together from the rest pose; raises ``CompositionError``.

    The keys lie within a few decimetres of each other, so from the same start they land on the
    same arm configuration family (no elbow flips between keys).
    """
    names = ("pre", "contact", "lifted", "tilted", "down", "back")
    base = rest.expand(len(names), -1, -1, -1)
    targets = scene.ik.wrist_frames(base, transl.expand(len(names), 3)).clone()
    active = torch.zeros(len(names), 2, dtype=torch.bool)
    for k, name in enumerate(names):
        for side, frame in keys[name].items():
            targets[k, HANDS.index(side)] = torch.as_tensor(frame)
            active[k, HANDS.index(side)] = True
    result = scene.ik.solve(targets, active, base, transl.expand(len(names), 3))
    for k, name in enumerate(names):
        pos, rot = np.nanmax(result.position_error[k]), np.nanmax(result.rotation_error[k])
        if pos > config.max_ik_position or rot > config.max_ik_rotation:
            raise CompositionError(
                f"key '{name}' out of reach: wrist off by {pos * 1000:.1f} mm, {np.degrees(rot):.1f} deg"
            )
    solved = {"start": rest[0], "rest": rest[0]} | {name: result.rotations[k] for k, name in enumerate(names)}
    solved |= {"closed": solved["contact"], "untilted": solved["lifted"], "released": solved["down"], "end": rest[0]}
    return solved


def _finger_keys(scene: Scene, rng: np.random.Generator, config: MotionConfig) -> np.ndarray:
    """(len(Timeline.ORDER), 2, 15, 3) finger angles at every key."""
    body = scene.body
    out = np.zeros((len(Timeline.ORDER), 2, 15, 3))
    for h, side in enumerate(HANDS):
        hand = scene.hands[side]
        rest = preshape_angles(hand).double().numpy() + rng.normal(0.0, 0.04, (15, 3)) * [1.0, 0.0, 0.5]
        per_key = {name: rest for name in Timeline.ORDER}
        if side in scene.grasps:
            grasp = scene.grasps[side].angles
            opened = grasp.copy()
            opened[:, 0] -= config.open_amount
            opened[:2, 2] -= config.open_amount  # the thumb swings out
            both = np.stack([opened, opened])
            opened = body.clamp_finger_angles(torch.as_tensor(both, dtype=body.dtype))[h].double().numpy()
            for name in ("pre", "contact", "released"):
                per_key[name] = opened
            for name in ("closed", "lifted", "tilted", "untilted", "down"):
                per_key[name] = grasp
            per_key["back"] = 0.5 * (opened + rest)
        out[:, h] = np.stack([per_key[name] for name in Timeline.ORDER])
    return out


def _follow_second_hand(
    scene: Scene,
    rotations: torch.Tensor,
    transl: torch.Tensor,
    objects: np.ndarray,
    frames: range,
    config: MotionConfig,
) -> torch.Tensor:
    """Solve the second grasping arm per held frame so its wrist keeps its grasp on the moving object.

    The spine stays as interpolated (it carries the first hand, which the object follows); a frame
    whose wrist stays off by more than ``config.max_ik_position`` raises ``CompositionError``.
    """
    second = list(scene.grasps)[1]
    h = HANDS.index(second)
    idx = list(frames)
    base = rotations[idx]
    targets = scene.ik.wrist_frames(base, transl[idx]).clone()
    targets[:, h] = torch.as_tensor(objects[idx] @ scene.grasps[second].wrist)
    active = torch.zeros(len(idx), 2, dtype=torch.bool)
    active[:, h] = True
    result = scene.ik.solve(targets, active, base, transl[idx], spine=False)  # the first hand holds the object
    off = float(np.nanmax(result.position_error))
    if off > config.max_ik_position:
        raise CompositionError(f"the {second} wrist cannot follow the carried object: off by {off * 1000:.1f} mm")
    out = rotations.clone()
    arm = list(scene.body.arm_joints(second).chain)
    out[idx[0] : idx[-1] + 1, arm] = result.rotations[:, arm]
    return out


def _turn_in_hand(
    scene: Scene,
    use: UseRequest,
    config: MotionConfig,
    timeline: Timeline,
    wrists: np.ndarray,
    objects: np.ndarray,
    angles: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, str]:
    """Objects (T, 4, 4) and finger angles (T, 2, 15, 3) with the object turned in the (one) grasping hand in
    small steps between the ``lifted`` and ``untilted`` keys (``grip.synth.use.turn_wrists``), the fingers
    refitted at each step (``use.refit``) and interpolated between; the last turn is kept until the object
    is down, the fingers' change fading out as they open. Raises ``CompositionError`` when not even one
    step's fingers pass the geometric gates. Returns also the turn in words."""
    side = next(iter(scene.grasps))
    h, grasp, rng = HANDS.index(side), scene.grasps[side], use.rng
    step = _u(rng, config.turn_step) * float(rng.choice([-1.0, 1.0]))
    steps = int(rng.integers(config.turn_steps[0], config.turn_steps[1] + 1))
    fitted = [grasp.angles]
    for wrist in turn_wrists(scene.object_vertices, grasp.wrist, step, steps)[1:]:
        refitted = use.refit(side, wrist, fitted[-1])
        if refitted is None:
            break
        fitted.append(refitted)
    done = len(fitted) - 1
    if done == 0:
        raise CompositionError("the fingers cannot follow the object's first turn in the hand")
    f = timeline.frames
    first, down, released = f["lifted"], f["down"], f["released"]
    slot = (f["untilted"] - first) / done
    objects, angles = objects.copy(), angles.copy()
    centre, grasp_inv = scene.object_vertices.mean(0), np.linalg.inv(grasp.wrist)
    for t in range(first, len(objects)):
        k = min(int((t - first) // slot), done - 1)
        u = float(min_jerk(np.clip(((t - first) - k * slot - 0.2 * slot) / (0.6 * slot), 0.0, 1.0)))
        turn = about(np.eye(4), axis_rotation(np.array([0.0, 0.0, 1.0]), (k + u) * step), centre)
        if t <= down:
            objects[t] = wrists[t, h] @ grasp_inv @ turn
            angles[t, h] = (1.0 - u) * fitted[k] + u * fitted[k + 1]
        else:
            objects[t] = objects[down]
            fade = max(0.0, 1.0 - (t - down) / max(released - down, 1))
            angles[t, h] += fade * (fitted[done] - grasp.angles)
    return objects, angles, f"{done} x {step:.2f} rad about the object's vertical ({steps} planned)"


def _regrasp(
    scene: Scene, rng: np.random.Generator, config: MotionConfig, use: UseRequest, adjust: AdjustmentRequest | None
) -> Composed:
    """A regrasp: the object carried with ``scene.grasps`` and put down, then taken up again with the other grasp
    ``use.second`` (same hands) from where it rests, carried and put down; the two compositions joined, the
    fingers blended from the first's last pose through the second's rest. A finger adjustment is laid on the
    first carry."""
    first = compose(scene, rng, config, adjust)
    a = first.sequence
    resting = (first.table_height, np.r_[np.c_[a.object_rotation[-1], a.object_transl[-1]], [[0.0, 0.0, 0.0, 1.0]]])
    again = dataclasses.replace(scene, grasps=use.second)
    second = compose(
        again, use.rng, dataclasses.replace(config, rest=(0.2, 0.4), tilt_probability=0.0), resting=resting
    )
    b = second.sequence
    rest_frames = int(np.flatnonzero(b.phase != PHASES.index("rest"))[0])
    blend = np.linspace(1.0, 0.0, rest_frames + 1)[:-1, None, None, None]
    b.hands_gt[:rest_frames] = blend * a.hands_gt[-1] + (1.0 - blend) * b.hands_gt[:rest_frames]
    joined = dataclasses.replace(a)
    for name in ("root_orient", "root_transl", "pose", "object_rotation", "object_transl", "hands_gt", "phase"):
        setattr(joined, name, np.concatenate([getattr(a, name), getattr(b, name)]))
    joined.provenance = a.provenance | {"use_motion": "regrasp", "second_grasp_frame": str(a.n_frames)}
    carried = np.concatenate([first.carried, second.carried])
    return Composed(joined, first.table_height, carried, first.keys, first.tilt, first.adjustment)


def compose(
    scene: Scene,
    rng: np.random.Generator,
    config: MotionConfig = MotionConfig(),
    adjust: AdjustmentRequest | None = None,
    use: UseRequest | None = None,
    resting: tuple[float, np.ndarray] | None = None,
) -> Composed:
    """One sequence of ``scene``; raises ``CompositionError`` when a key is out of reach. With ``adjust``, the
    fingers of one grasping hand adjust while the object is carried (``grip.synth.adjust``; none where no
    finger is spare); with ``use``, the carried part is a use motion (``grip.synth.use``: pour, inspect). Either
    draws from its own generator: every other draw is as without. ``resting`` (table height, (4, 4) object pose)
    starts from an object already on that table at that pose (the second grasp of a regrasp); a ``regrasp``
    use is two compositions, joined (``_regrasp``)."""
    if use is not None and use.kind == "regrasp":
        return _regrasp(scene, rng, config, use, adjust)
    body = scene.body
    table = _u(rng, config.table_height) if resting is None else resting[0]
    transl = torch.tensor([0.0, 0.0, stand_height(body, scene.shape)], dtype=torch.float64)
    rest = rest_pose(scene.ik, body, transl)
    tilt = _u(rng, config.tilt_angle) * rng.choice([-1.0, 1.0]) if rng.uniform() < config.tilt_probability else 0.0
    place = _placement(scene, rng, config, table) if resting is None else resting[1]
    keys = _key_targets(scene, place, rng, config, tilt)
    timing = config
    motion = grasp_type(next(iter(scene.grasps.values())).kind).motion
    if motion != "carry":  # a touch or a push: the object stays on the table
        tilt = 0.0
        moved = _pushed(scene, place, rng, config) if motion == "push" else place
        keys = _wrist_keys(scene, {"contact": place} | dict.fromkeys(("lifted", "tilted", "down"), moved), config)
        press = config.touch_press
        lift = config.push_time if motion == "push" else press
        timing = dataclasses.replace(config, lift=lift, hold=config.touch_hold, put_down=press)
    elif use is not None and use.kind == "turn":  # carried level; the object turns in the hand instead
        tilt = 0.0
        keys = _wrist_keys(scene, keys["object"] | {"tilted": keys["object"]["lifted"]}, config)
        timing = dataclasses.replace(config, hold=config.turn_hold)
    elif use is not None:
        keys, tilt = _use_keys(scene, keys, use, config, table)
        timing = dataclasses.replace(config, lift=config.use_lift, tilt=config.use_tilt)
    _check_natural(scene, keys, rest, transl)
    solved = _solve_keys(scene, keys, rest, transl, config)
    timeline = Timeline(timing, rng, tilt != 0.0)
    T = timeline.n_frames
    key_frames = [timeline.frames[name] for name in Timeline.ORDER]
    rotations = _interpolate_keys(key_frames, torch.stack([solved[n] for n in Timeline.ORDER]), T)
    transl_t = transl.expand(T, 3).clone()
    primary = next(iter(scene.grasps))
    grasp_inv = np.linalg.inv(scene.grasps[primary].wrist)
    held = range(timeline.frames["closed"], timeline.frames["down"] + 1)
    wrists = scene.ik.wrist_frames(rotations, transl_t).numpy()
    objects = np.empty((T, 4, 4))
    objects[list(held)] = wrists[list(held), HANDS.index(primary)] @ grasp_inv
    if resting is not None:  # the object starts exactly where it rests; the hand's IK slack goes into the grasp
        objects[list(held)] = objects[list(held)] @ (np.linalg.inv(objects[held.start]) @ resting[1])
    objects[: held.start] = objects[held.start]
    objects[held.stop :] = objects[held.stop - 1]
    if motion == "push":  # it slides on the table: upright and at the table's height, only moved across it
        objects[:, :3, :3] = place[:3, :3]
        objects[:, 2, 3] = place[2, 3]
    if len(scene.grasps) == 2:
        rotations = _follow_second_hand(scene, rotations, transl_t, objects, held, config)
    angles = _interpolate_angles(key_frames, _finger_keys(scene, rng, config), T)
    turned = ""
    if use is not None and use.kind == "turn":
        objects, angles, turned = _turn_in_hand(scene, use, config, timeline, wrists, objects, angles)
    adjustment = None
    if adjust is not None:
        window = (timeline.frames["lifted"], timeline.frames["untilted"])
        adjustment = draw_adjustment(adjust.kind, scene.grasps, window, config.fps, adjust.min_fingers, adjust.rng)
        if adjustment is not None:
            angles = apply_adjustment(angles, adjustment, body.finger_limits.double().numpy())
    fingers = body.fingers_from_angles(torch.as_tensor(angles, dtype=torch.float64))
    rotations = body.set_fingers(rotations, fingers)
    lowest = np.einsum("tij,vj->tvi", objects[:, :3, :3], scene.object_vertices)[..., 2].min(1) + objects[:, 2, 3]
    carried = lowest > table + 0.005
    sequence = _as_sequence(scene, rotations, fingers, transl_t, objects, timeline, config.fps)
    sequence.provenance |= {
        "table_height": f"{table:.4f}",
        "tilt_rad": f"{tilt:.4f}",
        "grasping": ",".join(scene.grasps),
    }
    if adjustment is not None:
        sequence.provenance["finger_adjustment"] = adjustment.describe()
    if use is not None:
        sequence.provenance["use_motion"] = use.kind
    if turned:
        sequence.provenance["in_hand_turn"] = turned
    return Composed(sequence, table, carried, dict(timeline.frames), tilt, adjustment)


def _as_sequence(
    scene: Scene,
    rotations: torch.Tensor,
    fingers: torch.Tensor,
    transl: torch.Tensor,
    objects: np.ndarray,
    timeline: Timeline,
    fps: float,
) -> Sequence:
    body = scene.body
    T = rotations.shape[0]
    if scene.input_hands == "gt":
        given = rotations
    else:
        template = body.flat_hand() if scene.input_hands == "flat" else body.mean_hand()
        given = body.set_fingers(rotations, template.double().expand(T, 2, 15, 3, 3))
    rotvec = matrix_to_axis_angle(given).numpy()
    return Sequence(
        sequence_id=scene.sequence_id,
        body_model=body.name,
        shape=scene.shape.double().numpy(),
        root_orient=rotvec[:, 0],
        root_transl=transl.numpy(),
        pose=rotvec[:, 1:],
        fps=fps,
        object_id=scene.object_id,
        object_mesh=scene.object_mesh,
        object_mesh_sha256=scene.object_sha256,
        object_rotation=objects[:, :3, :3].copy(),
        object_transl=objects[:, :3, 3].copy(),
        hands_gt=matrix_to_axis_angle(fingers).numpy(),
        phase=timeline.phases(),
        provenance={"source_file": "grip.synth", "input_hands": scene.input_hands},
    )
