"""Grasp acquisition with a per-object library of accepted grasps.

``GraspSource`` owns everything fixed for one object (cleaned mesh, exact distance
structure, differentiable grid, exact solid for penetration volumes, physics
checker) and the library of grasps accepted so far, keyed by (subject, side,
facing). A request first draws from the library; only when it holds no grasp for
the key does it synthesise a new batch (``grip.synth.grasp``), gate every
candidate and add the accepted ones. Gate counts accumulate in ``stats`` for the
dataset card.
"""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np
import torch
import trimesh

from grip.geometry.distance import MeshDistance
from grip.geometry.grid_sdf import GridSDF
from grip.metrics.penetration import intersection_volume, solid
from grip.physics.stability import PhysicsConfig, StabilityChecker
from grip.synth.grasp import GraspCandidate, GraspConfig, contact_gates, optimise, place_candidates
from grip.synth.grasp_types import POWER, GraspType, grasp_type
from grip.synth.hand import GraspHand

GRAVITY_DOWN = (0.0, 0.0, -1.0)  # in the frame of an object resting upright
TURN_ITERATIONS = 60  # optimiser steps refitting the fingers to each step of an in-hand turn
GATE_COUNTS = ("candidates", "passed_depth", "passed_volume", "passed_contact", "passed_rule", "passed_hold", "touches")


@dataclass
class GateStats:
    """Counts of candidates through each gate, and readings of the accepted ones."""

    candidates: int = 0
    passed_depth: int = 0
    passed_volume: int = 0
    passed_contact: int = 0
    passed_rule: int = 0
    passed_hold: int = 0
    touches: int = 0  # accepted without physics: touches and pushes, which hold nothing (GraspType.holds)
    per_type: dict[str, dict[str, int]] = field(default_factory=dict)  # type -> candidates, accepted
    volume_cm3: list[float] = field(default_factory=list)  # per accepted hand
    depth_mm: list[float] = field(default_factory=list)
    fingers: list[int] = field(default_factory=list)
    seconds: float = 0.0

    def merge(self, other: GateStats) -> None:
        for name in (*GATE_COUNTS, "seconds"):
            setattr(self, name, getattr(self, name) + getattr(other, name))
        self.volume_cm3 += other.volume_cm3
        self.depth_mm += other.depth_mm
        self.fingers += other.fingers
        for kind, counts in other.per_type.items():
            for key, n in counts.items():
                self.count(kind, key, n)

    def count(self, kind: str, key: str, n: int = 1) -> None:
        """Add ``n`` to the type ``kind``'s ``key`` ("candidates" or "accepted")."""
        mine = self.per_type.setdefault(kind, {"candidates": 0, "accepted": 0})
        mine[key] += n


class GraspSource:
    """Grasps on one object for any subject hand; see the module docstring."""

    def __init__(
        self, mesh: trimesh.Trimesh, distance: MeshDistance, grasp: GraspConfig, physics: PhysicsConfig
    ) -> None:
        self.mesh, self.distance, self.config = mesh, distance, grasp
        self.sdf = GridSDF(distance)
        self.solid = solid(np.asarray(mesh.vertices), np.asarray(mesh.faces), "object mesh")
        self.physics = StabilityChecker(np.asarray(mesh.vertices), np.asarray(mesh.faces), physics)
        self.library: dict[tuple, list[GraspCandidate]] = defaultdict(list)
        self.stats = GateStats()

    def close(self) -> None:
        self.physics.close()

    def near(self, vertices: np.ndarray, reach: float = 0.01) -> np.ndarray:
        """(V, 3) object-frame points -> (V,) bool, within ``reach`` of the object's surface."""
        return self.distance.signed_distance(torch.as_tensor(vertices, dtype=torch.float32)).numpy() < reach

    def static(self, hand: GraspHand, vertices: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """The hand parts near the object, as static meshes for physics."""
        return hand.static_meshes(vertices, self.near(vertices))

    def _gate(self, hand: GraspHand, candidate: GraspCandidate, count: bool = True) -> tuple[bool, np.ndarray]:
        """Geometric gates of one candidate (counted in ``stats`` unless ``count`` is False); returns (passed,
        closed surface (V + 1, 3))."""
        verts = contact_gates(hand, candidate, self.distance, self.config)
        if candidate.depth > self.config.max_depth:
            return False, verts
        self.stats.passed_depth += count
        candidate.volume_cm3 = intersection_volume(solid(verts, hand.faces, f"{hand.side} hand"), self.solid)
        if candidate.volume_cm3 > self.config.max_volume_cm3:
            return False, verts
        self.stats.passed_volume += count
        if not candidate.contact_ok(self.config.min_fingers):
            return False, verts
        self.stats.passed_contact += count
        return True, verts

    def _physics(self, meshes: list[tuple[np.ndarray, np.ndarray]], gravity: tuple[float, ...]) -> tuple[bool, bool]:
        reading = self.physics.check(meshes, np.eye(3), np.zeros(3), gravity, stop_on_rule_failure=True)
        return bool(reading.rule_stable), bool(reading.hold_stable)

    def hold(self, meshes: list[tuple[np.ndarray, np.ndarray]], gravity: np.ndarray) -> bool:
        """1 s hold of the object (object frame) among static meshes, gravity along ``gravity``."""
        return self._physics(meshes, tuple(float(g) for g in gravity))[1]

    def synthesise(
        self,
        hand: GraspHand,
        rng: np.random.Generator,
        facing: np.ndarray | None = None,
        distal_towards: np.ndarray | None = None,
        kind: GraspType = POWER,
    ) -> list[tuple[GraspCandidate, np.ndarray]]:
        """One optimised batch of grasps of type ``kind``; those that pass the geometric gates, with surfaces."""
        start = time.perf_counter()
        frames = place_candidates(hand, self.mesh, self.sdf, self.config, rng, facing, distal_towards, kind)
        table, centre = float(self.mesh.bounds[0, 2]), float(self.mesh.center_mass[2])
        frames, angles = optimise(hand, frames, self.sdf, table, self.config, centre_z=centre, kind=kind)
        self.stats.seconds += time.perf_counter() - start
        passed = []
        for k in range(len(frames)):
            candidate = GraspCandidate(hand.side, frames[k], angles[k], kind=kind.name)
            self.stats.candidates += 1
            self.stats.count(kind.name, "candidates")
            ok, verts = self._gate(hand, candidate)
            if ok:
                passed.append((candidate, verts))
        return passed

    def accept(
        self, key: tuple, grasps: dict[str, GraspCandidate], meshes: list[tuple[np.ndarray, np.ndarray]]
    ) -> bool:
        """Physics gates (rule, then 1 s hold), gravity down in the resting object's frame; hands static. A type
        that holds nothing (a touch, a push) is accepted without them."""
        if all(grasp_type(c.kind).holds for c in grasps.values()):
            rule, hold = self._physics(meshes, GRAVITY_DOWN)
            self.stats.passed_rule += int(rule)
            for candidate in grasps.values():
                candidate.rule[GRAVITY_DOWN], candidate.hold[GRAVITY_DOWN] = rule, hold
            if not (rule and hold):
                return False
            self.stats.passed_hold += 1
        else:
            self.stats.touches += 1
        for candidate in grasps.values():
            self.stats.count(candidate.kind, "accepted")
            self.stats.volume_cm3.append(candidate.volume_cm3)
            self.stats.depth_mm.append(candidate.depth * 1000)
            self.stats.fingers.append(int(candidate.fingers_in_contact.sum()))
        self.library[key].append(grasps)
        return True

    def refit(self, hand: GraspHand, wrist: np.ndarray, angles: np.ndarray, kind: GraspType) -> np.ndarray | None:
        """(15, 3) finger angles refitted from ``angles`` to the object with the wrist fixed at ``wrist`` (4, 4,
        object frame; an in-hand turn's next step), or None when they fail the geometric gates (depth,
        volume, the type's contacts). Not counted in ``stats``: no new grasp is accepted."""
        start = time.perf_counter()
        start_angles = torch.as_tensor(angles)
        _, out = optimise(
            hand, wrist[None], self.sdf, -1e3, self.config, start_angles, TURN_ITERATIONS, move_wrist=False, kind=kind
        )  # no table below a carried object
        self.stats.seconds += time.perf_counter() - start
        passed, _ = self._gate(hand, GraspCandidate(hand.side, wrist, out[0], kind=kind.name), count=False)
        return out[0] if passed else None

    def transfer(self, hands: dict[str, GraspHand], key: tuple, donors: int = 3, iterations: int = 60) -> None:
        """Refit grasps accepted for other subjects (same hands, axis and type) to this subject's hands."""
        options = [
            grasps
            for (subject, *rest), found in self.library.items()
            if tuple(rest) == key[1:] and subject != key[0]
            for grasps in found
        ][:donors]
        table, centre = float(self.mesh.bounds[0, 2]), float(self.mesh.center_mass[2])
        for grasps in options:
            refitted = {}
            for side, donor in grasps.items():
                start = time.perf_counter()
                frames, angles = optimise(
                    hands[side],
                    donor.wrist[None],
                    self.sdf,
                    table,
                    self.config,
                    start=torch.as_tensor(donor.angles),
                    iterations=iterations,
                    centre_z=centre,
                    kind=grasp_type(donor.kind),
                )
                self.stats.seconds += time.perf_counter() - start
                candidate = GraspCandidate(side, frames[0], angles[0], kind=donor.kind)
                self.stats.candidates += 1
                self.stats.count(donor.kind, "candidates")
                ok, verts = self._gate(hands[side], candidate)
                if not ok:
                    break
                refitted[side] = (candidate, verts)
            else:
                meshes = [m for side, (_, verts) in refitted.items() for m in self.static(hands[side], verts)]
                self.accept(key, {side: c for side, (c, _) in refitted.items()}, meshes)

    def request(
        self,
        hands: dict[str, GraspHand],
        subject: int,
        sides: tuple[str, ...],
        rng: np.random.Generator,
        across: np.ndarray | None = None,
        forward: np.ndarray | None = None,
        tried: set[int] | None = None,
        rounds: int = 2,
        kind: GraspType = POWER,
    ) -> tuple[int, dict[str, GraspCandidate]] | None:
        """An accepted grasp set of type ``kind`` for ``sides`` not in ``tried`` (library positions), or None.

        One hand, or both on the ``across`` axis (object frame, from the right palm to the left),
        their fingers pointing along ``forward``. Returns (its position in the library, the grasps).
        """
        tried = tried or set()
        key = (subject, sides, None if across is None else tuple(np.round(across, 3)), kind.name)
        if not self.library[key]:
            self.transfer(hands, key)
        for _ in range(rounds):
            if len(self.library[key]) > len(tried):
                break
            if len(sides) == 1:
                for candidate, verts in self.synthesise(hands[sides[0]], rng, kind=kind):
                    self.accept(key, {sides[0]: candidate}, self.static(hands[sides[0]], verts))
            else:
                left = self.synthesise(hands["left"], rng, across, forward, kind)
                right = self.synthesise(hands["right"], rng, -across, forward, kind)
                for (lc, lv), (rc, rv) in list(zip(left, right, strict=False)):
                    meshes = self.static(hands["left"], lv) + self.static(hands["right"], rv)
                    self.accept(key, {"left": lc, "right": rc}, meshes)
        fresh = [i for i in range(len(self.library[key])) if i not in tried]
        if not fresh:
            return None
        pick = fresh[int(rng.integers(len(fresh)))]
        return pick, dict(self.library[key][pick])
