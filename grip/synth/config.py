"""``grip synth``'s configuration and plan: ``SynthConfig`` (what to generate) and its jobs (``plan``).

A job is one sequence: its id, object, split, subject and hands. Job ``i`` depends only on the seed and ``i``
(``default_rng([seed, 2, i])``), so a later batch (``first_sequence``) plans exactly the jobs a config with
more ``sequences`` would add.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from grip.files import sha256_file
from grip.physics.stability import PhysicsConfig
from grip.synth.adjust import ADJUSTMENTS
from grip.synth.gates import SYNTH_PHYSICS, SequenceGateConfig
from grip.synth.grasp import GraspConfig
from grip.synth.grasp_types import GRASP_TYPES, draw_type, grasp_type
from grip.synth.motion import MotionConfig
from grip.synth.objects import (
    ObjectEntry,
    OwnObject,
    OwnObjectError,
    catalogue,
    folder_objects,
    own_entry,
    split_of,
)
from grip.synth.use import USE_MOTIONS

PHENOTYPE_KEYS = ("gender", "age", "muscle", "weight", "height", "proportions")


LATER_KEYS = (
    *("first_sequence", "volume_frames", "min_rule_share", "min_hold_share"),
    *("own_objects", "own_object_folder", "own_object_units", "grasp_types", "finger_adjustments", "use_motions"),
)
# the sections' keys added later, the same way: (section, its class, keys)
LATER_SECTION_KEYS = (
    ("physics", PhysicsConfig, ("rest_steps", "rest_speed", "rest_angular_speed")),
    ("grasp", GraspConfig, ("pinch_weight",)),
    (
        "motion",
        MotionConfig,
        (
            *("use_lift", "use_tilt", "pour_angle", "inspect_height", "inspect_distance", "inspect_angle"),
            *("touch_press", "touch_hold", "turn_step", "turn_steps", "turn_hold", "push_distance", "push_time"),
            *("pass_reach", "pass_height", "place_distance", "place_turn"),
        ),
    ),
)


SHARE_EXAMPLES = {  # the mappings of name -> share, as a config writes them
    "grasp_types": "{power: 0.7, flat: 0.3}",
    "finger_adjustments": "{lift: 0.2, loosen: 0.1}",
    "use_motions": "{pour: 0.2, inspect: 0.2}",
}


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
    objects: tuple[str, ...] = ()  # empty: the whole catalogue (with own objects: only those)
    own_objects: tuple[OwnObject, ...] = ()  # the user's meshes (grip.synth.objects.OwnObject), used with objects
    own_object_folder: str = ""  # every mesh file in this folder is an own object too, in own_object_units
    own_object_units: str = "m"
    random_objects: int = 1000  # how many of random_urdfs/000.. the catalogue holds
    test_fraction: float = 0.1
    validation_fraction: float = 0.1
    test_objects: tuple[str, ...] = ("mug", "bunny", "box_medium")
    validation_objects: tuple[str, ...] = ("toy_cylinder",)
    left_share: float = 0.3
    bimanual_small_share: float = 0.1
    input_hands: str = "flat"
    # (type, share) pairs: each job draws a grasp type among those that fit its hands (grip.synth.grasp_types)
    grasp_types: tuple[tuple[str, float], ...] = (("power", 1.0),)
    # (kind, share) pairs: the share of jobs whose fingers adjust while held (grip.synth.adjust; sum <= 1)
    finger_adjustments: tuple[tuple[str, float], ...] = ()
    # (kind, share) pairs: the share of jobs whose carried part is a use motion (grip.synth.use; sum <= 1)
    use_motions: tuple[tuple[str, float], ...] = ()
    workers: int = 2
    card_examples: int = 1  # contact sheets of each grasp type in the dataset card (0: none); not in the hash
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
        """Hash of everything that changes the sequences (not ``workers``, ``card_examples``); keys added later
        (``first_sequence``, the written-frame gates) count only when set away from their defaults, so older configs
        keep their hash."""
        values = {k: v for k, v in asdict(self).items() if k not in ("workers", "card_examples")}
        for key in LATER_KEYS:
            if values[key] == getattr(SynthConfig, key):
                del values[key]
        for section, kind, keys in LATER_SECTION_KEYS:
            for key in keys:
                if values[section][key] == getattr(kind, key):
                    del values[section][key]
        own = own_objects(self)
        if own:  # the meshes' contents count: an edited file is a new object
            values["own_object_sha256"] = {o.object_id: _file_sha256(o.mesh) for o in own}
        return hashlib.sha256(json.dumps(values, sort_keys=True, default=str).encode()).hexdigest()[:16]

    @classmethod
    def from_dict(cls, data: dict[str, Any], base: Path | None = None) -> SynthConfig:
        """Build from a (YAML) mapping; nested sections ``phenotype``, ``grasp``, ``motion``, ``physics``;
        ``own_objects`` a list of mesh paths or ``OwnObject`` mappings. Relative mesh paths are ``base``'s (the
        config file's folder; None: the working directory)."""
        nested = {"phenotype": PhenotypeRanges, "grasp": GraspConfig, "motion": MotionConfig, "physics": PhysicsConfig}
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise SynthConfigError(f"unknown synth config keys {unknown}; known: {sorted(known)}")
        kwargs = {}
        for key, value in data.items():
            if key in nested:
                kwargs[key] = _section(nested[key], key, value)
            elif key == "own_objects":
                kwargs[key] = _own_objects(value, base)
            elif key == "own_object_folder":
                kwargs[key] = str(_resolve(str(value), base)) if value else ""
            elif key in SHARE_EXAMPLES:
                kwargs[key] = _shares(key, value)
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


def _shares(key: str, value: Any) -> tuple[tuple[str, float], ...]:
    """The config's ``grasp_types`` / ``finger_adjustments`` mapping (name -> share) as sorted pairs."""
    if not isinstance(value, dict):
        raise SynthConfigError(f"{key}: expected a mapping of name to share, e.g. {SHARE_EXAMPLES[key]}")
    return tuple(sorted((str(k), v) for k, v in value.items()))


def _file_sha256(path: str) -> str:
    """``sha256_file`` of a mesh, kept per file version: the digest is taken at every saved object group."""
    stat = Path(path).stat()
    return _sha256_of_version(path, stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=1024)
def _sha256_of_version(path: str, mtime_ns: int, size: int) -> str:
    del mtime_ns, size  # the cache key only
    return sha256_file(path)


def _resolve(path: str, base: Path | None) -> Path:
    p = Path(path).expanduser()
    return (p if p.is_absolute() or base is None else base / p).resolve()


def _own_objects(value: Any, base: Path | None) -> tuple[OwnObject, ...]:
    """The config's ``own_objects`` list -> ``OwnObject`` (paths resolved against ``base``)."""
    if not isinstance(value, list):
        raise SynthConfigError("own_objects: expected a list of mesh paths or mappings with a 'mesh' key")
    known = {f.name for f in dataclasses.fields(OwnObject)}
    out = []
    for i, item in enumerate(value):
        item = {"mesh": item} if isinstance(item, str) else item
        if not isinstance(item, dict) or "mesh" not in item:
            raise SynthConfigError(f"own_objects[{i}]: expected a mesh path or a mapping with a 'mesh' key")
        if unknown := sorted(set(item) - known):
            raise SynthConfigError(f"own_objects[{i}]: unknown keys {unknown}; known: {sorted(known)}")
        out.append(OwnObject(**(item | {"mesh": str(_resolve(str(item["mesh"]), base))})))
    return tuple(out)


def own_objects(config: SynthConfig) -> list[OwnObject]:
    """The config's own meshes: ``own_objects``, then the files of ``own_object_folder``."""
    folder = folder_objects(Path(config.own_object_folder), config.own_object_units) if config.own_object_folder else []
    return [*config.own_objects, *folder]


def _own_entries(config: SynthConfig, catalogue_ids: set[str]) -> dict[str, ObjectEntry]:
    """object id -> entry of every own mesh; ``SynthConfigError`` naming the field for an unusable one."""
    out: dict[str, ObjectEntry] = {}
    try:
        for i, obj in enumerate(own_objects(config)):
            field_ = f"own_objects[{i}]" if i < len(config.own_objects) else f"own_object_folder ({obj.mesh})"
            entry = own_entry(obj, field_)
            if entry.object_id in catalogue_ids or entry.object_id in out:
                raise SynthConfigError(f"{field_}.id: {entry.object_id!r} is already an object's id: give another id")
            out[entry.object_id] = entry
    except OwnObjectError as exc:
        raise SynthConfigError(str(exc)) from None
    return out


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
    if not isinstance(config.card_examples, int) or config.card_examples < 0:
        raise SynthConfigError(f"card_examples must be an integer >= 0, got {config.card_examples!r}")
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
    for key, known, what in (
        ("grasp_types", GRASP_TYPES, "grasp type"),
        ("finger_adjustments", ADJUSTMENTS, "kind"),
        ("use_motions", USE_MOTIONS, "kind"),
    ):
        for name, share in getattr(config, key):
            if name not in known:
                raise SynthConfigError(f"{key}: unknown {what} {name!r}; known: {', '.join(known)}")
            if not (isinstance(share, int | float) and share >= 0 and np.isfinite(share)):
                raise SynthConfigError(f"{key}.{name}: a share is a number >= 0, got {share!r}")
    if not sum(share for _, share in config.grasp_types) > 0:
        raise SynthConfigError("grasp_types: at least one share must be > 0")
    for key in ("finger_adjustments", "use_motions"):  # shares of all jobs; the rest do without
        if sum(share for _, share in getattr(config, key)) > 1.0 + 1e-9:
            raise SynthConfigError(f"{key}: the shares are of all jobs and must add up to <= 1")
    if config.own_object_units not in ("m", "cm", "mm"):
        raise SynthConfigError(f"own_object_units must be m, cm or mm, got {config.own_object_units!r}")
    if config.own_objects or config.own_object_folder:
        object_entries(config)  # every own mesh readable, its id free


@dataclass(frozen=True)
class Job:
    index: int
    sequence_id: str
    object_id: str
    split: str
    subject: int
    sides: tuple[str, ...]
    grasp_type: str = "power"
    finger_adjustment: str = ""  # grip.synth.adjust kind, "" for none
    use_motion: str = ""  # grip.synth.use kind, "" for a plain carry


def object_entries(config: SynthConfig) -> dict:
    """object id -> entry of every object the config uses (``objects``, or the whole catalogue, then the own
    meshes; with own meshes and no ``objects``, only those); ``SynthConfigError`` for unknown ones."""
    entries = {e.object_id: e for e in catalogue(config.random_objects)}
    own = _own_entries(config, set(entries))
    wanted = [*(config.objects or ([] if own else entries)), *own]
    entries |= own
    missing = [o for o in (*wanted, *config.test_objects, *config.validation_objects) if o not in entries]
    if missing:
        known = ", ".join(sorted(k for k in entries if not k.startswith("random_"))) + ", random_000 .. random_999"
        raise SynthConfigError(f"unknown object(s) {missing}; known: {known}")
    return {o: entries[o] for o in wanted}


def splits(config: SynthConfig) -> dict[str, str]:
    """object id -> split for every object the config uses."""
    pinned = {o: "test" for o in config.test_objects} | {o: "validation" for o in config.validation_objects}
    fractions = (config.test_fraction, config.validation_fraction)
    return {o: split_of(o, config.seed, fractions, pinned) for o in object_entries(config)}


def plan(config: SynthConfig) -> list[Job]:
    """The jobs of a config: objects cycle through a seeded permutation, so every object is used.

    Job ``i`` depends only on the seed and ``i``, so ``first_sequence: N`` plans exactly the jobs
    N.. that a config with more ``sequences`` would add (same objects, subjects, sides, splits). Its grasp type,
    finger adjustment and use motion come from draws of their own (``default_rng([seed, 5, i])``, ``[seed, 6, i]``,
    ``[seed, 7, i]``): the other draws are those of configs older than them.
    """
    entries = object_entries(config)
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
        kind = draw_type(dict(config.grasp_types), len(sides), np.random.default_rng([config.seed, 5, i]))
        adjust = draw_share(dict(config.finger_adjustments), np.random.default_rng([config.seed, 6, i]))
        use = draw_share(dict(config.use_motions), np.random.default_rng([config.seed, 7, i]))
        if not grasp_type(kind).holds:  # a touch or a push carries nothing: no use, no fingers adjusting
            adjust = use = ""
        if use == "turn" and len(sides) == 2:  # a turn in the hand is one hand's
            use = ""
        sequence_id = f"{object_id}_s{subject:02d}_{i:05d}"
        jobs.append(Job(i, sequence_id, object_id, split[object_id], subject, sides, kind, adjust, use))
    return jobs


def draw_share(shares: dict[str, float], rng: np.random.Generator) -> str:
    """A name of ``shares`` (name -> share of all jobs, summing to <= 1) with probability its share, "" (none)
    with the rest."""
    u, total = rng.uniform(), 0.0
    for name in sorted(shares):
        total += shares[name]
        if u < total:
            return name
    return ""


def subject_shape(config: SynthConfig, subject: int) -> np.ndarray:
    """(6,) the Anny phenotype of subject ``subject``."""
    rng = np.random.default_rng([config.seed, 3, subject])
    return np.array([rng.uniform(*getattr(config.phenotype, k)) for k in PHENOTYPE_KEYS])


def gate_config(config: SynthConfig) -> SequenceGateConfig:
    """The written-frame gates' settings of ``config`` (``grip.synth.gates.SequenceGateConfig``)."""
    return SequenceGateConfig(config.volume_frames, config.carried_checks, config.min_rule_share, config.min_hold_share)


def load_config(path: Path, **overrides: Any) -> SynthConfig:
    """A ``SynthConfig`` from a YAML file, with non-None ``overrides`` applied (validated).

    The file is parsed with ``yaml.safe_load`` (plain YAML only: a ``!!python/...`` tag is never
    constructed, let alone run); any problem with the file is one line of ``SynthConfigError`` naming it.
    """
    if not path.is_file():
        raise SynthConfigError(f"{path}: synth config not found")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    except (OSError, UnicodeDecodeError) as exc:
        raise SynthConfigError(f"{path}: synth config cannot be read ({exc})") from None
    except yaml.YAMLError as exc:
        raise SynthConfigError(f"{path}: not a plain YAML synth config ({_yaml_problem(exc)})") from None
    if not isinstance(data, dict):
        raise SynthConfigError(f"{path}: a synth config is a mapping of keys to values")
    try:
        config = SynthConfig.from_dict(data, base=path.resolve().parent)
    except SynthConfigError as exc:
        raise SynthConfigError(f"{path}: {exc}") from None
    except (TypeError, ValueError) as exc:  # e.g. a section that is not a mapping, a value of the wrong kind
        raise SynthConfigError(f"{path}: {type(exc).__name__}: {exc}") from None
    config = dataclasses.replace(config, **{k: v for k, v in overrides.items() if v is not None})
    validate(config)
    return config


def _yaml_problem(exc: yaml.YAMLError) -> str:
    """A YAML error in one line: what is wrong and where (line, column)."""
    problem = getattr(exc, "problem", None) or str(exc)
    mark = getattr(exc, "problem_mark", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    return " ".join(f"{problem}{where}".split())
