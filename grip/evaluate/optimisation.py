"""The optimisation baseline (TOCH-like): fit the fingers to the object at test time, no learned prior.

Per hand, the contact windows are found from the input alone: frames where the body's mean hand
comes within ``reach`` of the object (``min_window`` frames or more in a row). In each window the
fingers are fitted at key frames ``stride`` apart (and the last), with the wrist held where the
input puts it, by the grasp optimiser of the synthetic engine (``grip.synth.grasp.optimise``:
penetration of every hand-surface vertex, a soft minimum of each finger pad's distance, the palm;
Adam over the anatomical finger angles, clamped to the body model's limits); each key starts from
the previous key's fit (``refit_iterations``), which keeps the fits temporally coherent. Frames
between keys are slerped; each window is eased in from and out to the mean hand over ``blend``
frames (minimum-jerk weights). Outside the windows the hand is the mean hand.

It is the kind of method TOCH and optimisation-based hand fitters stand for: slow (an optimisation
per contact window), and with no prior beyond the joint limits.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import pairwise

import numpy as np
import roma
import torch

from grip.body.base import HANDS, BodyModel
from grip.data.posing import HandPosing, signed_distances
from grip.data.sequence import Sequence
from grip.geometry.distance import MeshDistance
from grip.geometry.grid_sdf import GridSDF
from grip.geometry.trajectory import min_jerk
from grip.synth.grasp import GraspConfig, optimise
from grip.synth.hand import GraspHand

NO_TABLE = -1e3  # metres: the table term of the optimiser never fires (a dataset has no known table)


@dataclass(frozen=True)
class FitterConfig:
    """Contact windows and the optimisation (``grasp``: the synth optimiser's settings, no cage: gravity
    is not known in the object's frame here)."""

    reach: float = 0.02
    min_window: int = 5
    stride: int = 3
    refit_iterations: int = 60
    blend: int = 6
    grasp: GraspConfig = field(default_factory=lambda: GraspConfig(cage_weight=0.0))


def contact_windows(near: np.ndarray, min_window: int) -> list[tuple[int, int]]:
    """(T,) bool -> [(start, stop)) runs of True at least ``min_window`` long."""
    edges = np.flatnonzero(np.diff(np.r_[0, near.astype(np.int8), 0]))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True) if b - a >= min_window]


class GraspFitter:
    """A ``Predictor`` (sequence, distance) -> (T, 2, 15, 3, 3) finger rotations, fitted per contact window."""

    def __init__(self, body: BodyModel, config: FitterConfig | None = None) -> None:
        self.body, self.config = body, config or FitterConfig()
        self.mean = body.mean_hand().double().numpy()  # (2, 15, 3, 3)
        self.windows_fitted = self.keys_fitted = 0

    def __call__(self, seq: Sequence, distance: MeshDistance) -> np.ndarray:
        config = self.config
        fingers = np.broadcast_to(self.mean, (seq.n_frames, 2, 15, 3, 3)).copy()
        posing = HandPosing(self.body, seq.shape)
        posed = posing(seq, fingers)
        sd = signed_distances(distance, seq, posed.surfaces).min(axis=-1)  # (T, 2)
        wrists = self._wrist_frames(posing, seq)  # (T, 2, 4, 4)
        sdf = GridSDF(distance)
        for h, side in enumerate(HANDS):
            windows = contact_windows(sd[:, h] <= config.reach, config.min_window)
            if not windows:
                continue
            hand = GraspHand(self.body, torch.as_tensor(seq.shape), side)
            for start, stop in windows:
                keys = sorted({*range(start, stop, config.stride), stop - 1})
                fits, angles = [], None
                for key in keys:
                    rotations, angles = self._fit(hand, sdf, self._in_object_frame(wrists[key, h], seq, key), angles)
                    fits.append(rotations)
                self._fill(fingers[:, h], keys, np.stack(fits))
                self._ease(fingers[:, h], fits[0], fits[-1], start, stop)
                self.windows_fitted += 1
                self.keys_fitted += len(keys)
        return fingers

    def _wrist_frames(self, posing: HandPosing, seq: Sequence) -> np.ndarray:
        rot = seq.joint_rotations(torch.float64).to(self.body.dtype)
        transl = torch.as_tensor(seq.root_transl, dtype=self.body.dtype)
        with torch.no_grad():
            return posing.poser.pose(rot, transl).wrist_frames.double().numpy()

    @staticmethod
    def _in_object_frame(wrist: np.ndarray, seq: Sequence, t: int) -> np.ndarray:
        """(4, 4) world wrist frame at frame t -> the object's frame."""
        obj = np.eye(4)
        obj[:3, :3], obj[:3, 3] = seq.object_rotation[t], seq.object_transl[t]
        return np.linalg.inv(obj) @ wrist

    def _fit(
        self, hand: GraspHand, sdf: GridSDF, wrist: np.ndarray, start: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(4, 4) wrist frame in the object frame -> (15, 3, 3) fitted finger rotations and (15, 3) angles;
        from the pre-shape (``start`` None) or from ``start`` angles with the shorter refit."""
        begin = None if start is None else torch.as_tensor(start)
        iterations = None if start is None else self.config.refit_iterations
        _, angles = optimise(hand, wrist[None], sdf, NO_TABLE, self.config.grasp, begin, iterations, move_wrist=False)
        return hand.rotations_of(angles[0]), angles[0]

    @staticmethod
    def _fill(hand_fingers: np.ndarray, keys: list[int], fits: np.ndarray) -> None:
        """Key-frame fits (K, 15, 3, 3) into (T, 15, 3, 3) from keys[0] to keys[-1], slerped between keys."""
        quats = roma.rotmat_to_unitquat(torch.as_tensor(fits))  # (K, 15, 4)
        for i, (a, b) in enumerate(pairwise(keys)):
            steps = torch.as_tensor(np.arange(b - a) / (b - a), dtype=quats.dtype)
            hand_fingers[a:b] = roma.unitquat_to_rotmat(roma.unitquat_slerp(quats[i], quats[i + 1], steps)).numpy()
        hand_fingers[keys[-1]] = fits[-1]

    def _ease(self, hand_fingers: np.ndarray, first: np.ndarray, last: np.ndarray, start: int, stop: int) -> None:
        """Ease (T, 15, 3, 3) from what is there into ``first`` before ``start`` and out of ``last`` after
        ``stop`` over ``blend`` frames each."""
        n, blend = len(hand_fingers), self.config.blend
        before = np.arange(max(0, start - blend), start)
        after = np.arange(stop, min(n, stop + blend))
        weights = np.r_[(before - (start - blend - 1)) / (blend + 1), ((stop + blend) - after) / (blend + 1)]
        targets = [first] * len(before) + [last] * len(after)
        for frame, weight, target in zip(np.r_[before, after], min_jerk(weights), targets, strict=True):
            here = roma.rotmat_to_unitquat(torch.as_tensor(hand_fingers[frame]))
            there = roma.rotmat_to_unitquat(torch.as_tensor(target))
            step = torch.tensor([weight], dtype=here.dtype)
            hand_fingers[frame] = roma.unitquat_to_rotmat(roma.unitquat_slerp(here, there, step)[0]).numpy()
