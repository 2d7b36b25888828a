"""The body's mirror image: the left-right reflection of a pose, as the model's own parameters.

A body model whose rest mesh is symmetric about its sagittal plane x = 0 (Anny exactly; the plane
``S = diag(-1, 1, 1)`` of the model's own frame) has, for every pose, a mirror pose whose mesh is the
reflection of the first: joint c's rotation goes to its partner p(c) (``.L`` <-> ``.R``; itself on the
midline) as ``R'_{p(c)} = K_c^T R_c K_c``, with ``K_c = O_c^T S O_{p(c)}`` from the rest frames' world
orientations O (a reflection, det -1; ``diag(-1, 1, 1)`` on Anny's hands). Vertex v goes to
``vertex_partner[v]``; the left hand's sensor samples are the mirror images of the right's, index for
index (checked at construction).

What mirrors depends on the rest geometry only, so ``body_mirror(body)`` builds it once at the default
shape and checks that the rest mesh and rig are symmetric (``MirrorError`` otherwise).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import torch
from scipy.spatial import cKDTree

from grip.body.base import BodyModel

REFLECTION = np.diag([-1.0, 1.0, 1.0])  # S: the sagittal plane x = 0 of the model's frame
SYMMETRY_TOLERANCE = 2e-3  # m: the largest rest mismatch accepted (Anny, default shape: 0.41 mm mesh, 1.25 mm neck03)


class MirrorError(ValueError):
    """The body model's rest pose is not left-right symmetric, so poses cannot be mirrored."""


@dataclass(frozen=True)
class BodyMirror:
    """The left-right reflection of one body model (module docstring).

    Attributes:
        joint_partner: (J,) the joint each joint maps to (itself on the midline).
        joint_reflection: (J, 3, 3) K_c, float64: ``R'_{p(c)} = K_c^T R_c K_c``.
        vertex_partner: (V,) the vertex each rest vertex maps to.
        root_offset: (3,) the root translation's correction: ``t' = S t + root_offset``.
    """

    joint_partner: np.ndarray
    joint_reflection: np.ndarray
    vertex_partner: np.ndarray
    root_offset: np.ndarray

    def rotations(self, rotations: torch.Tensor) -> torch.Tensor:
        """(..., J, 3, 3) rotation parameters -> those of the mirror pose (same shape)."""
        k = torch.as_tensor(self.joint_reflection, dtype=rotations.dtype, device=rotations.device)
        mirrored = k.transpose(-1, -2) @ rotations @ k
        out = torch.empty_like(mirrored)
        out[..., torch.as_tensor(self.joint_partner), :, :] = mirrored
        return out

    def translation(self, translation: torch.Tensor) -> torch.Tensor:
        """(..., 3) root translations -> those of the mirror pose."""
        s = torch.as_tensor(REFLECTION, dtype=translation.dtype, device=translation.device)
        return translation @ s + torch.as_tensor(self.root_offset, dtype=translation.dtype)

    def finger_reflection(self, body: BodyModel) -> np.ndarray:
        """(2, 15, 3, 3) K of each hand's finger joints (order ``HANDS``)."""
        return self.joint_reflection[np.stack([h.finger_joints for h in body.hands])]


@lru_cache(maxsize=8)
def body_mirror(body: BodyModel) -> BodyMirror:
    """The mirror of ``body`` (cached per model object); ``MirrorError`` when its rest pose is not symmetric."""
    shape = body.default_shape()
    rest = body.forward(shape, body.identity_rotations(1), torch.zeros(1, 3, dtype=body.dtype))
    vertices = rest.vertices[0].double().cpu().numpy()
    distance, vertex_partner = cKDTree(vertices).query(vertices @ REFLECTION)
    if distance.max() > SYMMETRY_TOLERANCE:
        raise MirrorError(
            f"body model {body.name!r}: its rest mesh is not symmetric about x = 0 "
            f"(a vertex's mirror image is {1000 * distance.max():.2f} mm from any vertex)"
        )
    rig = body.rig(shape)
    frames = rig.forward(body.identity_rotations(1), torch.zeros(1, 3, dtype=body.dtype))[0].double().cpu().numpy()
    positions, orientations = frames[:, :3, 3], frames[:, :3, :3]
    joint_partner = np.array([_partner_joint(body.joint_names, name) for name in body.joint_names])
    gap = np.linalg.norm(positions[joint_partner] - positions @ REFLECTION, axis=1)
    if gap.max() > SYMMETRY_TOLERANCE:
        worst = body.joint_names[int(gap.argmax())]
        raise MirrorError(
            f"body model {body.name!r}: its rest joints are not symmetric about x = 0 "
            f"({worst!r} is {1000 * gap.max():.2f} mm from its partner's mirror image)"
        )
    reflection = np.transpose(orientations, (0, 2, 1)) @ REFLECTION @ orientations[joint_partner]
    root_local = rig.local[0, :3, 3].double().cpu().numpy()
    mirror = BodyMirror(joint_partner, reflection, vertex_partner, REFLECTION @ root_local - root_local)
    _check_hands(body, mirror)
    return mirror


SIDE_TOKENS = ((".L", ".R"), ("left_", "right_"))  # Anny's suffixes, SMPL-X's prefixes


def _partner_joint(names: list[str], name: str) -> int:
    """The index of the joint named as ``name``'s other side (``wrist.L`` <-> ``wrist.R``, ``left_wrist``
    <-> ``right_wrist``), or of ``name`` itself when no side is in the name."""
    for left, right in SIDE_TOKENS:
        for this, other in ((left, right), (right, left)):
            start = name.startswith(this) and this.endswith("_")
            if start or name.endswith(this):
                partner = other + name[len(this) :] if start else name[: -len(this)] + other
                if partner in names:
                    return names.index(partner)
    return names.index(name)


def _check_hands(body: BodyModel, mirror: BodyMirror) -> None:
    """MirrorError unless each hand's joints, samples and surface are the other's mirror images, index for index."""
    left, right = body.hands
    pairs = {
        "finger joints": (mirror.joint_partner[right.finger_joints], left.finger_joints),
        "wrist": (mirror.joint_partner[[right.wrist]], [left.wrist]),
        "sensor samples": (mirror.vertex_partner[right.sample_vertices], left.sample_vertices),
        "surface": (mirror.vertex_partner[right.surface_vertices], left.surface_vertices),
    }
    for name, (mapped, expected) in pairs.items():
        if not np.array_equal(mapped, expected):
            raise MirrorError(f"body model {body.name!r}: the right hand's {name} do not mirror the left's")
