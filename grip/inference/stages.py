"""The pipeline one stage at a time, for the workflow's DAG (``grip predict-stage anet|cnet|rnet``).

Each stage reads a canonical sequence file and writes one, so the workflow can rerun exactly the
stages whose inputs changed (new CNet weights rerun CNet and what follows, not the sensors). Each
runs the ``Pipeline``'s own stage method on a pipeline of its one model file (``Pipeline.for_stage``):

* ``anet``: the input arms denoised (``Pipeline.denoise``), fingers untouched;
* ``cnet``: CNet's hands (``Pipeline.cnet_hands``) from the stage-1 sensors already in the
  sequence's shard folder (the ``sensors`` rule), checked to be the sensor config the CNet file
  was trained with;
* ``rnet``: the proximity recomputed exactly on the file's hands (CNet's; ``Pipeline.proximity_of``),
  RNet's refinement (``Pipeline.refine_hands``) and, when configured, the contact projection
  (``Pipeline.project_hands``). RNet reads CNet's hands as orthonormal
  rotations from the file, where the one-shot pipeline passes CNet's raw 6D: the two agree to the
  Gram-Schmidt step and the file's float32 axis-angles (``tests/test_stage_chain.py``).

The command (parser and handler) is in ``grip.inference.cli``, so ``grip --help`` imports none of this.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from grip.body.base import BodyModel
from grip.data.sequence import Sequence, read_sequence, write_sequence
from grip.data.shards import iter_sequence
from grip.files import portable_path
from grip.geometry.rotations import matrix_to_6d, sixd_to_matrix
from grip.inference.pipeline import Pipeline
from grip.inference.projection import ProjectionConfig
from grip.inference.steps import Prediction
from grip.inference.upgrade import upgraded_sequence
from grip.mesh.cleaned import distance_for_mesh
from grip.sensors.precompute import sensor_config_from_shards


def _provenance(stage: str, pipeline: Pipeline, source: Path) -> dict[str, str]:
    return {
        f"stage_{stage}_sha256": pipeline.weights_sha256[stage],
        f"stage_{stage}_weights_verified": "true" if pipeline.weights_verified else "false",
        f"stage_{stage}_source": portable_path(source),
        **({f"stage_{stage}_mirror": pipeline.mirror} if stage != "anet" else {}),
        "hands": "grip-predicted",
    }


def _write(
    seq: Sequence, source: Path, prediction: Prediction, body: BodyModel, provenance: dict[str, str], out: Path
) -> Path:
    """The upgraded sequence at ``out``, its object mesh path made relative to ``out``'s folder."""
    mesh = Path(seq.object_mesh)
    mesh = mesh if mesh.is_absolute() else source.parent / mesh
    relative = portable_path(mesh, out.parent)  # absolute when outside the checkout: the same in any checkout
    return write_sequence(upgraded_sequence(seq, prediction, body, provenance, relative), out)


def run_cnet(
    sequence: Path,
    shards: Path,
    cnet_path: Path,
    out: Path,
    batch_size: int = 1024,
    allow_unverified: bool = False,
    smplx_dir: Path | None = None,
    mirror: str = "none",
) -> Path:
    """CNet's hands for ``sequence`` from its shard folder -> ``out`` (``allow_unverified``, ``smplx_dir``,
    ``mirror``: see ``Pipeline.for_stage``)."""
    pipeline = Pipeline.for_stage("cnet", cnet_path, batch_size, allow_unverified, smplx_dir, mirror=mirror)
    wanted, stored = pipeline.sensor_config, sensor_config_from_shards(shards)
    if wanted.digest() != stored.digest():
        raise ValueError(f"{shards}: sensors computed with {stored}, but {cnet_path} was trained on {wanted}")
    seq = read_sequence(sequence)
    pipeline = pipeline.for_sequence(seq, smplx_dir)
    pipeline.check_sequence(seq)
    hands = sixd_to_matrix(pipeline.cnet_hands(iter_sequence(shards, seq.sequence_id)))
    prediction = Prediction(seq.sequence_id, hands, hands, None, None, pipeline.spec.arm_joints, {})
    return _write(seq, sequence, prediction, pipeline.body, _provenance("cnet", pipeline, sequence), out)


def run_rnet(
    sequence: Path,
    mesh: Path,
    rnet_path: Path,
    out: Path,
    batch_size: int = 1024,
    allow_unverified: bool = False,
    smplx_dir: Path | None = None,
    projection: ProjectionConfig | None = None,
    mirror: str = "none",
) -> Path:
    """RNet's refinement of the hands in ``sequence`` (CNet's), proximity recomputed on them, then the contact
    projection with ``projection`` (None: none) -> ``out``; ``mirror`` as in ``Pipeline``."""
    seq = read_sequence(sequence)
    pipeline = Pipeline.for_stage("rnet", rnet_path, batch_size, allow_unverified, smplx_dir, projection, mirror)
    pipeline = pipeline.for_sequence(seq, smplx_dir)
    body, distance = pipeline.body, distance_for_mesh(mesh)
    rot = seq.joint_rotations(body.dtype)
    fingers = body.get_fingers(rot)  # (T, 2, 15, 3, 3): CNet's hands
    proximity = pipeline.proximity_of(seq, distance, pipeline.rig(seq.shape), fingers)
    body6d = matrix_to_6d(rot).numpy().astype(np.float32)
    hands = sixd_to_matrix(pipeline.refine_hands(body6d, matrix_to_6d(fingers.float()), seq.shape, proximity))
    hands, report = pipeline.project_hands(seq, hands, distance)
    prediction = Prediction(seq.sequence_id, hands, fingers.float(), None, proximity, (), {}, projection=report)
    provenance = _provenance("rnet", pipeline, sequence)
    if pipeline.projection is not None:
        provenance |= {
            "stage_rnet_projection": json.dumps(pipeline.projection.config.to_json(), sort_keys=True),
            "stage_rnet_projection_report": json.dumps(report.reproducible(), sort_keys=True),
        }
    return _write(seq, sequence, prediction, body, provenance, out)


def run_anet(
    sequence: Path,
    mesh: Path,
    anet_path: Path,
    out: Path,
    allow_unverified: bool = False,
    smplx_dir: Path | None = None,
) -> Path:
    """ANet's denoised arms for ``sequence`` (fingers untouched) -> ``out``."""
    seq = read_sequence(sequence)
    pipeline = Pipeline.for_stage("anet", anet_path, allow_unverified=allow_unverified, smplx_dir=smplx_dir)
    pipeline = pipeline.for_sequence(seq, smplx_dir)
    body = pipeline.body
    denoised = pipeline.denoise(seq, distance_for_mesh(mesh), pipeline.rig(seq.shape))
    fingers = body.get_fingers(seq.joint_rotations(body.dtype)).float()
    prediction = Prediction(seq.sequence_id, fingers, fingers, denoised, None, pipeline.spec.arm_joints, {})
    return _write(seq, sequence, prediction, body, _provenance("anet", pipeline, sequence), out)
