"""Grasp synthesis for one hand on one object: placement, finger optimisation, exact gates.

1. Placement: surface points of the object (seeded), each with its normal; the palm
   faces the point from ``palm_gap`` out along the normal, with a random roll that
   keeps the fingers from pointing down; approaches from below the object are left
   out (it rests on a table). The candidates with the least initial penetration of
   the pre-shaped hand are kept.
2. Optimisation (batched over candidates, Adam): the 15 finger flexions, the spread
   at the four knuckles, the thumb's abduction on its first two joints, and a small
   wrist shift and turn. Loss: squared penetration of every hand-surface vertex,
   a soft minimum of each finger pad's distance to the surface (palm weight 0.3),
   squared penetration of the table plane, and penalties on the wrist's shift and
   turn. Angles are clamped into the body model's limits after every step.
3. Gates (exact, on every optimised candidate): maximum depth of a hand vertex inside
   the object (exact signed distance), exact penetration volume (manifold3d boolean),
   thumb plus at least ``min_fingers`` other fingers within ``contact_threshold``,
   then physics (``grip.physics``): the paper's 5-step rule as a pre-filter and the
   1 s hold, for each gravity direction the caller asks for.

A grasp type (``grip.synth.grasp_types``) changes steps 1-3: which pads the loss pulls onto the
surface and which parts it pushes off, the pre-shape, a flexion bound, the placement (a pinch is
placed across the object, ``place_pinches``) and the contacts the gate requires.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import roma
import torch
import trimesh

from grip.geometry.distance import MeshDistance
from grip.geometry.grid_sdf import GridSDF
from grip.synth.grasp_types import PAD_CLEARANCE, PALM_CLEARANCE, POWER, GraspType, grasp_type
from grip.synth.hand import GraspHand

THUMB_ABDUCTION = (0, 1)
KNUCKLES = (3, 6, 9, 12)


@dataclass(frozen=True)
class GraspConfig:
    """Settings of the optimiser and the gates (saved in the dataset card)."""

    candidates: int = 32  # placements scored before optimisation
    optimised: int = 8  # the best ones optimised together
    iterations: int = 150
    learning_rate: float = 0.03
    palm_gap: float = 0.01  # palm skin to surface at placement, metres
    spread_limit: float = 0.35  # rad, knuckle spread either way
    max_wrist_shift: float = 0.02
    penetration_weight: float = 1.0
    contact_weight: float = 0.1
    palm_weight: float = 0.3
    squeeze: float = 0.0005  # pads aim this deep (m): a rigid hand holds by slight overlap, like a pinch
    cage_weight: float = 0.01  # pulls the finger pads below the object's centre of mass (a cage holds)
    cage_margin: float = 0.01  # metres below the centre of mass
    pinch_weight: float = 0.05  # keeps a pinch's thumb and index pads on the axis it was placed on (per mm^2)
    table_weight: float = 1.0
    shift_weight: float = 1e-3
    max_depth: float = 0.005  # gate, metres
    max_volume_cm3: float = 1.0  # gate
    contact_threshold: float = 0.005
    min_fingers: int = 2  # besides the thumb


@dataclass
class GraspCandidate:
    """One optimised grasp in the object's frame, with its gate readings.

    Attributes:
        side: "left" or "right".
        wrist: (4, 4) wrist frame in the object frame.
        angles: (15, 3) anatomical finger angles.
        depth: max depth of a hand vertex inside the object (m).
        volume_cm3: exact penetration volume.
        fingers_in_contact: (5,) bool, pad within the contact threshold (canonical order).
        palm_in_contact: a palm vertex within the contact threshold.
        hold: gravity direction (object frame, as a tuple) -> passed the 1 s hold.
        kind: the grasp type it was optimised as (``grip.synth.grasp_types``).
    """

    side: str
    wrist: np.ndarray
    angles: np.ndarray
    depth: float = float("nan")
    volume_cm3: float = float("nan")
    fingers_in_contact: np.ndarray = field(default_factory=lambda: np.zeros(5, bool))
    rule: dict = field(default_factory=dict)
    hold: dict = field(default_factory=dict)
    kind: str = POWER.name
    palm_in_contact: bool = False

    def contact_ok(self, min_fingers: int) -> bool:
        """The contacts its type requires (power: thumb + ``min_fingers`` other fingers)."""
        return bool(grasp_type(self.kind).contact_ok(self.fingers_in_contact, self.palm_in_contact, min_fingers))

    def as_json(self) -> dict:
        out = asdict(self)
        out["wrist"] = self.wrist.tolist()
        out["angles"] = self.angles.tolist()
        out["fingers_in_contact"] = self.fingers_in_contact.tolist()
        out["rule"] = {str(k): v for k, v in self.rule.items()}
        out["hold"] = {str(k): v for k, v in self.hold.items()}
        return out


def preshape_angles(hand: GraspHand, open_amount: float = 0.0, kind: GraspType = POWER) -> torch.Tensor:
    """(15, 3) a relaxed pre-shape; ``open_amount`` > 0 extends the fingers (the approach); ``kind`` adds its
    per-finger flexion (a precision grasp's curled ring and little fingers)."""
    flexion = torch.tensor([0.2, 0.15, 0.1] + [0.25, 0.2, 0.15] * 4) - open_amount
    if kind.preshape is not None:
        flexion = flexion + torch.tensor(kind.preshape).repeat_interleave(3)
    angles = torch.zeros(15, 3)
    angles[:, 0] = flexion
    angles[list(THUMB_ABDUCTION), 2] = 0.3 - open_amount
    return hand.body.clamp_finger_angles(angles.expand(2, 15, 3).to(hand.body.dtype))[hand.h].float()


def _free_mask() -> torch.Tensor:
    mask = torch.zeros(15, 3)
    mask[:, 0] = 1.0
    mask[list(KNUCKLES), 2] = 1.0
    mask[list(THUMB_ABDUCTION), 2] = 1.0
    return mask


def _frames_facing(
    normals: np.ndarray, hand: GraspHand, rng: np.random.Generator, distal_towards: np.ndarray | None = None
) -> np.ndarray:
    """(N, 3) outward normals -> (N, 3, 3) wrist rotations with the palm facing each normal.

    The roll about the normal is random, but keeps the fingers from pointing down and, if
    ``distal_towards`` is given, within about 70 degrees of that direction.
    """
    out = np.empty((len(normals), 3, 3))
    src = np.column_stack([hand.volar, hand.distal, np.cross(hand.volar, hand.distal)])
    for i, n in enumerate(normals):
        a = np.cross(n, [0.0, 0.0, 1.0]) if abs(n[2]) < 0.95 else np.cross(n, [1.0, 0.0, 0.0])
        a /= np.linalg.norm(a)
        b = np.cross(n, a)
        for _ in range(16):  # a roll that does not point the fingers down
            phi = rng.uniform(0, 2 * np.pi)
            d = np.cos(phi) * a + np.sin(phi) * b
            if d[2] > -0.2 and (distal_towards is None or d @ distal_towards > 0.35):
                break
        dst = np.column_stack([-n, d, np.cross(-n, d)])
        out[i] = dst @ src.T
    return out


def place_candidates(
    hand: GraspHand,
    mesh: trimesh.Trimesh,
    sdf: GridSDF,
    config: GraspConfig,
    rng: np.random.Generator,
    facing: np.ndarray | None = None,
    distal_towards: np.ndarray | None = None,
    kind: GraspType = POWER,
) -> np.ndarray:
    """(K, 4, 4) wrist frames in the object frame, the least penetrating of ``config.candidates``.

    ``facing``: optional (3,) unit direction; only surface points whose outward normal is within
    45 degrees of it are used (the sides of a large object that two hands hold);
    ``distal_towards``: optional (3,) direction the fingers should roughly point along.
    ``kind.placement`` "pinch" places the hand across the object instead (``place_pinches``), "touch" with
    the index pointing down at a point of the top (``place_touches``), "side" as "palm" on a side.
    """
    points, face = trimesh.sample.sample_surface(mesh, config.candidates * 8, seed=int(rng.integers(2**31)))
    normals = mesh.face_normals[face]
    keep = normals[:, 2] > -0.2  # not from below: the object rests on a table
    if facing is not None:
        keep &= normals @ facing > 0.7
    if kind.placement == "side":  # a side to push against
        keep &= np.abs(normals[:, 2]) < np.sin(SIDE_TILT)
    if not keep.any():
        raise ValueError("no surface point of the object faces the requested direction")
    with torch.no_grad():
        local = hand.surface(preshape_angles(hand, kind=kind)[None])[0].double().numpy()
    if kind.placement == "pinch":
        frames = place_pinches(hand, mesh, local, points[keep], normals[keep], config.candidates, rng)
    elif kind.placement == "touch":
        frames = place_touches(hand, local, points[keep], normals[keep], config.candidates, rng)
    else:
        points, normals = points[keep][: config.candidates], normals[keep][: config.candidates]
        rotations = _frames_facing(normals, hand, rng, distal_towards)
        thickness = float(((local[hand.groups.palm] - hand.palm_centre) @ hand.volar).max())
        frames = np.tile(np.eye(4), (len(points), 1, 1))
        frames[:, :3, :3] = rotations
        gap = config.palm_gap if kind.palm_gap is None else kind.palm_gap
        centre = points + normals * (thickness + gap)
        frames[:, :3, 3] = centre - rotations @ hand.palm_centre
    rotations = frames[:, :3, :3]
    world = np.einsum("kij,vj->kvi", rotations, local) + frames[:, None, :3, 3]
    with torch.no_grad():
        sd = sdf(torch.as_tensor(world, dtype=torch.float32))
    penetration = torch.relu(-sd).pow(2).sum(-1).numpy()
    table = np.maximum(mesh.bounds[0, 2] - world[..., 2], 0).sum(-1)
    order = np.argsort(penetration + table, kind="stable")[: config.optimised]
    return frames[order]


SIDE_TILT = np.radians(20.0)  # a pushed side's normal is within this of horizontal
TOUCH_UP = 0.7  # a touched surface point's normal has at least this upward component (the object's top)
TOUCH_DOWN = np.radians(50.0)  # the pointing finger's angle below the horizontal
TOUCH_GAP = 0.004  # m from the index pad's skin to the surface at placement; the optimiser closes it


def place_touches(
    hand: GraspHand, local: np.ndarray, points: np.ndarray, normals: np.ndarray, count: int, rng: np.random.Generator
) -> np.ndarray:
    """(K, 4, 4) wrist frames of a touch: the pre-shaped hand (``local`` (V + 1, 3), wrist frame) with its
    fingers pointing ``TOUCH_DOWN`` below a random horizontal at an upward-facing surface point (``points``,
    ``normals`` (N, 3)), the index pad ``TOUCH_GAP`` off it, the palm facing down and back."""
    up = normals[:, 2] > TOUCH_UP
    if not up.any():
        raise ValueError("no surface point of the object faces up: nothing to touch from above")
    points, normals = points[up][:count], normals[up][:count]
    pad = local[hand.groups.pads[1]].mean(0)  # the index pad's vertex centroid
    src = np.column_stack([hand.volar, hand.distal, np.cross(hand.volar, hand.distal)])
    frames = np.tile(np.eye(4), (len(points), 1, 1))
    for i, n in enumerate(normals):
        phi = rng.uniform(0, 2 * np.pi)
        horizontal = np.array([np.cos(phi), np.sin(phi), 0.0])
        distal = np.cos(TOUCH_DOWN) * horizontal - np.sin(TOUCH_DOWN) * n
        distal /= np.linalg.norm(distal)
        volar = -n - (-n @ distal) * distal
        volar /= np.linalg.norm(volar)
        rotation = np.column_stack([volar, distal, np.cross(volar, distal)]) @ src.T
        frames[i, :3, :3] = rotation
        frames[i, :3, 3] = points[i] + n * (PAD_DEPTH + TOUCH_GAP) - rotation @ pad
    return frames


MAX_APERTURE = 0.06  # m across the object, the widest pinch placed (the pre-shape opens 7 cm)
PAD_DEPTH = 0.005  # m from a pad's vertex centroid out to the skin, plus a 2 mm gap
MIN_ANTIPODAL = 0.7  # -n_a . n_b of a pinch's two surface normals (within ~45 degrees of opposite)


def pinch_axis(hand: GraspHand, local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(V + 1, 3) pre-shaped hand (wrist frame) -> its thumb pad centre (3,) and the unit axis (3,) from it to
    the midpoint of the index and middle pad centres: what a pinch placement lays across the object."""
    thumb = local[hand.groups.pads[0]].mean(0)
    fingers = 0.5 * (local[hand.groups.pads[1]].mean(0) + local[hand.groups.pads[2]].mean(0))
    return thumb, (fingers - thumb) / np.linalg.norm(fingers - thumb)


def place_pinches(
    hand: GraspHand,
    mesh: trimesh.Trimesh,
    local: np.ndarray,
    points: np.ndarray,
    normals: np.ndarray,
    count: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """(K, 4, 4) wrist frames with the thumb pad at a surface point and the index and middle pads across.

    ``local`` (V + 1, 3) is the pre-shaped hand in its wrist frame, ``points`` / ``normals`` (N, 3) surface
    samples. Each point's inward ray gives the opposite surface point; pairs wider than ``MAX_APERTURE`` or
    whose normals are not roughly opposite are left out. The pre-shape's thumb-to-fingers vector is turned
    onto the pair's axis with a random roll about it that keeps the fingers from pointing down; the thumb
    pad sits just off its point and the open index and middle pads beyond the other (the optimiser closes
    them). Up to ``count`` frames; ``ValueError`` when no pair fits.
    """
    origins = points - normals * 1e-4
    hits, rays, tris = mesh.ray.intersects_location(origins, -normals, multiple_hits=True)
    far = np.full(len(points), np.inf)
    opposite = np.full(len(points), -1)
    lengths = np.einsum("ij,ij->i", hits - origins[rays], -normals[rays])
    for ray, tri, length in zip(rays, tris, lengths, strict=True):
        if 1e-3 < length < far[ray]:
            far[ray], opposite[ray] = length, tri
    ok = (far <= MAX_APERTURE) & (opposite >= 0)
    ok[ok] &= -np.einsum("ij,ij->i", normals[ok], mesh.face_normals[opposite[ok]]) > MIN_ANTIPODAL
    if not ok.any():
        raise ValueError(f"no two opposite surface points within {MAX_APERTURE * 100:g} cm for a pinch")
    thumb, axis_hand = pinch_axis(hand, local)
    e2 = hand.distal - (hand.distal @ axis_hand) * axis_hand
    e2 /= np.linalg.norm(e2)
    hand_basis = np.column_stack([axis_hand, e2, np.cross(axis_hand, e2)])
    frames = []
    for i in np.flatnonzero(ok)[:count]:
        a, b = points[i], points[i] - normals[i] * (far[i] + 1e-4)  # thumb's point, fingers' point
        axis = (b - a) / np.linalg.norm(b - a)
        ref = np.cross(axis, [0.0, 0.0, 1.0]) if abs(axis[2]) < 0.95 else np.cross(axis, [1.0, 0.0, 0.0])
        ref /= np.linalg.norm(ref)
        for _ in range(16):  # a roll about the axis whose fingers do not point down
            phi = rng.uniform(0, 2 * np.pi)
            d = np.cos(phi) * ref + np.sin(phi) * np.cross(axis, ref)
            rotation = np.column_stack([axis, d, np.cross(axis, d)]) @ hand_basis.T
            if (rotation @ hand.distal)[2] > -0.2:
                break
        frame = np.eye(4)
        frame[:3, :3] = rotation
        frame[:3, 3] = a + normals[i] * PAD_DEPTH - rotation @ thumb
        frames.append(frame)
    return np.stack(frames)


def _soft_min(x: torch.Tensor, temperature: float = 0.2) -> torch.Tensor:
    """(K, N) -> (K,) ``-T log mean exp(-x / T)``: >= the minimum, and within T ln N of it."""
    return -temperature * (torch.logsumexp(-x / temperature, -1) - np.log(x.shape[-1]))


def optimise(
    hand: GraspHand,
    frames: np.ndarray,
    sdf: GridSDF,
    table_z: float,
    config: GraspConfig,
    start: torch.Tensor | None = None,
    iterations: int | None = None,
    centre_z: float | None = None,
    move_wrist: bool = True,
    kind: GraspType = POWER,
) -> tuple[np.ndarray, np.ndarray]:
    """Optimise K candidates from wrist frames (K, 4, 4): -> frames (K, 4, 4), angles (K, 15, 3).

    ``move_wrist`` False keeps the wrist frames as given (fingers only: a test-time fitter's case);
    ``kind`` sets which pads are pulled onto the surface and which parts are kept off it.
    """
    K = len(frames)
    base_rot = torch.as_tensor(frames[:, :3, :3], dtype=torch.float32)
    base_pos = torch.as_tensor(frames[:, :3, 3], dtype=torch.float32)
    mask = _free_mask()
    angles = (preshape_angles(hand, kind=kind) if start is None else start.float()).expand(K, 15, 3)
    angles = angles.clone().requires_grad_(True)
    shift = torch.zeros(K, 3, requires_grad=True)
    turn = torch.zeros(K, 3, requires_grad=True)
    optimiser = torch.optim.Adam([angles, shift, turn] if move_wrist else [angles], lr=config.learning_rate)
    limits = hand.body.finger_limits[hand.h].float().clone()
    if kind.max_flexion is not None:
        limits[3:, 0, 1] = limits[3:, 0, 1].clamp(max=kind.max_flexion)
    reach_weight = torch.tensor(kind.reach)
    palm_weight = config.palm_weight if kind.palm_reach is None else kind.palm_reach
    kept_clear = [torch.as_tensor(p) for p, c in zip(hand.groups.pads, kind.clear, strict=True) if c]
    if kind.placement == "pinch":  # the placed axis through the object, in the object frame: (K, 3) point, direction
        with torch.no_grad():
            start_local = hand.surface(preshape_angles(hand, kind=kind)[None])[0].double().numpy()
        thumb, axis = (torch.as_tensor(x, dtype=torch.float32) for x in pinch_axis(hand, start_local))
        line_point, line_axis = base_rot @ thumb + base_pos, base_rot @ axis
    pads = [torch.as_tensor(p) for p in hand.groups.pads]
    pad_ids = torch.cat(pads)
    squeeze = (config.squeeze if kind.squeeze is None else kind.squeeze) * 1000.0
    palm = torch.as_tensor(hand.groups.palm)
    for _ in range(config.iterations if iterations is None else iterations):
        optimiser.zero_grad()
        local = hand.surface(angles)  # (K, V, 3)
        rot = roma.rotvec_to_rotmat(turn) @ base_rot
        world = local @ rot.transpose(1, 2) + (base_pos + shift)[:, None]
        sd = sdf(world) * 1000.0  # mm
        allowed = torch.zeros(sd.shape[1])
        allowed[pad_ids] = squeeze
        loss = config.penetration_weight * torch.relu(-sd - allowed).pow(2).sum(-1)
        reach = torch.stack([_soft_min(sd[:, p] + squeeze) for p in pads], -1)
        palm_reach = _soft_min(sd[:, palm].clamp_min(0))
        loss = loss + config.contact_weight * ((reach.pow(2) * reach_weight).sum(-1) + palm_weight * palm_reach.pow(2))
        for p in kept_clear:
            loss = loss + torch.relu(PAD_CLEARANCE * 1000.0 - sd[:, p]).pow(2).mean(-1)
        if kind.palm_contact is False:
            loss = loss + torch.relu(PALM_CLEARANCE * 1000.0 - sd[:, palm]).pow(2).mean(-1)
        if kind.placement == "pinch":  # thumb and index pads stay on the placed axis: opposed across the object
            for p in pads[:2]:
                off = world[:, p].mean(1) - line_point
                off = off - (off * line_axis).sum(-1, keepdim=True) * line_axis
                loss = loss + config.pinch_weight * (off * 1000.0).pow(2).sum(-1)
        if centre_z is not None and config.cage_weight > 0 and kind.cage:
            pad_z = torch.stack([world[:, p, 2].mean(-1) for p in pads], -1) * 1000.0
            high = torch.relu(pad_z - (centre_z - config.cage_margin) * 1000.0)
            loss = loss + config.cage_weight * high.pow(2).sum(-1)
        below = torch.relu(table_z * 1000.0 - world[..., 2] * 1000.0)
        loss = loss + config.table_weight * below.pow(2).mean(-1)
        loss = loss + config.shift_weight * ((shift * 1000.0).pow(2).sum(-1) + (turn * 57.3).pow(2).sum(-1))
        loss.sum().backward()
        angles.grad *= mask
        optimiser.step()
        with torch.no_grad():
            angles.copy_(torch.maximum(torch.minimum(angles, limits[..., 1]), limits[..., 0]))
            spread = angles[:, list(KNUCKLES), 2].clamp(-config.spread_limit, config.spread_limit)
            angles[:, list(KNUCKLES), 2] = spread
            norm = shift.norm(dim=-1, keepdim=True).clamp_min(1e-12)
            shift.mul_(torch.clamp(config.max_wrist_shift / norm, max=1.0))
    with torch.no_grad():
        rot = (roma.rotvec_to_rotmat(turn) @ base_rot).double().numpy()
        out = np.tile(np.eye(4), (K, 1, 1))
        out[:, :3, :3] = rot
        out[:, :3, 3] = (base_pos + shift).double().numpy()
    return out, angles.detach().double().numpy()


def world_surface(hand: GraspHand, frame: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """(4, 4) wrist frame, (15, 3) angles -> (V + 1, 3) closed hand surface in that frame's space."""
    with torch.no_grad():
        local = hand.surface(torch.as_tensor(angles, dtype=torch.float32)[None])[0].double().numpy()
    return local @ frame[:3, :3].T + frame[:3, 3]


def contact_gates(
    hand: GraspHand, candidate: GraspCandidate, distance: MeshDistance, config: GraspConfig
) -> np.ndarray:
    """Fill depth and finger contacts (exact distances); returns the surface (V + 1, 3)."""
    verts = world_surface(hand, candidate.wrist, candidate.angles)
    sd = distance.signed_distance(torch.as_tensor(verts, dtype=torch.float32)).double().numpy()
    candidate.depth = float(max(0.0, -sd.min()))
    candidate.fingers_in_contact = np.array([np.abs(sd[p]).min() <= config.contact_threshold for p in hand.groups.pads])
    candidate.palm_in_contact = bool(np.abs(sd[hand.groups.palm]).min() <= config.contact_threshold)
    return verts
