"""Precompute sensor features of many sequences into HDF5 shards (the ``sensors`` stage).

Per sequence the shard holds ``grip.sensors.features.sequence_features``: the sensor features
plus what training and inference read next to them: the body's joint rotations in 6D
(``body_rot6d`` (T, J, 6)), and the ground-truth finger rotations in 6D where the
file has them (``hands_gt_rot6d`` (T, 2, 15, 6)). Distance structures are built once
per cleaned mesh and cached under ``cache_dir()/grip/distance`` by mesh hash. The shard
folder's provenance names the sensor config (``sensor_config_from_shards`` reads it back).
"""

from __future__ import annotations

import ast
import json
import logging
from dataclasses import asdict, dataclass, field
from pathlib import Path

from tqdm import tqdm

from grip.body import BodyModel, load_body_model
from grip.data.sequence import Sequence, SequenceFormatError, read_sequence, read_sequence_id
from grip.data.shards import ShardConfig, ShardFormatError, ShardWriter, read_index
from grip.files import sha256_file
from grip.geometry.distance import MeshDistance
from grip.mesh.cleaned import distance_for_mesh
from grip.sensors.features import SensorConfig, sequence_features

__all__ = [
    "PrecomputeReport",
    "precompute_shards",
    "resolve_mesh",
    "sensor_config_from_shards",
    "sequence_features",
    "unindexed",
]

log = logging.getLogger(__name__)


@dataclass
class PrecomputeReport:
    """What a precompute run did: written shards, sequences done and failed (with reasons)."""

    shards: list[str] = field(default_factory=list)
    done: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)


def resolve_mesh(seq: Sequence, seq_path: Path, override: Path | None = None) -> Path:
    """The cleaned mesh of a sequence: ``override``, else ``object_mesh`` relative to the file's folder."""
    mesh = override if override is not None else Path(seq.object_mesh)
    if override is None and not mesh.is_absolute():
        mesh = seq_path.parent / mesh
    if not mesh.is_file():
        raise SequenceFormatError(seq_path, "object/mesh", f"mesh file {mesh} does not exist")
    return mesh


def sensor_config_from_shards(folder: str | Path) -> SensorConfig:
    """The sensor config a shard folder was computed with (its provenance), checked against its digest."""
    provenance = read_index(folder)["provenance"]
    text = provenance["sensor_config_json"]
    try:
        values = json.loads(text)
    except json.JSONDecodeError:  # written as a Python dict repr: literals only, never evaluated as code
        values = ast.literal_eval(text)
    config = SensorConfig(**values)
    if config.digest() != provenance["sensor_config"]:
        raise ValueError(f"{folder}: sensor config {values} does not match its digest {provenance['sensor_config']}")
    return config


def unindexed(sequence_paths: list[Path], folder: Path) -> list[Path]:
    """The sequence files whose id is in no shard index under ``folder`` (a shard folder, or a folder of
    them; none yet: all of them): what an extension of a training set still needs. Files whose id cannot
    be read are kept, so that the precompute reports them."""
    try:
        done = set(read_index(folder)["sequences"])
    except ShardFormatError:
        done = set()
    kept = []
    for path in sequence_paths:
        try:
            sequence_id = read_sequence_id(path)
        except SequenceFormatError:
            sequence_id = None
        if sequence_id not in done:
            kept.append(path)
    return kept


def precompute_shards(
    sequence_paths: list[Path],
    out_dir: Path,
    config: SensorConfig | None = None,
    mesh_override: Path | None = None,
    shard_config=None,
    body: BodyModel | None = None,
    progress: bool = True,
    smplx_dir: Path | None = None,
) -> PrecomputeReport:
    """Sensors of every sequence into shards under ``out_dir``; a bad sequence is reported and skipped.

    ``body``: a model to use for every sequence (default: each file's own, Anny or SMPL-X from
    ``smplx_dir``).
    """
    config = config or SensorConfig()
    report = PrecomputeReport()
    distances: dict[Path, MeshDistance] = {}
    provenance = {"sensor_config": config.digest(), "sensor_config_json": str(asdict(config))}
    with ShardWriter(out_dir, shard_config or ShardConfig(), provenance=provenance) as writer:
        for path in tqdm(sequence_paths, desc="sensors", unit="seq", disable=not progress):
            path = Path(path)
            try:
                seq = read_sequence(path)
                if body is None or body.name != seq.body_model or getattr(body, "gender", seq.gender) != seq.gender:
                    body = load_body_model(seq.body_model, model_dir=smplx_dir, gender=seq.gender)
                mesh = resolve_mesh(seq, path, mesh_override)
                if mesh not in distances:
                    distances[mesh] = distance_for_mesh(mesh)
                features = sequence_features(body, seq, distances[mesh], config)
            except (SequenceFormatError, ValueError, OSError) as exc:  # SmplxModelError is an OSError
                report.failed[str(path)] = str(exc)
                log.error("sensors: %s", exc)
                continue
            attrs = {
                "source": str(path),
                "input_sha256": sha256_file(path, chars=16),
                "mesh": str(mesh),
                "mesh_sha256": sha256_file(mesh, chars=16),
                "object_id": seq.object_id,
                "fps": str(seq.fps),
            }
            writer.add(seq.sequence_id, features, attrs)
            report.done.append(seq.sequence_id)
        shards = writer.close()
    report.shards = [str(p) for p in shards]
    return report
