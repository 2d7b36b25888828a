"""Use motions: what the carried part of a sequence does with the object besides lifting and tilting it.

A job may ask for one (``SynthConfig.use_motions``: kind -> share of the jobs). It replaces the object's
poses at the ``lifted`` and ``tilted`` keys (``grip.synth.motion``); the grasp, the gates and the rest of
the timeline stay as they are. Kinds:

- ``pour``: lifted in front of the body, then tipped by ``MotionConfig.pour_angle`` about a horizontal
  axis through the (first) grasping wrist, so the object's top tips towards the body's midline (one
  hand) or away from the body (two hands). The axis is the object's own: of its principal axes (its
  vertices' inertia in the placed pose) the horizontal one closest to the ideal axis, so a box tips over
  one of its edges and a bottle about any horizontal line;
- ``turn``: carried level while the object turns in the hand in ``MotionConfig.turn_steps`` small steps of
  ``turn_step`` about its own vertical axis through its centre (``turn_wrists``), the fingers refitted to
  the turned object at each step (``UseRequest.refit``) and sliding between them; an object put down
  turned about its vertical still rests flat. One-handed jobs;
- ``pass``: held out at a point in front of the chest (``MotionConfig.pass_reach`` from the pelvis,
  ``pass_height`` above the table), as when handing it to someone, then put back down;
- ``place``: put down somewhere else: ``place_distance`` across the table, away from the body or
  sideways, turned by up to ``place_turn`` about its vertical through its centre (set in place);
- ``regrasp``: carried and put down, then taken up again with another grasp of the library from where it
  rests, carried and put down (``grip.synth.motion._regrasp``: two compositions joined);
- ``inspect``: lifted to ``MotionConfig.inspect_height`` above the table, its near side
  ``inspect_distance`` in front of the pelvis, then turned by ``inspect_angle`` to see another side: about
  the forearm through the wrist (one hand), tipped towards or away from the face about the across-body
  axis through its centre by ``TWO_HAND_SHARE`` of the angle (two hands).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import roma
import torch

USE_MOTIONS = ("pour", "inspect", "turn", "pass", "place", "regrasp")
TWO_HAND_SHARE = 0.6  # of the inspection's angle, tipping an object held with both hands


@dataclass(frozen=True)
class UseRequest:
    """A job's use motion (``kind``) and the generator its details are drawn from (its own); a ``turn`` also
    needs ``refit(side, wrist (4, 4) object frame, angles (15, 3)) -> angles or None``, the fingers refitted to
    the object with the wrist fixed (``grip.synth.library.GraspSource.refit``)."""

    kind: str
    rng: np.random.Generator
    refit: Callable[[str, np.ndarray, np.ndarray], np.ndarray | None] | None = None
    second: dict | None = None  # a regrasp's second grasp set: side -> GraspCandidate (same hands)


def axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """(3, 3) rotation by ``angle`` about ``axis`` (any length)."""
    return roma.rotvec_to_rotmat(torch.as_tensor(axis / np.linalg.norm(axis) * angle)).numpy()


def about(pose: np.ndarray, rotation: np.ndarray, pivot: np.ndarray) -> np.ndarray:
    """(4, 4) ``pose`` turned by the world ``rotation`` (3, 3) about the world point ``pivot``."""
    out = pose.copy()
    out[:3, :3] = rotation @ pose[:3, :3]
    out[:3, 3] = rotation @ (pose[:3, 3] - pivot) + pivot
    return out


def centre_of(pose: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """(3,) the centre of ``vertices`` (V, 3, object frame: their mean) with the object at ``pose`` (4, 4)."""
    return pose[:3, :3] @ vertices.mean(0) + pose[:3, 3]


def shape_axis(vertices: np.ndarray, pose: np.ndarray, wanted: np.ndarray) -> np.ndarray:
    """The horizontal unit axis among the principal axes of ``vertices`` (V, 3, object frame) placed at ``pose``
    that is closest to the horizontal ``wanted`` (sign included); ``wanted`` itself when no principal axis
    is within 30 degrees of horizontal."""
    world = vertices @ pose[:3, :3].T
    centred = world - world.mean(0)
    _, axes = np.linalg.eigh(centred.T @ centred)  # columns
    best, score = wanted, -1.0
    for axis in axes.T:
        flat = np.array([axis[0], axis[1], 0.0])
        if np.linalg.norm(flat) < np.cos(np.radians(30.0)):
            continue
        flat /= np.linalg.norm(flat)
        flat = flat if flat @ wanted >= 0 else -flat
        if flat @ wanted > score:
            best, score = flat, float(flat @ wanted)
    return best


def pour_poses(
    place: np.ndarray, wrist: np.ndarray, vertices: np.ndarray, sides: list[str], lift: float, angle: float
) -> tuple[np.ndarray, np.ndarray]:
    """(lifted, tilted) object poses of a pour: ``place`` (4, 4) raised by ``lift`` m and moved half-way to the
    midline, then tipped by ``angle`` about the object's own horizontal axis through the grasping wrist
    (``wrist``: the first hand's (4, 4) grasp in the object frame)."""
    lifted = place.copy()
    lifted[:3, 3] += [-0.5 * place[0, 3], 0.0, lift]
    if len(sides) == 1:
        towards = np.array([-1.0 if sides[0] == "left" else 1.0, 0.0, 0.0])  # the midline, from that hand's side
    else:
        towards = np.array([0.0, -1.0, 0.0])  # away from the body
    axis = shape_axis(vertices, lifted, np.cross([0.0, 0.0, 1.0], towards))
    pivot = (lifted @ wrist)[:3, 3]
    return lifted, about(lifted, axis_rotation(axis, angle), pivot)


def inspect_poses(
    place: np.ndarray,
    wrist: np.ndarray,
    distal: np.ndarray,
    vertices: np.ndarray,
    sides: list[str],
    table: float,
    height: float,
    distance: float,
    angle: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(lifted, tilted) object poses of an inspection: the centre of ``vertices`` (V, 3, object frame) brought
    ``height`` m above the ``table`` top, a third of the way from its side to the midline, with its near side
    ``distance`` m in front of the pelvis; then turned by ``angle``: about the hand's ``distal`` axis (hand
    frame) through the wrist with one hand, tipped about the across-body axis through the centre with two
    (by ``TWO_HAND_SHARE`` of it: both arms follow)."""
    near = float(((vertices - vertices.mean(0)) @ place[:3, :3].T)[:, 1].max())  # how far it reaches to the body
    lifted = place.copy()
    target = np.array([place[0, 3] * 2.0 / 3.0, -(distance + near), table + height])
    lifted[:3, 3] += target - centre_of(place, vertices)
    if len(sides) == 1:
        grasp = lifted @ wrist
        axis = grasp[:3, :3] @ distal
        return lifted, about(lifted, axis_rotation(axis, angle), grasp[:3, 3])
    tip = axis_rotation(np.array([1.0, 0.0, 0.0]), TWO_HAND_SHARE * angle)
    return lifted, about(lifted, tip, centre_of(lifted, vertices))


def turn_wrists(vertices: np.ndarray, wrist: np.ndarray, step: float, steps: int) -> list[np.ndarray]:
    """The grasp's wrist (4, 4, object frame) after each of ``steps`` turns of the object by ``step`` rad about
    its own z axis through the centre of ``vertices`` (V, 3): [(4, 4)] * (steps + 1), the grasp first."""
    centre = vertices.mean(0)
    out = [wrist]
    for k in range(1, steps + 1):
        turned = about(np.eye(4), axis_rotation(np.array([0.0, 0.0, 1.0]), k * step), centre)
        out.append(np.linalg.inv(turned) @ wrist)  # the hand, seen from the turned object
    return out


def pass_pose(place: np.ndarray, vertices: np.ndarray, table: float, height: float, reach: float) -> np.ndarray:
    """(4, 4) ``place`` moved so the centre of ``vertices`` (V, 3, object frame) is ``reach`` m in front of the
    pelvis, ``height`` m above the ``table`` top and a quarter of the way from the midline to where it was."""
    centre = centre_of(place, vertices)
    out = place.copy()
    out[:3, 3] += np.array([0.25 * centre[0], -reach, table + height]) - centre
    return out


def placed_pose(place: np.ndarray, vertices: np.ndarray, distance: float, heading: float, turn: float) -> np.ndarray:
    """(4, 4) ``place`` moved ``distance`` m along the table in the direction ``heading`` (rad about the vertical,
    from +x) and turned by ``turn`` about its vertical through the centre of ``vertices`` (V, 3)."""
    out = place.copy()
    if turn:
        out = about(place, axis_rotation(np.array([0.0, 0.0, 1.0]), turn), centre_of(place, vertices))
    out[:3, 3] += distance * np.array([np.cos(heading), np.sin(heading), 0.0])
    return out
