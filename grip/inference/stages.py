"""The pipeline one stage at a time, for the workflow's DAG (``grip predict-stage anet|cnet|rnet``).

Each stage reads a canonical sequence file and writes one, so the workflow can rerun exactly the
stages whose inputs changed (new CNet weights rerun CNet and what follows, not the sensors):

* ``anet``: the input arms denoised (``Pipeline.denoise``), fingers untouched;
* ``cnet``: CNet's hands from the stage-1 sensors already in the sequence's shard folder (the
  ``sensors`` rule), checked to be the sensor config the CNet file was trained with;
* ``rnet``: the proximity recomputed exactly on the file's hands (CNet's) and RNet's refinement.
  RNet reads CNet's hands as orthonormal rotations from the file, where the one-shot pipeline
  passes CNet's raw 6D: the two agree to the Gram-Schmidt step (tested).

The command (parser and handler) is in ``grip.inference.cli``, so ``grip --help`` imports none of this.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from grip.data.sequence import read_sequence, write_sequence
from grip.data.shards import iter_sequence
from grip.geometry.rotations import matrix_to_6d, sixd_to_matrix
from grip.inference.predict import (
    Pipeline,
    Prediction,
    body_for_weights,
    cnet_hands,
    denoise_arms,
    object_velocity,
    refine,
    sensor_config_of,
    sha256_file,
    upgraded_sequence,
)
from grip.mesh.cleaned import distance_for_mesh
from grip.models import load_model
from grip.sensors.features import compute_sensors
from grip.train.data import cnet_features, cnet_inputs, sensor_config_from_shards, sequence_windows


def _provenance(stage: str, weights: Path, source: Path) -> dict[str, str]:
    return {
        f"stage_{stage}_sha256": sha256_file(weights),
        f"stage_{stage}_source": str(source),
        "hands": "grip-predicted",
    }


def _write(seq, source: Path, prediction: Prediction, body, provenance: dict[str, str], out: Path) -> Path:
    """The upgraded sequence at ``out``, its object mesh path made relative to ``out``'s folder."""
    mesh = Path(seq.object_mesh)
    mesh = mesh if mesh.is_absolute() else source.parent / mesh
    relative = os.path.relpath(mesh.resolve(), out.resolve().parent)
    return write_sequence(upgraded_sequence(seq, prediction, body, provenance, relative), out)


def run_cnet(sequence: Path, shards: Path, cnet_path: Path, out: Path, batch_size: int = 1024) -> Path:
    """CNet's hands for ``sequence`` from its shard folder -> ``out``."""
    body = body_for_weights(cnet_path)
    wanted, stored = sensor_config_of(cnet_path), sensor_config_from_shards(shards)
    if wanted.digest() != stored.digest():
        raise ValueError(f"{shards}: sensors computed with {stored}, but {cnet_path} was trained on {wanted}")
    pipeline = Pipeline.from_files(cnet_path, body=body, batch_size=batch_size)
    seq = read_sequence(sequence)
    pipeline.check_sequence(seq)
    features = iter_sequence(shards, seq.sequence_id)
    windows = sequence_windows(features, cnet_features(pipeline.cnet.config, targets=False), future=1)
    hands6d = cnet_hands(pipeline.cnet, cnet_inputs(windows, pipeline.spec, pipeline.cnet.config), batch_size)
    hands = sixd_to_matrix(hands6d)
    prediction = Prediction(seq.sequence_id, hands, hands, None, None, pipeline.spec.arm_joints, {})
    return _write(seq, sequence, prediction, body, _provenance("cnet", cnet_path, sequence), out)


def run_rnet(sequence: Path, mesh: Path, rnet_path: Path, out: Path, batch_size: int = 1024) -> Path:
    """RNet's refinement of the hands in ``sequence`` (CNet's), proximity recomputed on them -> ``out``."""
    body = body_for_weights(rnet_path)
    sensor = sensor_config_of(rnet_path)
    rnet = load_model(rnet_path, body, sensor, kind="rnet")
    seq = read_sequence(sequence)
    rot = seq.joint_rotations(body.dtype)
    fingers = body.get_fingers(rot)  # (T, 2, 15, 3, 3): CNet's hands
    distance = distance_for_mesh(mesh)
    proximity = compute_sensors(body, seq, distance, sensor, fingers=fingers, ambient=False).proximity
    body6d = matrix_to_6d(rot).numpy().astype(np.float32)
    refined = refine(rnet, body6d, matrix_to_6d(fingers.float()), seq.shape, proximity, batch_size)
    hands = sixd_to_matrix(refined)
    prediction = Prediction(seq.sequence_id, hands, fingers.float(), None, proximity, (), {})
    return _write(seq, sequence, prediction, body, _provenance("rnet", rnet_path, sequence), out)


def run_anet(sequence: Path, mesh: Path, anet_path: Path, out: Path) -> Path:
    """ANet's denoised arms for ``sequence`` (fingers untouched) -> ``out``."""
    body = body_for_weights(anet_path)
    sensor = sensor_config_of(anet_path)
    anet = load_model(anet_path, body, sensor, kind="anet")
    seq = read_sequence(sequence)
    distance = distance_for_mesh(mesh)
    sensors = compute_sensors(body, seq, distance, sensor, ambient=False)
    arm_joints = list(anet.spec.arm_joints)
    arms = seq.joint_rotations(joints=arm_joints).float()
    velocity = object_velocity(seq.object_transl, seq.fps)
    denoised = denoise_arms(anet, arms, seq.shape, sensors.proximity, sensors.future, velocity)
    rot = seq.joint_rotations(body.dtype)
    fingers = body.get_fingers(rot).float()
    prediction = Prediction(seq.sequence_id, fingers, fingers, denoised, None, tuple(arm_joints), {})
    return _write(seq, sequence, prediction, body, _provenance("anet", anet_path, sequence), out)
