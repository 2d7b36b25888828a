"""Hand predictors for the evaluation tables: ground truth, template input hands, nearest-neighbour retrieval,
the project's inference pipeline (``grip.inference.Pipeline``) and RNet alone as the refiner of the
perturbation benchmark.

A ``Predictor`` maps a sequence and its object's ``MeshDistance`` to (T, 2, 15, 3, 3) finger rotations
(hands ordered (left, right), canonical finger order).

Nearest neighbour: every training frame in a shard folder is a key made of its stage-1 sensor features,
the proximity (2 x 99) and ambient (2 x A) values of both hands, and a value, its ground-truth hands
(``hands_gt_rot6d``). The two feature blocks are scaled by 1 / sqrt(their size) so that each weighs the
same in the Euclidean distance (unscaled, the 2048 ambient values would drown the 198 proximity ones). A
query frame's features are computed as the shards' were (their ``SensorConfig``) and rounded to the
shards' stored dtypes, so a frame that is itself in the shards finds its own key at distance 0. Keys
are kept as float16 (GRAB's ~330K training frames: 1.5 GB). The search is brute force: ``torch.cdist``
(matrix-product form, fast but inexact by ~1e-4) over chunks of keys keeps ``CANDIDATES`` candidates per
query, which are then re-ranked by their exact distance.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from grip.body.base import BodyModel
from grip.data.posing import ground_truth_fingers, sequence_fingers
from grip.data.sequence import Sequence
from grip.data.shards import iter_sequence, list_sequences, read_index
from grip.geometry.distance import MeshDistance
from grip.geometry.rotations import matrix_to_6d, sixd_to_matrix
from grip.inference import Pipeline, body_rot6d, replace_joints, with_rotvec
from grip.inference.projection import ProjectionConfig
from grip.sensors.features import compute_sensors
from grip.sensors.precompute import sensor_config_from_shards

Predictor = Callable[[Sequence, MeshDistance], np.ndarray]
KEY_FEATURES = ("proximity", "ambient")
VALUE_FEATURE = "hands_gt_rot6d"
KEY_DTYPE = np.float16
CANDIDATES = 16


def ground_truth(seq: Sequence, distance: MeshDistance) -> np.ndarray:
    """The sequence's own ground-truth fingers (T, 2, 15, 3, 3): the upper bound row of the tables."""
    return ground_truth_fingers(seq)


def template_hands(body: BodyModel, kind: str) -> Predictor:
    """A predictor that returns the body model's "flat" (identity) or "mean" hand at every frame."""
    templates = {"flat": body.flat_hand, "mean": body.mean_hand}
    if kind not in templates:
        raise ValueError(f"template hands are 'flat' or 'mean', got {kind!r}")
    hand = templates[kind]().double().numpy()

    def predict(seq: Sequence, distance: MeshDistance) -> np.ndarray:
        return np.broadcast_to(hand, (seq.n_frames, 2, 15, 3, 3)).copy()

    return predict


class NearestNeighbour:
    """Retrieval baseline: copy the hands of the training frame with the closest stage-1 sensor features."""

    def __init__(
        self, body: BodyModel, shard_dir: str | Path, chunk: int = 8192, sequences: list[str] | None = None
    ) -> None:
        """Load the keys and values of every frame of ``sequences`` (default: all) from ``shard_dir``.

        Pass the training split only: a test frame in the database would retrieve itself.
        """
        self.body, self.chunk = body, chunk
        self.shard_dir = Path(shard_dir)
        self.sensor_config = sensor_config_from_shards(self.shard_dir)
        stored = read_index(self.shard_dir)["features"]
        missing = [name for name in (*KEY_FEATURES, VALUE_FEATURE) if name not in stored]
        if missing:
            raise ValueError(f"{self.shard_dir}: the shards lack {missing} (nearest neighbour needs ground truth)")
        self.dtypes = {name: np.dtype(stored[name]["dtype"]) for name in KEY_FEATURES}
        keys, values, self.sources = [], [], []
        for sequence_id, n_frames in list_sequences(self.shard_dir).items():
            if sequences is not None and sequence_id not in set(sequences):
                continue
            features = iter_sequence(self.shard_dir, sequence_id, [*KEY_FEATURES, VALUE_FEATURE])
            keys.append(self.key(features))
            values.append(features[VALUE_FEATURE])
            self.sources.extend((sequence_id, t) for t in range(n_frames))
        if not keys:
            raise ValueError(f"{self.shard_dir}: no training frames")
        self.keys = torch.from_numpy(np.concatenate(keys))  # (N, D) float16
        self.values = np.concatenate(values)  # (N, 2, 15, 6)

    def key(self, features: dict[str, np.ndarray]) -> np.ndarray:
        """(T, D) keys of features ``proximity`` (T, 2, 99), ``ambient`` (T, 2, A), in the shards' precision."""
        blocks = []
        for name in KEY_FEATURES:
            block = np.asarray(features[name]).astype(self.dtypes[name]).astype(np.float32)
            block = block.reshape(len(block), -1)
            blocks.append(block / np.sqrt(block.shape[1]))
        return np.concatenate(blocks, axis=1).astype(KEY_DTYPE)

    def search(self, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Q, D) keys -> (Q,) index of the nearest training frame and (Q,) its exact Euclidean distance."""
        q = torch.from_numpy(np.asarray(queries, dtype=np.float32))
        approx = torch.zeros(len(q), 0)
        candidates = torch.zeros(len(q), 0, dtype=torch.long)
        for start in range(0, len(self.keys), self.chunk):
            d = torch.cdist(q, self.keys[start : start + self.chunk].float())
            d, i = d.topk(min(CANDIDATES, d.shape[1]), dim=1, largest=False)
            approx, order = torch.cat([approx, d], dim=1).sort(dim=1)
            candidates = torch.cat([candidates, i + start], dim=1).gather(1, order)[:, :CANDIDATES]
            approx = approx[:, :CANDIDATES]
        exact = (self.keys[candidates].float() - q[:, None]).norm(dim=-1)  # (Q, K)
        best, k = exact.min(dim=1)
        return candidates.gather(1, k[:, None])[:, 0].numpy(), best.numpy()

    def query_features(self, seq: Sequence, distance: MeshDistance) -> dict[str, np.ndarray]:
        """Stage-1 sensor features of a sequence, computed with the shards' sensor config."""
        sensors = compute_sensors(self.body, seq, distance, self.sensor_config)
        return {"proximity": sensors.proximity, "ambient": sensors.ambient}

    def __call__(self, seq: Sequence, distance: MeshDistance) -> np.ndarray:
        """(T, 2, 15, 3, 3) the retrieved training frames' ground-truth fingers."""
        index, _ = self.search(self.key(self.query_features(seq, distance)))
        return sixd_to_matrix(torch.from_numpy(self.values[index]).double()).numpy()


def pipeline_predictors(
    cnet: Path, rnet: Path | None, variants: dict[str, Path], body: BodyModel, allow_unverified: bool = False
) -> dict[str, Predictor]:
    """Rows of the project's inference pipeline (``grip.inference.Pipeline``; every file verified,
    ``grip.models.verify``, unless ``allow_unverified``).

    "CNet": the CNet-only pipeline; "CNet+RNet": with ``rnet``; "CNet+RNet+projection": then the default
    contact projection (``grip.inference.projection``: what ``grip predict`` and the workflow write); one
    CNet-only row per variant (ablations). Each row is its own pipeline, so its runtime is that of its
    stages alone.
    """

    def row(cnet_path: Path, rnet_path: Path | None, projection: ProjectionConfig | None = None) -> Predictor:
        pipeline = Pipeline.from_files(
            cnet_path, rnet_path, body=body, allow_unverified=allow_unverified, projection=projection
        )

        def predict(seq: Sequence, distance: MeshDistance) -> np.ndarray:
            return pipeline.predict_sequence(seq, distance).hands.double().numpy()

        return predict

    rows = {"CNet": row(cnet, None)}
    if rnet is not None:
        rows["CNet+RNet"] = row(cnet, rnet)
        rows["CNet+RNet+projection"] = row(cnet, rnet, ProjectionConfig())
    return rows | {name: row(path, None) for name, path in variants.items()}


def rnet_refiner(cnet: Path, rnet: Path, body: BodyModel, allow_unverified: bool = False) -> Predictor:
    """RNet alone on the sequence's own input fingers (``seq.pose``), with the proximity recomputed on them:
    the refinement of the perturbation benchmark (RNet was trained on perturbed ground truth)."""
    pipeline = Pipeline.from_files(cnet, rnet, body=body, allow_unverified=allow_unverified)

    def predict(seq: Sequence, distance: MeshDistance) -> np.ndarray:
        pipeline.check_sequence(seq)
        rig = pipeline.rig(seq.shape)
        hands6d = matrix_to_6d(torch.as_tensor(sequence_fingers(seq, body), dtype=torch.float32))
        proximity = pipeline.recomputed_proximity(seq, distance, rig, hands6d)
        refined = pipeline.refine_hands(body_rot6d(seq.joint_rotvec()), hands6d, seq.shape, proximity)
        return sixd_to_matrix(refined).double().numpy()

    return predict


def anet_refiner(
    cnet: Path, anet: Path, body: BodyModel, allow_unverified: bool = False
) -> Callable[[Sequence, MeshDistance], Sequence]:
    """ANet on the sequence's own arms: the translation refinement of the perturbation benchmark (the paper
    refines hand translation with ANet, finger rotations with RNet). Returns the sequence with denoised arms."""
    pipeline = Pipeline.from_files(cnet, None, anet, body=body, allow_unverified=allow_unverified)

    def refine_arms(seq: Sequence, distance: MeshDistance) -> Sequence:
        pipeline.check_sequence(seq)
        arms = pipeline.denoise(seq, distance, pipeline.rig(seq.shape))
        return with_rotvec(seq, replace_joints(seq.joint_rotvec(), pipeline.spec.arm_joints, arms))

    return refine_arms
