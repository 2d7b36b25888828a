"""Fingers generated on Anny, mapped back onto the dataset's hands (``map_hands``).

Per frame and hand, each finger of the target model (SMPL-X, MANO topology) is solved so that its joints
and fingertip lie where Anny's do, in the hand's frame and scaled by finger length:

``p*_f = base_f + (L_f / L'_f) R R'^T (p'_f - base'_f)``

(primed: Anny; ``base``: the finger's base joint; ``R``: the hand frame of ``grip.retarget.body.hand_frames``;
``L``: the finger's length, base to tip). The unknowns are the target's anatomical finger angles (flexion,
twist, abduction; both models define them), started at Anny's own angles and kept within the target
model's joint limits. Solved for all frames and fingers at once: Levenberg-Marquardt on each finger's 9
increments with the analytic Jacobian of its joints and tip; where the positions do not see a rotation (a
straight finger's twist about itself) the damping keeps the start's.

Each hand's contact with the object is then measured on the target's own hand mesh (``HandChains``'s
surface), before any correction, so the report can say what the mapping changed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import roma
import torch

from grip.body.base import BodyModel
from grip.data.input_hands import with_fingers
from grip.data.sequence import Sequence
from grip.geometry.distance import MeshDistance
from grip.geometry.rotations import skew
from grip.retarget.body import RetargetError, finger_angles, hand_frames


@dataclass(frozen=True)
class HandMapConfig:
    """The solver: ``iterations`` Levenberg-Marquardt steps per finger, from ``damping`` (relative to the mean
    diagonal, multiplied by 10 on a rejected step and divided by 3 on an accepted one); the pose correctives of
    the tips are recomputed ``corrective_updates`` times and held during each solve. With the object's distance
    (``map_hands(distance=...)``), a last solve keeps each fingertip that touches on Anny (within
    ``contact_threshold``) at Anny's distance to the surface, and pushes out a mapped tip that went inside,
    weighted ``contact_weight``."""

    iterations: int = 12
    damping: float = 1e-3
    corrective_updates: int = 2
    contact_threshold: float = 0.005  # m: an Anny fingertip this close to the object is in contact
    contact_weight: float = 3.0  # of a tip's distance to the surface against a point's position (both metres)


class HandChains:
    """A body's finger chains for one shape: finger joints and fingertip vertices as a function of the fingers.

    ``fixed(rotations, translation)`` poses the whole body once (B, J, 4, 4); ``points(fixed, fingers)`` then
    re-poses only the 2 x 5 three-joint finger chains from their fixed parents, for (B, 2, 15, 3, 3) finger
    rotations, and returns (B, 2, 5, 4, 3): per hand and finger (canonical order thumb .. pinky) the base,
    middle and end joints and the tip vertex. The tip is skinned by linear blending (``pose_feature``, where
    the model has pose correctives, adds them).
    """

    def __init__(self, body: BodyModel, shape: torch.Tensor) -> None:
        self.body = body
        self.rig = body.rig(shape.double())
        self.rig = type(self.rig)(self.rig.parents, self.rig.local.double(), self.rig.bind_inverse.double())
        self.finger = body.finger_joint_index()  # (2, 15): per hand 5 fingers x 3 joints, base first
        chains = self.finger.reshape(2, 5, 3)
        parents = torch.tensor(self.rig.parents)[chains]
        if not (parents[..., 1:] == chains[..., :-1]).all():
            raise ValueError(f"{body.name}: finger joints are not chains of three")
        self._parent = parents[..., 0]  # (2, 5): the joint each chain hangs from (not a finger joint)
        self._local = self.rig.local[chains]  # (2, 5, 3, 4, 4)
        tips = body.skinned_points(shape, np.concatenate([h.fingertip_vertices for h in body.hands]))
        used = sorted(set(tips.joint_index[tips.weight > 0].tolist()))
        finger = self.finger.reshape(-1).tolist()
        self._tip_fixed = [j for j in used if j not in finger]  # joints the tips hang on: fixed ones, then fingers
        self._tip_finger = [finger.index(j) for j in used if j in finger]
        order = self._tip_fixed + [finger[k] for k in self._tip_finger]
        self.tips = tips.remap({j: k for k, j in enumerate(order)})
        self._tip_bind = self.rig.bind_inverse[order]

    def fixed(self, rotations: torch.Tensor, translation: torch.Tensor) -> torch.Tensor:
        return self.rig.forward(rotations.double(), translation.double())

    def points(
        self, fixed: torch.Tensor, fingers: torch.Tensor, corrective: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """-> ((B, 2, 5, 4, 3) points, (B, 2, 5, 3, 3, 3) world rotations of the finger joints' frames).

        ``corrective``: (B, 10, 3) rest offsets of the tips from the pose correctives (``corrective()``).
        """
        batch = fixed.shape[0]
        parent = fixed[:, self._parent]  # (B, 2, 5, 4, 4)
        fingers = fingers.reshape(batch, 2, 5, 3, 3, 3).double()
        frames = []
        for k in range(3):
            move = self._local[:, :, k].expand(batch, -1, -1, -1, -1).clone()
            move[..., :3, :3] = self._local[:, :, k, :3, :3] @ fingers[:, :, :, k]
            parent = parent @ move
            frames.append(parent)
        chain = torch.stack(frames, dim=3)  # (B, 2, 5, 3, 4, 4)
        used = torch.cat([fixed[:, self._tip_fixed], chain.reshape(batch, 30, 4, 4)[:, self._tip_finger]], dim=1)
        transforms = (used @ self._tip_bind)[..., :3, :]
        blended = self.tips.dense_weights(len(self._tip_bind)).double() @ transforms.reshape(batch, -1, 12)
        blended = blended.reshape(batch, -1, 3, 4)
        rest = self.tips.rest.double()[None] if corrective is None else self.tips.rest.double()[None] + corrective
        tips = ((blended[..., :3] @ rest[..., None])[..., 0] + blended[..., 3]).reshape(batch, 2, 5, 1, 3)
        return torch.cat([chain[..., :3, 3], tips], dim=3), chain[..., :3, :3]

    def corrective(self, pose_feature: torch.Tensor | None) -> torch.Tensor | None:
        """(B, P) pose feature of the whole body -> (B, 10, 3) the tips' rest offsets (None without correctives)."""
        if self.tips.posedirs is None or pose_feature is None:
            return None
        return (self.tips.posedirs.double() @ pose_feature.double()[:, None, :, None])[..., 0]


@dataclass
class HandMap:
    """The mapped sequence and the mapping's error.

    Attributes:
        sequence: the target-model sequence with the mapped fingers.
        fingertip_error_mm: (2,) mean distance of the tips to their targets per hand (left, right), mm.
        joint_error_mm: (2,) the same for the fingers' middle and end joints.
        fingertip_error_max_mm: over frames, hands and fingers.
        outside_limits_share: (2,) share of Anny's finger joint angles outside the target's anatomical limits
            (the mapped fingers stay inside: those fingers cannot reach their targets).
        contact_correction: with the object's distance, what the contact-aware last solve did: the share of
            fingertips it held to the surface, their mean distance error before and after (mm, over those
            tips), and how far it moved the tips (mm; it also lets the position terms converge further); None
            without.
        seconds: the solve's time.
    """

    sequence: Sequence
    fingertip_error_mm: np.ndarray
    joint_error_mm: np.ndarray
    fingertip_error_max_mm: float
    outside_limits_share: np.ndarray
    seconds: float
    contact_correction: dict | None = None

    def summary(self) -> dict:
        return {
            "fingertip_error_mm": [round(float(v), 3) for v in self.fingertip_error_mm],
            "joint_error_mm": [round(float(v), 3) for v in self.joint_error_mm],
            "fingertip_error_max_mm": round(self.fingertip_error_max_mm, 3),
            "outside_limits_share": [round(float(v), 4) for v in self.outside_limits_share],
            "contact_correction": self.contact_correction,
            "frames": self.sequence.n_frames,
            "seconds": round(self.seconds, 3),
        }


def _finger_targets(anny_points: torch.Tensor, target_points: torch.Tensor, rotate: torch.Tensor) -> torch.Tensor:
    """(T, 2, 5, 4, 3) Anny's points, the target's points at its start (bases used), (T, 2, 3, 3) R R'^T
    -> (T, 2, 5, 4, 3) where the target's points should be."""
    anny_base, base = anny_points[..., :1, :], target_points[..., :1, :]
    scale = _finger_length(target_points) / _finger_length(anny_points)  # (T, 2, 5, 1, 1)
    relative = (anny_points - anny_base) * scale
    return base + torch.einsum("thij,thfpj->thfpi", rotate, relative)


def _finger_length(points: torch.Tensor) -> torch.Tensor:
    """(..., 5, 4, 3) -> (..., 5, 1, 1) base-to-tip length along the chain."""
    return (points[..., 1:, :] - points[..., :-1, :]).norm(dim=-1).sum(-1)[..., None, None]


# which of a finger's joints (base, middle, end) move each fitted point (middle joint, end joint, tip)
_BELOW = torch.tensor([[1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [1.0, 1.0, 1.0]], dtype=torch.float64)


def _finger_jacobian(points: torch.Tensor, rotations: torch.Tensor) -> torch.Tensor:
    """(B, 2, 5, 4, 3) points, (B, 2, 5, 3, 3, 3) joint frames -> (B, 2, 5, 9, 9) d(points 1..3) / d(increments).

    A joint's increment ``delta`` (in its own frame: ``D <- D exp(delta)``) turns a point ``x`` below it about
    the joint: ``dx = -[x - p_k]_x W_k delta``. The tip is taken as rigid with the end joint (its skinning
    blends in the middle joint a little: only the step is approximate, the cost is exact).
    """
    joints = points[..., :3, :]  # (B, 2, 5, 3, 3): base, middle, end
    moved = points[..., 1:, :]  # (B, 2, 5, 3, 3): middle, end, tip
    lever = moved[..., :, None, :] - joints[..., None, :, :]  # (B, 2, 5, 3 points, 3 joints, 3)
    block = -skew(lever) @ rotations[..., None, :, :, :]  # (B, 2, 5, 3, 3, 3, 3)
    block = block * _BELOW[:, :, None, None]
    return block.permute(0, 1, 2, 3, 5, 4, 6).reshape(*points.shape[:3], 9, 9)


@dataclass
class _TipContact:
    """The contact term of the last solve: per frame, hand and finger, the fingertip's target distance to the
    object (m) where ``active``; the object's pose (T, 3, 3), (T, 3) and its distance structure."""

    distance: MeshDistance
    rotation: torch.Tensor
    transl: torch.Tensor
    target: torch.Tensor  # (T, 2, 5)
    active: torch.Tensor  # (T, 2, 5) bool
    weight: float

    def signed(self, tips: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return _tip_distances(self.distance, self.rotation, self.transl, tips)


def _tip_distances(
    distance: MeshDistance, rotation: torch.Tensor, transl: torch.Tensor, tips: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """(T, 2, 5, 3) world tips -> (T, 2, 5) signed distances to the object posed by (T, 3, 3), (T, 3), and
    (T, 2, 5, 3) world gradients (central differences of 1 mm on the distance grid)."""
    local = torch.einsum("tji,thfj->thfi", rotation, tips - transl[:, None, None])
    step = 1e-3
    offsets = torch.cat([torch.zeros(1, 3), step * torch.eye(3), -step * torch.eye(3)]).double()
    values = distance.signed_distance((local[..., None, :] + offsets).float()).double()  # (T, 2, 5, 7)
    gradient = (values[..., 1:4] - values[..., 4:7]) / (2 * step)
    return values[..., 0], torch.einsum("tij,thfj->thfi", rotation, gradient)


def _solve_fingers(
    body: BodyModel,
    chains: HandChains,
    fixed: torch.Tensor,
    fingers: torch.Tensor,
    targets: torch.Tensor,
    corrective: torch.Tensor | None,
    config: HandMapConfig,
    contact: _TipContact | None = None,
) -> torch.Tensor:
    """LM on every finger of every frame at once; each step is clamped into the model's anatomical limits.
    (B, 2, 15, 3, 3) -> (B, 2, 15, 3, 3). ``contact`` adds each active fingertip's distance to the object."""

    def clamped(rotations: torch.Tensor) -> torch.Tensor:
        angles = torch.as_tensor(finger_angles(body, roma.rotmat_to_rotvec(rotations).numpy()))
        return body.fingers_from_angles(body.clamp_finger_angles(angles)).double()

    def contact_residual(points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, 2, 5) weighted distance residual of the tips, (B, 2, 5, 3) its world gradient (zero if off)."""
        signed, gradient = contact.signed(points[..., 3, :])
        on = contact.active.double() * contact.weight
        return on * (signed - contact.target), on[..., None] * gradient

    def cost(points: torch.Tensor) -> torch.Tensor:
        position = ((points[..., 1:, :] - targets[..., 1:, :]) ** 2).sum((-1, -2))  # (B, 2, 5)
        return position if contact is None else position + contact_residual(points)[0] ** 2

    fingers = fingers.double()
    points, frames = chains.points(fixed, fingers, corrective)
    current = cost(points)
    damping = torch.full_like(current, config.damping)
    eye = torch.eye(9, dtype=torch.float64)
    for _ in range(config.iterations):
        jac = _finger_jacobian(points, frames)
        residual = (points[..., 1:, :] - targets[..., 1:, :]).reshape(*current.shape, 9)
        if contact is not None:  # one more row: the tip's distance, through the tip's rows of the Jacobian
            value, direction = contact_residual(points)
            row = direction[..., None, :] @ jac[..., 6:9, :]  # (B, 2, 5, 1, 9)
            jac, residual = torch.cat([jac, row], dim=-2), torch.cat([residual, value[..., None]], dim=-1)
        gradient = jac.transpose(-1, -2) @ residual[..., None]
        normal = jac.transpose(-1, -2) @ jac
        scale = normal.diagonal(dim1=-2, dim2=-1).mean(-1).clamp_min(1e-12)
        step = torch.linalg.solve(normal + (damping * scale)[..., None, None] * eye, -gradient)
        delta = step[..., 0].reshape(*current.shape, 3, 3)  # (B, 2, 5, joint, 3)
        turned = fingers.reshape(*current.shape, 3, 3, 3) @ roma.rotvec_to_rotmat(delta)
        trial = clamped(turned.reshape(fingers.shape))
        trial_points, trial_frames = chains.points(fixed, trial, corrective)
        trial_cost = cost(trial_points)
        better = trial_cost < current
        keep = better[..., None, None, None].expand(*current.shape, 3, 3, 3).reshape(*fingers.shape[:2], 15, 3, 3)
        fingers = torch.where(keep, trial, fingers)
        points = torch.where(better[..., None, None], trial_points, points)
        frames = torch.where(better[..., None, None, None], trial_frames, frames)
        current = torch.where(better, trial_cost, current)
        damping = torch.where(better, damping / 3.0, damping * 10.0)
    return fingers


def _tip_contact(
    distance: MeshDistance, source: Sequence, anny_points: torch.Tensor, mapped: torch.Tensor, config: HandMapConfig
) -> _TipContact:
    """The contact term: tips touching on Anny keep Anny's distance; mapped tips inside the object go to the
    surface (or Anny's distance, if that is larger)."""
    rotation = torch.as_tensor(source.object_rotation, dtype=torch.float64)
    transl = torch.as_tensor(source.object_transl, dtype=torch.float64)
    theirs, _ = _tip_distances(distance, rotation, transl, anny_points[..., 3, :])
    ours, _ = _tip_distances(distance, rotation, transl, mapped[..., 3, :])
    active = (theirs < config.contact_threshold) | (ours < 0.0)
    return _TipContact(distance, rotation, transl, theirs.clamp_min(0.0), active, config.contact_weight)


def _contact_error(contact: _TipContact, points: torch.Tensor) -> float | None:
    """Mean |tip distance - target| over the active tips, mm (None when no tip is active)."""
    if not bool(contact.active.any()):
        return None
    signed, _ = contact.signed(points[..., 3, :])
    return round(float((signed - contact.target).abs()[contact.active].mean()) * 1000.0, 3)


def _frame_change(anny: BodyModel, anny_fixed: torch.Tensor, body: BodyModel, fixed: torch.Tensor) -> torch.Tensor:
    """(T, 2, 3, 3) ``R R'^T``: from Anny's hand frames to the target's (``hand_frames`` of the posed joints)."""
    theirs = hand_frames(anny, anny_fixed[..., :3, 3].numpy())[..., :3, :3]
    ours = hand_frames(body, fixed[..., :3, 3].numpy())[..., :3, :3]
    return torch.as_tensor(ours @ np.swapaxes(theirs, -1, -2), dtype=torch.float64)


def map_hands(
    generated: Sequence,
    anny: BodyModel,
    source: Sequence,
    body: BodyModel,
    config: HandMapConfig | None = None,
    distance: MeshDistance | None = None,
) -> HandMap:
    """``source`` (on ``body``) with the fingers of ``generated`` (its retargeted Anny sequence, hands generated).

    The arms, wrists and everything else stay the source's; only the 30 finger joints change. ``distance``:
    the object's (``grip.mesh.cleaned.distance_for_mesh``), for the contact-aware last solve.
    """
    config = config or HandMapConfig()
    if generated.n_frames != source.n_frames:
        raise RetargetError(
            f"sequence {source.sequence_id}: {generated.n_frames} frames on Anny but {source.n_frames} in the source"
        )
    start = time.perf_counter()
    dtype = torch.float64
    anny_chains = HandChains(anny, torch.as_tensor(generated.shape, dtype=anny.dtype))
    anny_rot = generated.joint_rotations(dtype)
    anny_fixed = anny_chains.fixed(anny_rot, torch.as_tensor(generated.root_transl, dtype=dtype))
    anny_points = anny_chains.points(anny_fixed, anny.get_fingers(anny_rot))[0]
    chains = HandChains(body, torch.as_tensor(source.shape, dtype=body.dtype))
    source_rot = source.joint_rotations(dtype)
    fixed = chains.fixed(source_rot, torch.as_tensor(source.root_transl, dtype=dtype))
    rotate = _frame_change(anny, anny_fixed, body, fixed)
    targets = _finger_targets(anny_points, chains.points(fixed, body.get_fingers(source_rot))[0], rotate)

    anny_angles = finger_angles(anny, roma.rotmat_to_rotvec(anny.get_fingers(anny_rot)).numpy())
    limits = body.finger_limits.to(dtype)
    start_angles = torch.as_tensor(anny_angles, dtype=dtype)
    outside = (start_angles < limits[..., 0] - 1e-3) | (start_angles > limits[..., 1] + 1e-3)  # (T, 2, 15, 3)
    fingers = body.fingers_from_angles(body.clamp_finger_angles(start_angles))
    for _ in range(config.corrective_updates):
        corrective = chains.corrective(body.pose_feature(body.set_fingers(source_rot, fingers)))
        fingers = _solve_fingers(body, chains, fixed, fingers, targets, corrective, config)
    corrective = chains.corrective(body.pose_feature(body.set_fingers(source_rot, fingers)))
    mapped_points = chains.points(fixed, fingers, corrective)[0]
    correction = None
    if distance is not None:
        contact = _tip_contact(distance, source, anny_points, mapped_points, config)
        before = _contact_error(contact, mapped_points)
        if bool(contact.active.any()):  # else nothing to hold: the mapping stays as it is
            fingers = _solve_fingers(body, chains, fixed, fingers, targets, corrective, config, contact)
        corrected = chains.points(fixed, fingers, corrective)[0]
        moved = (corrected[..., 3, :] - mapped_points[..., 3, :]).norm(dim=-1) * 1000.0
        correction = {
            "active_tips_share": round(float(contact.active.double().mean()), 4),
            "tip_distance_error_mm_before": before,
            "tip_distance_error_mm_after": _contact_error(contact, corrected),
            "tip_moved_mm_mean": round(float(moved.mean()), 3),
            "tip_moved_mm_max": round(float(moved.max()), 3),
        }
        mapped_points = corrected
    distance_mm = (mapped_points - targets).norm(dim=-1) * 1000.0  # (T, 2, 5, 4) mm
    rotvec = roma.rotmat_to_rotvec(fingers).numpy()
    mapped = with_fingers(source, body, rotvec.astype(np.float32), {})
    kept = {k: v for k, v in source.provenance.items() if k != "created_utc"}
    mapped.provenance = kept | {k: v for k, v in generated.provenance.items() if k.startswith("stage_") or k == "hands"}
    return HandMap(
        sequence=mapped,
        fingertip_error_mm=distance_mm[..., 3].mean(dim=(0, 2)).numpy(),
        joint_error_mm=distance_mm[..., 1:3].mean(dim=(0, 2, 3)).numpy(),
        fingertip_error_max_mm=float(distance_mm[..., 3].max()),
        contact_correction=correction,
        outside_limits_share=outside.double().mean(dim=(0, 2, 3)).numpy(),
        seconds=time.perf_counter() - start,
    )
