"""``grip synth``: a GRAB-like dataset with ground-truth hands, from Anny and pybullet_data objects.

``plan`` turns a ``SynthConfig`` into jobs (sequence id, object, split, subject, hands);
``generate`` runs them grouped by object (one worker owns an object: its cleaned mesh,
distance structure, physics checker and grasp library) on ``workers`` processes and
writes ``sequences/<split>/<id>.h5``, ``meshes/<object>.ply``,
``grasp_library/<object>.json`` and the dataset card (``card.json``, ``card.md``).

Every random draw of job ``i`` comes from ``default_rng([seed, i])`` and each object's
jobs run in index order, so a seed gives byte-identical sequence files whatever the
number of workers.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import time
from collections import Counter, defaultdict
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from grip.body.base import HANDS
from grip.data.sequence import write_sequence
from grip.physics.stability import PhysicsConfig
from grip.synth.gates import SYNTH_PHYSICS, hand_surfaces
from grip.synth.grasp import GraspConfig
from grip.synth.motion import MotionConfig

log = logging.getLogger(__name__)
PHENOTYPE_KEYS = ("gender", "age", "muscle", "weight", "height", "proportions")


LATER_KEYS = ("first_sequence", "volume_frames", "min_rule_share", "min_hold_share")


class SynthConfigError(ValueError):
    """A synth config names an unknown object or asks for something impossible."""


@dataclass(frozen=True)
class PhenotypeRanges:
    """Anny phenotype ranges subjects are drawn from (each in [0, 1]; age 0.72-0.82 is about 17-40 years)."""

    gender: tuple[float, float] = (0.0, 1.0)
    age: tuple[float, float] = (0.72, 0.82)
    muscle: tuple[float, float] = (0.3, 0.7)
    weight: tuple[float, float] = (0.3, 0.7)
    height: tuple[float, float] = (0.3, 0.8)
    proportions: tuple[float, float] = (0.4, 0.6)


@dataclass(frozen=True)
class SynthConfig:
    """What to generate (saved, with its hash, in the dataset card)."""

    name: str = "synth"
    seed: int = 0
    sequences: int = 12
    first_sequence: int = 0  # jobs first_sequence .. sequences - 1: a later batch extends a dataset (same splits)
    subjects: int = 10
    objects: tuple[str, ...] = ()  # empty: the whole catalogue
    random_objects: int = 1000  # how many of random_urdfs/000.. the catalogue holds
    test_fraction: float = 0.1
    validation_fraction: float = 0.1
    test_objects: tuple[str, ...] = ("mug", "bunny", "box_medium")
    validation_objects: tuple[str, ...] = ("toy_cylinder",)
    left_share: float = 0.3
    bimanual_small_share: float = 0.1
    input_hands: str = "flat"
    workers: int = 2
    max_attempts: int = 6
    carried_checks: int = 8  # carried frames per sequence given the 1 s hold, evenly spaced
    # gates read on every composed sequence before it is written (grip.synth.gates)
    volume_frames: int = 4  # held frames whose exact penetration volume is read
    min_rule_share: float = 0.75  # of the carried frames checked: the 5-step rule
    min_hold_share: float = 0.875  # of the carried frames checked: the 1 s hold (7 of 8)
    phenotype: PhenotypeRanges = field(default_factory=PhenotypeRanges)
    grasp: GraspConfig = field(default_factory=GraspConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    physics: PhysicsConfig = field(default_factory=lambda: SYNTH_PHYSICS)

    def digest(self) -> str:
        """Hash of everything that changes the output (not ``workers``); keys added later (``first_sequence``,
        the written-frame gates) count only when set away from their defaults, so older configs keep their hash."""
        values = {k: v for k, v in asdict(self).items() if k != "workers"}
        for key in LATER_KEYS:
            if values[key] == getattr(SynthConfig, key):
                del values[key]
        return hashlib.sha256(json.dumps(values, sort_keys=True, default=str).encode()).hexdigest()[:16]

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SynthConfig:
        """Build from a (YAML) mapping; nested sections ``phenotype``, ``grasp``, ``motion``, ``physics``."""
        nested = {"phenotype": PhenotypeRanges, "grasp": GraspConfig, "motion": MotionConfig, "physics": PhysicsConfig}
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise SynthConfigError(f"unknown synth config keys {unknown}; known: {sorted(known)}")
        kwargs = {}
        for key, value in data.items():
            if key in nested:
                kwargs[key] = _section(nested[key], key, value)
            elif isinstance(value, list):
                kwargs[key] = tuple(value)
            else:
                kwargs[key] = value
        config = cls(**kwargs)
        validate(config)
        return config


def _section(kind: type, name: str, value: dict[str, Any]):
    fields_ = {f.name for f in dataclasses.fields(kind)}
    unknown = sorted(set(value) - fields_)
    if unknown:
        raise SynthConfigError(f"unknown keys {unknown} in synth config section '{name}'")
    return kind(**{k: tuple(v) if isinstance(v, list) else v for k, v in value.items()})


def validate(config: SynthConfig) -> None:
    """Raise ``SynthConfigError`` for impossible settings."""
    lo, hi = config.motion.table_height
    if not 0.5 <= lo <= hi <= 1.1:
        raise SynthConfigError(
            f"motion.table_height {config.motion.table_height}: a standing person reaches tables between 0.5 and 1.1 m"
        )
    for key in PHENOTYPE_KEYS:
        a, b = getattr(config.phenotype, key)
        if not 0.0 <= a <= b <= 1.0:
            raise SynthConfigError(f"phenotype.{key} {(a, b)} must be a range inside [0, 1]")
    if config.sequences < 1 or config.subjects < 1 or config.workers < 1:
        raise SynthConfigError("sequences, subjects and workers must be >= 1")
    if not 0 <= config.first_sequence < config.sequences:
        raise SynthConfigError(
            f"first_sequence {config.first_sequence} must be in 0 .. sequences - 1 ({config.sequences - 1})"
        )
    if config.input_hands not in ("flat", "mean", "gt"):
        raise SynthConfigError(f"input_hands must be flat, mean or gt, got {config.input_hands!r}")
    for key in ("min_rule_share", "min_hold_share"):
        if not 0.0 <= getattr(config, key) <= 1.0:
            raise SynthConfigError(f"{key} {getattr(config, key)} must be in [0, 1]")
    if config.volume_frames < 1 or config.carried_checks < 1:
        raise SynthConfigError("volume_frames and carried_checks must be >= 1")
    if config.test_fraction + config.validation_fraction >= 1.0:
        raise SynthConfigError("test_fraction + validation_fraction must leave objects for training")


@dataclass(frozen=True)
class Job:
    index: int
    sequence_id: str
    object_id: str
    split: str
    subject: int
    sides: tuple[str, ...]


def _entries(config: SynthConfig) -> dict:
    from grip.synth.objects import catalogue

    entries = {e.object_id: e for e in catalogue(config.random_objects)}
    wanted = list(config.objects) or list(entries)
    missing = [o for o in (*wanted, *config.test_objects, *config.validation_objects) if o not in entries]
    if missing:
        known = ", ".join(sorted(k for k in entries if not k.startswith("random_"))) + ", random_000 .. random_999"
        raise SynthConfigError(f"unknown object(s) {missing}; known: {known}")
    return {o: entries[o] for o in wanted}


def splits(config: SynthConfig) -> dict[str, str]:
    """object id -> split for every object the config uses."""
    from grip.synth.objects import split_of

    pinned = {o: "test" for o in config.test_objects} | {o: "validation" for o in config.validation_objects}
    fractions = (config.test_fraction, config.validation_fraction)
    return {o: split_of(o, config.seed, fractions, pinned) for o in _entries(config)}


def plan(config: SynthConfig) -> list[Job]:
    """The jobs of a config: objects cycle through a seeded permutation, so every object is used.

    Job ``i`` depends only on the seed and ``i``, so ``first_sequence: N`` plans exactly the jobs
    N.. that a config with more ``sequences`` would add (same objects, subjects, sides, splits).
    """
    entries = _entries(config)
    split = splits(config)
    rng = np.random.default_rng([config.seed, 1])
    order = [list(entries)[i] for i in rng.permutation(len(entries))]
    jobs = []
    for i in range(config.first_sequence, config.sequences):
        object_id = order[i % len(order)]
        r = np.random.default_rng([config.seed, 2, i])
        subject = int(r.integers(config.subjects))
        u = r.uniform()
        if entries[object_id].large or u < config.bimanual_small_share:
            sides = ("left", "right")
        else:
            sides = ("left",) if u < config.bimanual_small_share + config.left_share else ("right",)
        jobs.append(Job(i, f"{object_id}_s{subject:02d}_{i:05d}", object_id, split[object_id], subject, sides))
    return jobs


def subject_shape(config: SynthConfig, subject: int) -> np.ndarray:
    """(6,) the Anny phenotype of subject ``subject``."""
    rng = np.random.default_rng([config.seed, 3, subject])
    return np.array([rng.uniform(*getattr(config.phenotype, k)) for k in PHENOTYPE_KEYS])


def gate_config(config: SynthConfig):
    """The written-frame gates' settings of ``config`` (``grip.synth.gates.SequenceGateConfig``)."""
    from grip.synth.gates import SequenceGateConfig

    return SequenceGateConfig(config.volume_frames, config.carried_checks, config.min_rule_share, config.min_hold_share)


# -- worker side -----------------------------------------------------------------------------
_BODY = None


def _body():
    global _BODY
    if _BODY is None:
        from grip.body import load_body_model

        _BODY = load_body_model("anny", dtype=torch.float64)
    return _BODY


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


class ObjectWorker:
    """Generates every job of one object."""

    def __init__(self, object_id: str, config: SynthConfig, out: Path) -> None:
        from grip.mesh.cleaned import distance_for_mesh, load_clean_mesh
        from grip.synth.gates import SequenceGates
        from grip.synth.library import GraspSource
        from grip.synth.objects import prepare_mesh

        self.config, self.out, self.object_id = config, out, object_id
        entry = _entries(config)[object_id]
        self.ply = prepare_mesh(entry, out / "meshes")
        self.mesh = load_clean_mesh(self.ply)
        self.distance = distance_for_mesh(self.ply)
        self.source = GraspSource(self.mesh, self.distance, config.grasp, config.physics)
        self.gates = SequenceGates(self.source, gate_config(config))
        self.subjects: dict[int, tuple] = {}

    def _subject(self, subject: int):
        from grip.synth.hand import GraspHand
        from grip.synth.ik import ArmIK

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
        from grip.files import sha256_file
        from grip.synth.motion import CompositionError, Scene, compose

        start = time.perf_counter()
        result = SequenceResult(job.sequence_id, job.object_id, job.split, job.subject, job.sides, ok=False)
        rng = np.random.default_rng([self.config.seed, 4, job.index])
        shape, hands, ik = self._subject(job.subject)
        across, forward = self._axes(job, rng)
        motion = self.config.motion
        composed, reading, error = None, None, "no grasp passed the gates"
        tried: set[int] = set()
        for _attempt in range(self.config.max_attempts):
            found = self.source.request(hands, job.subject, job.sides, rng, across, forward, tried)
            if found is None:
                break
            position, grasps = found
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
            try:
                composed = compose(scene, rng, motion)
            except CompositionError as exc:
                error, composed = str(exc), None
                result.rejected.append(f"composition: {error}")
                if "point back" in error:  # this grasp cannot be reached naturally: try another
                    tried.add(position)
                continue
            composed.sequence.contact = self._contact(composed.sequence, hands)
            reading = self.gates.check(composed.sequence, hands)
            if reading.ok:
                break
            error = "; ".join(reading.failures)
            result.rejected.append(f"gates: {error}")
            physics_only = all("carried frames" in f for f in reading.failures)
            if physics_only and composed.tilt != 0.0:  # the same grasp, carried level
                motion = dataclasses.replace(motion, tilt_probability=0.0)
            else:
                tried.add(position)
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
        write_sequence(seq, self.out / "sequences" / job.split / f"{job.sequence_id}.h5")
        result.ok, result.frames, result.tilt = True, seq.n_frames, composed.tilt
        result.carried_checked, result.carried_held = reading.carried_checked, reading.carried_held
        result.rule_passed, result.failed_frames = reading.rule_passed, reading.failed_frames
        result.depth_mm, result.volume_cm3 = round(reading.depth_mm, 3), round(reading.volume_cm3, 4)
        result.contact_frames = int(contact.any(1).sum())
        result.moved_without_contact = int((moved & ~contact.any(1)).sum())
        result.seconds = time.perf_counter() - start
        return result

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
        return SequenceResult(job.sequence_id, job.object_id, job.split, job.subject, job.sides, False,
                              f"{type(exc).__name__}: {exc}")  # fmt: skip


def run_object(args: tuple[str, list[Job], SynthConfig, Path]) -> tuple[str, list[SequenceResult], dict, str]:
    """Worker entry: all jobs of one object -> results, gate statistics, error (object-level)."""
    import grip  # noqa: F401  (thread settings)

    object_id, jobs, config, out = args
    torch.set_num_threads(1)
    try:
        worker = ObjectWorker(object_id, config, out)
    except (ValueError, OSError) as exc:
        return (
            object_id,
            [
                SequenceResult(
                    j.sequence_id, j.object_id, j.split, j.subject, j.sides, False, f"object unusable: {exc}"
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


# -- driver --------------------------------------------------------------------------------------
def _progress_path(out: Path, object_id: str) -> Path:
    return out / "progress" / f"{object_id}.json"


def _save_progress(out: Path, config: SynthConfig, object_id: str, results: list[SequenceResult], gate: dict,
                   error: str) -> None:  # fmt: skip
    """One finished object group, so a later run with the same config resumes after it."""
    path = _progress_path(out, object_id)
    path.parent.mkdir(parents=True, exist_ok=True)
    record = {"config_hash": config.digest(), "results": [asdict(r) for r in results], "gate": gate, "error": error}
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(record))
    os.replace(tmp, path)


def _load_progress(out: Path, config: SynthConfig, object_id: str) -> tuple[list[SequenceResult], dict, str] | None:
    path = _progress_path(out, object_id)
    if not path.is_file():
        return None
    record = json.loads(path.read_text())
    if record.get("config_hash") != config.digest():
        return None
    results = [SequenceResult(**(r | {"sides": tuple(r["sides"])})) for r in record["results"]]
    return results, record["gate"], record["error"]


def generate(config: SynthConfig, out_dir: str | Path, progress: bool = True, resume: bool = True) -> dict:
    """Run every job of ``config`` into ``out_dir``; returns the dataset card (also written).

    Each object's jobs are one group; a finished group is recorded in ``progress/<object>.json``.
    With ``resume``, groups recorded for the same config hash are not run again: a run that was
    stopped (or crashed) continues where it was, with the same files a fresh run writes (groups
    do not share state).
    """
    validate(config)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    jobs = plan(config)
    groups: dict[str, list[Job]] = defaultdict(list)
    for job in jobs:
        groups[job.object_id].append(job)
    results: list[SequenceResult] = []
    stats: dict[str, dict] = {}
    object_errors: dict[str, str] = {}
    tasks = []
    for object_id, group in sorted(groups.items(), key=lambda kv: -len(kv[1])):
        done = _load_progress(out, config, object_id) if resume else None
        if done is None:
            tasks.append((object_id, group, config, out))
            continue
        results += done[0]
        stats[object_id] = done[1]
        if done[2]:
            object_errors[object_id] = done[2]
    bar = tqdm(total=len(jobs), initial=len(results), desc="synth", unit="seq", disable=not progress)
    for object_id, done, gate, error in _map(run_object, tasks, config.workers):
        _save_progress(out, config, object_id, done, gate, error)
        results += done
        stats[object_id] = gate
        if error:
            object_errors[object_id] = error
        bar.update(len(done))
    bar.close()
    results.sort(key=lambda r: r.sequence_id)
    card = dataset_card(config, results, stats, object_errors, time.perf_counter() - start)
    write_card(card, out)
    return card


def _map(fn, tasks: list, workers: int):
    if workers <= 1 or len(tasks) <= 1:
        yield from map(fn, tasks)
        return
    import multiprocessing as mp

    # One object group per process: a long run's workers grew to 8-14 GB each over 2.5 h (state kept
    # across groups), which starved the machine; groups share nothing, so the output is unchanged.
    with mp.get_context("spawn").Pool(min(workers, len(tasks)), maxtasksperchild=1) as pool:
        yield from pool.imap_unordered(fn, tasks)


def _summary(values: list[float]) -> dict[str, float]:
    if not values:
        return {"count": 0}
    a = np.asarray(values, dtype=np.float64)
    return {
        "count": len(a),
        "mean": float(a.mean()),
        "median": float(np.median(a)),
        "p90": float(np.percentile(a, 90)),
        "max": float(a.max()),
    }


def dataset_card(
    config: SynthConfig,
    results: list[SequenceResult],
    stats: dict[str, dict],
    object_errors: dict[str, str],
    seconds: float,
) -> dict:
    """Counts, splits, gate statistics, physics of carried frames, timing, seed and config hash."""
    ok = [r for r in results if r.ok]
    gates: dict[str, Any] = Counter()
    volumes, depths, fingers = [], [], []
    for s in stats.values():
        for key in ("candidates", "passed_depth", "passed_volume", "passed_contact", "passed_rule", "passed_hold"):
            gates[key] += s.get(key, 0)
        volumes += s.get("volume_cm3", [])
        depths += s.get("depth_mm", [])
        fingers += s.get("fingers", [])
    checked = sum(r.carried_checked for r in ok)
    held = sum(r.carried_held for r in ok)
    rule = sum(r.rule_passed for r in ok)
    frames = sum(r.frames for r in ok)
    split = splits(config)
    objects_used = sorted({r.object_id for r in ok})
    return {
        "name": config.name,
        "generator": "grip.synth",
        "seed": config.seed,
        "config_hash": config.digest(),
        "config": json.loads(json.dumps(asdict(config), default=str)),
        "generation_seconds": round(seconds, 2),
        "frames_per_second_generated": round(frames / seconds, 2) if seconds > 0 else None,
        "sequences": len(ok),
        "frames": frames,
        "failed_sequences": {r.sequence_id: r.error for r in results if not r.ok},
        "unusable_objects": object_errors,
        "per_split": {
            s: {
                "sequences": sum(r.split == s for r in ok),
                "frames": sum(r.frames for r in ok if r.split == s),
                "objects": sorted(o for o, v in split.items() if v == s),
            }
            for s in ("train", "validation", "test")
        },
        "objects_used": objects_used,
        "hands": dict(Counter("+".join(r.sides) for r in ok)),
        "gates": {
            **gates,
            "acceptance_rate": gates["passed_hold"] / gates["candidates"] if gates["candidates"] else None,
            "accepted_volume_cm3": _summary(volumes),
            "accepted_depth_mm": _summary(depths),
            "accepted_fingers_in_contact": _summary(fingers),
            "contact_ok_share": gates["passed_contact"] / gates["passed_volume"] if gates["passed_volume"] else None,
        },
        "written_gates": written_gates(config, results),
        "carried_physics": {
            "checked_frames": checked,
            "held_frames": held,
            "hold_share": held / checked if checked else None,
            "rule_passed_frames": rule,
            "rule_share": rule / checked if checked else None,
            "failed_frames": {r.sequence_id: r.failed_frames for r in ok if r.failed_frames},
        },
        "moved_without_contact_frames": sum(r.moved_without_contact for r in ok),
        "sequences_list": [asdict(r) for r in results],
    }


def written_gates(config: SynthConfig, results: list[SequenceResult]) -> dict:
    """What the gates read on the composed sequences: thresholds, readings of the written ones, rejections."""
    ok = [r for r in results if r.ok]
    reasons: Counter = Counter()
    for r in results:
        for reason in r.rejected:
            kind, _, detail = reason.partition(": ")
            for failure in detail.split("; ") if kind == "gates" else ["out of reach or unnatural"]:
                reasons[_gate_name(failure) if kind == "gates" else f"composition {failure}"] += 1
    return {
        "thresholds": {
            "max_depth_mm": config.grasp.max_depth * 1000,
            "max_volume_cm3": config.grasp.max_volume_cm3,
            "min_fingers_besides_thumb": config.grasp.min_fingers,
            "min_rule_share": config.min_rule_share,
            "min_hold_share": config.min_hold_share,
            "carried_checks": config.carried_checks,
            "volume_frames": config.volume_frames,
        },
        "compositions": sum(r.attempts for r in results),
        "rejected": sum(len(r.rejected) for r in results),
        "rejected_by": dict(sorted(reasons.items())),
        "written_depth_mm": _summary([r.depth_mm for r in ok]),
        "written_volume_cm3": _summary([r.volume_cm3 for r in ok]),
    }


def _gate_name(failure: str) -> str:
    for key, name in (("deep", "depth"), ("penetration", "volume"), ("fingers in contact", "contact"),
                      ("5-step", "rule"), ("1 s hold", "hold"), ("never lifted", "not lifted")):  # fmt: skip
        if key in failure:
            return name
    return failure


def write_card(card: dict, out: Path) -> None:
    """``card.json`` and a readable ``card.md`` (both written atomically)."""
    for name, text in (("card.json", json.dumps(card, indent=1)), ("card.md", card_markdown(card))):
        tmp = out / f".{name}.tmp"
        tmp.write_text(text)
        os.replace(tmp, out / name)


def _written_gates_markdown(w: dict) -> str:
    t = w["thresholds"]
    return (
        f"Every written sequence passed, on its own frames: depth <= {t['max_depth_mm']:g} mm and thumb + "
        f"{t['min_fingers_besides_thumb']} fingers in contact on every held frame, volume <= "
        f"{t['max_volume_cm3']:g} cm^3 on {t['volume_frames']} held frames (+ the deepest), the 5-step rule on >= "
        f"{t['min_rule_share']:.0%} and the 1 s hold on >= {t['min_hold_share']:.0%} of {t['carried_checks']} "
        f"carried frames. Compositions {w['compositions']}, rejected {w['rejected']}: {w['rejected_by']}. "
        f"Written depth (mm): {w['written_depth_mm']}; volume (cm^3): {w['written_volume_cm3']}."
    )


def card_markdown(card: dict) -> str:
    g = card["gates"]
    vol = g["accepted_volume_cm3"]
    lines = [
        f"# Synthetic dataset card: {card['name']}",
        "",
        f"Generated by grip.synth with seed {card['seed']}, config hash `{card['config_hash']}`, in "
        f"{card['generation_seconds']} s ({card['frames_per_second_generated']} frames/s of finished sequences).",
        "",
        "| split | sequences | frames | objects |",
        "|---|---|---|---|",
    ]
    for name, s in card["per_split"].items():
        lines.append(f"| {name} | {s['sequences']} | {s['frames']} | {len(s['objects'])} |")
    lines += [
        "",
        f"Hands: {card['hands']}. Failed sequences: {len(card['failed_sequences'])}. "
        f"Unusable objects: {len(card['unusable_objects'])}.",
        "",
        "## Grasp gates",
        f"Candidates {g['candidates']}: depth <= 5 mm {g['passed_depth']}, volume <= 1 cm^3 {g['passed_volume']}, "
        f"thumb + 2 fingers {g['passed_contact']}, 5-step rule {g['passed_rule']}, 1 s hold {g['passed_hold']} "
        f"(acceptance {g['acceptance_rate']}).",
        f"Accepted grasps' penetration volume: {vol}.",
        "",
        "## Gates on the written frames",
        _written_gates_markdown(card["written_gates"]),
        "",
        "## Physics of carried frames",
        f"{card['carried_physics']}",
        "",
        "## Objects per split",
    ]
    for name, s in card["per_split"].items():
        lines.append(f"- {name}: {', '.join(s['objects'])}")
    return "\n".join(lines) + "\n"
