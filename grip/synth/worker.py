"""``grip synth``'s worker side: one process generates every job of one object (``run_object``).

An ``ObjectWorker`` owns the object's cleaned mesh, distance structure, grasp library and physics checker;
each job is composed (``grip.synth.motion``), gated on its own frames (``grip.synth.gates``) and written as
``sequences/<split>/<id>.h5``. Every random draw of job ``i`` comes from ``default_rng([seed, 4, i])``.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import logging
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from grip.body import load_body_model
from grip.body.base import HANDS
from grip.data.sequence import PHASES, write_sequence
from grip.files import sha256_file
from grip.mesh.cleaned import distance_for_mesh, load_clean_mesh
from grip.synth.adjust import AdjustmentRequest
from grip.synth.config import Job, SynthConfig, gate_config, object_entries, subject_shape
from grip.synth.gates import SequenceGates, hand_surfaces
from grip.synth.grasp_types import POWER, grasp_type, measured_type
from grip.synth.hand import GraspHand
from grip.synth.ik import ArmIK
from grip.synth.library import GraspSource
from grip.synth.motion import CompositionError, Scene, compose
from grip.synth.objects import prepare_mesh
from grip.synth.use import UseRequest

log = logging.getLogger("grip.synth.engine")  # the name synth's log lines have always carried

_BODY = None


def _body():
    global _BODY
    if _BODY is None:
        _BODY = load_body_model("anny", dtype=torch.float64)
    return _BODY


def sequence_file(out: Path, split: str, sequence_id: str) -> Path:
    """Where a sequence of ``split`` is written under the output folder ``out``."""
    return out / "sequences" / split / f"{sequence_id}.h5"


@dataclass
class SequenceResult:
    sequence_id: str
    object_id: str
    split: str
    subject: int
    sides: tuple[str, ...]
    ok: bool
    error: str = ""
    frames: int = 0
    carried_checked: int = 0
    carried_held: int = 0
    rule_passed: int = 0
    failed_frames: list[int] = field(default_factory=list)
    depth_mm: float = 0.0  # deepest held-frame vertex, as the written-frame gates read it
    volume_cm3: float = 0.0
    attempts: int = 0  # compositions tried
    rejected: list[str] = field(default_factory=list)  # why the compositions before the written one failed
    contact_frames: int = 0
    moved_without_contact: int = 0
    tilt: float = 0.0
    seconds: float = 0.0
    grasp_type: str = "power"  # the job's type
    measured_types: list[str] = field(default_factory=list)  # per grasping hand and grasp (a regrasp has two)
    finger_adjustment: str = ""  # the job's adjustment kind (grip.synth.adjust), "" for none
    adjusted: str = ""  # the written sequence's adjustment, described ("" when none could be laid)
    adjusted_checked: int = 0  # carried frames where the fingers change most, through the 1 s hold
    adjusted_held: int = 0
    use_motion: str = ""  # the job's use motion (grip.synth.use), "" for a plain carry
    phase_frames: dict[str, int] = field(default_factory=dict)  # frames of each phase (grip.data.sequence.PHASES)

    @property
    def adjusted_kind(self) -> str:
        """The kind of the adjustment laid on the written sequence ("" for none)."""
        return self.adjusted.partition(":")[0]


class ObjectWorker:
    """Generates every job of one object."""

    def __init__(self, object_id: str, config: SynthConfig, out: Path) -> None:
        self.config, self.out, self.object_id = config, out, object_id
        entry = object_entries(config)[object_id]
        self.ply = prepare_mesh(entry, out / "meshes")
        self.mesh = load_clean_mesh(self.ply)
        self.distance = distance_for_mesh(self.ply)
        self.source = GraspSource(self.mesh, self.distance, config.grasp, config.physics)
        self.gates = SequenceGates(self.source, gate_config(config))
        self.subjects: dict[int, tuple] = {}

    def _subject(self, subject: int):
        if subject not in self.subjects:
            body = _body()
            shape = torch.as_tensor(subject_shape(self.config, subject), dtype=torch.float64)
            hands = {side: GraspHand(body, shape, side) for side in HANDS}
            self.subjects[subject] = (shape, hands, ArmIK(body, shape))
        return self.subjects[subject]

    def run(self, job: Job) -> SequenceResult:
        """Compose, gate (``grip.synth.gates``, on the composed frames) and write one job's sequence.

        A composition that fails a gate is not written: the next attempt takes another grasp of the
        library (new candidates once the library's are spent), or, when only a tilted carry's physics
        failed, the same grasp carried level. After ``max_attempts`` the job fails with the reasons.
        """
        start = time.perf_counter()
        result = SequenceResult(
            job.sequence_id, job.object_id, job.split, job.subject, job.sides, ok=False, grasp_type=job.grasp_type
        )
        result.finger_adjustment, result.use_motion = job.finger_adjustment, job.use_motion
        kind = grasp_type(job.grasp_type)
        rng = np.random.default_rng([self.config.seed, 4, job.index])
        shape, hands, ik = self._subject(job.subject)
        across, forward = self._axes(job, rng)
        motion = self.config.motion
        composed, reading, error = None, None, "no grasp passed the gates"
        tried: set[int] = set()
        for attempt in range(self.config.max_attempts):
            found = self.source.request(hands, job.subject, job.sides, rng, across, forward, tried, kind=kind)
            if found is None:
                break
            position, grasps = found
            used = {position}  # the library grasps this attempt composes (a regrasp's second too)
            result.attempts += 1
            scene = Scene(
                job.sequence_id,
                _body(),
                shape,
                ik,
                hands,
                grasps,
                job.object_id,
                f"../../meshes/{self.ply.name}",
                sha256_file(self.ply, chars=16),
                np.asarray(self.mesh.vertices),
                across=across,
                input_hands=self.config.input_hands,
            )
            adjust = None
            if job.finger_adjustment:  # its own draws: the composition's are those of the job without
                adjust_rng = np.random.default_rng([self.config.seed, 6, job.index, attempt])
                adjust = AdjustmentRequest(job.finger_adjustment, self.config.grasp.min_fingers, adjust_rng)
            use = None
            if job.use_motion:
                use_rng = np.random.default_rng([self.config.seed, 7, job.index, attempt])
                refit = functools.partial(self._refit, hands, kind)
                second = None
                if job.use_motion == "regrasp":  # another accepted grasp of the same hands
                    other = self.source.request(
                        hands, job.subject, job.sides, rng, across, forward, tried | {position}, kind=kind
                    )
                    if other is None:
                        error = "no second grasp for the regrasp"
                        result.rejected.append(f"composition: {error}")
                        break
                    used.add(other[0])
                    second = other[1]
                use = UseRequest(job.use_motion, use_rng, refit, second)
            try:
                composed = compose(scene, rng, motion, adjust, use)
            except CompositionError as exc:
                error, composed = str(exc), None
                result.rejected.append(f"composition: {error}")
                if "point back" in error:  # this grasp cannot be reached naturally: try another
                    tried |= used
                continue
            composed.sequence.contact = self._contact(composed.sequence, hands)
            reading = self.gates.check(composed.sequence, hands, kind)
            if reading.ok:
                break
            error = "; ".join(reading.failures)
            result.rejected.append(f"gates: {error}")
            physics_only = all("carried frames" in f for f in reading.failures)
            if physics_only and composed.tilt != 0.0 and not job.use_motion:  # the same grasp, carried level
                motion = dataclasses.replace(motion, tilt_probability=0.0)
            else:
                tried |= used
            composed = None
        if composed is None:
            result.error, result.seconds = error, time.perf_counter() - start
            return result
        seq = composed.sequence
        contact = seq.contact
        moved = np.r_[False, np.linalg.norm(np.diff(seq.object_transl, axis=0), axis=1) > 1e-7]
        seq.provenance |= {
            "created_utc": "not recorded (reproducible output: same config and seed, same bytes)",
            "config_hash": self.config.digest(),
            "split": job.split,
            "subject": str(job.subject),
            "seed": str(self.config.seed),
        }
        if kind is not POWER:  # files of power grasps read as before grasp types (the gates' default)
            seq.provenance["grasp_type"] = kind.name
        held = [grasps] + ([use.second] if use is not None and use.second is not None else [])
        result.measured_types = [
            measured_type(g.fingers_in_contact, g.palm_in_contact, g.angles[:, 0])
            for each in held
            for _, g in sorted(each.items())
        ]
        write_sequence(seq, sequence_file(self.out, job.split, job.sequence_id))
        result.ok, result.frames, result.tilt = True, seq.n_frames, composed.tilt
        result.carried_checked, result.carried_held = reading.carried_checked, reading.carried_held
        result.rule_passed, result.failed_frames = reading.rule_passed, reading.failed_frames
        result.adjusted = composed.adjustment.describe() if composed.adjustment is not None else ""
        result.adjusted_checked, result.adjusted_held = reading.adjusted_checked, reading.adjusted_held
        result.depth_mm, result.volume_cm3 = round(reading.depth_mm, 3), round(reading.volume_cm3, 4)
        result.contact_frames = int(contact.any(1).sum())
        result.phase_frames = {name: int((seq.phase == k).sum()) for k, name in enumerate(PHASES)}
        result.moved_without_contact = int((moved & ~contact.any(1)).sum())
        result.seconds = time.perf_counter() - start
        return result

    def _refit(self, hands: dict, kind, side: str, wrist: np.ndarray, angles: np.ndarray) -> np.ndarray | None:
        """``UseRequest.refit`` for this object and subject: ``GraspSource.refit`` of ``side``'s hand."""
        return self.source.refit(hands[side], wrist, angles, kind)

    def _axes(self, job: Job, rng: np.random.Generator) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Two hands: the object-frame axis from the right palm to the left, and the fingers' forward."""
        if len(job.sides) == 1:
            return None, None
        extents = self.mesh.extents
        axis = 0 if extents[0] <= 0.45 and (extents[1] > 0.45 or rng.uniform() < 0.5) else 1
        across = np.eye(3)[axis] * rng.choice([-1.0, 1.0])
        yaw = -np.arctan2(across[1], across[0])
        forward = np.array([-np.sin(yaw), -np.cos(yaw), 0.0])  # R_z(yaw)^T (0, -1, 0): away from the body
        return across, forward

    def _contact(self, seq, hands) -> np.ndarray:
        """(T, 2) a hand-surface vertex within the contact threshold of the object."""
        out = np.zeros((seq.n_frames, 2), dtype=bool)
        for h, verts in enumerate(hand_surfaces(seq, _body(), hands["left"].poser)):
            local = np.einsum("tji,tvj->tvi", seq.object_rotation, verts - seq.object_transl[:, None])
            sd = self.distance.signed_distance(torch.as_tensor(local, dtype=torch.float32)).numpy()
            out[:, h] = sd.min(1) <= self.config.grasp.contact_threshold
        return out

    def library_json(self) -> dict:
        return {
            "object_id": self.object_id,
            "grasps": [
                {"key": [str(k) for k in key], "hands": {s: g.as_json() for s, g in grasps.items()}}
                for key, options in self.source.library.items()
                for grasps in options
            ],
        }


def _run_isolated(worker: ObjectWorker, job: Job) -> SequenceResult:
    """``worker.run(job)``; an error of this one job (a geometry it cannot handle) is its result, not the run's."""
    try:
        return worker.run(job)
    except (ValueError, RuntimeError, ArithmeticError) as exc:
        log.error("synth: %s: %s", job.sequence_id, exc)
        error = f"{type(exc).__name__}: {exc}"
        return SequenceResult(
            job.sequence_id, job.object_id, job.split, job.subject, job.sides, False, error, grasp_type=job.grasp_type
        )


def run_object(args: tuple[str, list[Job], SynthConfig, Path]) -> tuple[str, list[SequenceResult], dict, str]:
    """Worker entry: all jobs of one object -> results, gate statistics, error (object-level)."""
    object_id, jobs, config, out = args
    torch.set_num_threads(1)
    try:
        worker = ObjectWorker(object_id, config, out)
    except (ValueError, OSError) as exc:
        return (
            object_id,
            [
                SequenceResult(
                    j.sequence_id,
                    j.object_id,
                    j.split,
                    j.subject,
                    j.sides,
                    False,
                    f"object unusable: {exc}",
                    grasp_type=j.grasp_type,
                )
                for j in jobs
            ],
            {},
            str(exc),
        )
    try:
        results = [_run_isolated(worker, job) for job in jobs]
        library = out / "grasp_library" / f"{object_id}.json"
        library.parent.mkdir(parents=True, exist_ok=True)
        tmp = library.with_name(f".{library.name}.tmp")
        tmp.write_text(json.dumps(worker.library_json(), indent=1))
        os.replace(tmp, library)
        return object_id, results, asdict(worker.source.stats), ""
    finally:
        worker.source.close()
