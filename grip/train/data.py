"""Batches for the three networks, read from feature shards (``grip.data.shards``).

Windows are read with ``ShardDataset(past=0, future=k)``; what each network reads of them (the
feature names, the windows, the named inputs) is ``grip.models.inputs``, shared with inference.

RNet's inputs need the proximity recomputed on the hands it refines, which needs the
object's distance field and the world pose of each frame: ``rnet_inputs_from_cnet`` does that
in a separate pass (CNet over every frame of every sequence, plus ground truth with perturbed
fingers) and writes an RNet shard folder that ``rnet_dataset`` reads.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import torch
from tqdm import tqdm

from grip.body.base import BodyModel
from grip.data.sequence import read_sequence
from grip.data.shards import ShardConfig, ShardDataset, ShardWriter, iter_sequence, read_index
from grip.files import sha256_file
from grip.geometry.rotations import axis_angle_to_6d, sixd_to_axis_angle, sixd_to_matrix
from grip.mesh.cleaned import distance_for_mesh
from grip.models.anet import ANet
from grip.models.cnet import CNet
from grip.models.config import ANetConfig, CNetConfig, InputSpec, SpecMismatchError, check_equal
from grip.models.inputs import (
    ANET_FEATURES,
    GT_FEATURES,
    RNET_FEATURES,
    anet_inputs,
    cnet_features,
    cnet_inputs,
    sequence_windows,
)
from grip.sensors.features import compute_sensors, sensor_rig
from grip.sensors.mirror import MIRRORED_FEATURES, mirror_features
from grip.sensors.precompute import sensor_config_from_shards

__all__ = [
    "RNET_VARIANTS",
    "anet_batch",
    "anet_dataset",
    "arm_noise_std",
    "check_shards_fit",
    "cnet_dataset",
    "cnet_targets",
    "mirrored_share",
    "perturb_rot6d",
    "rnet_dataset",
    "rnet_inputs_from_cnet",
    "rnet_sequences",
]

RNET_VARIANTS = ("cnet", "perturbed")


# -- shards and their settings --------------------------------------------------------------------


def check_shards_fit(folder: str | Path, spec: InputSpec) -> None:
    """The shards' body features have the spec's joint count and shape size; SpecMismatchError otherwise."""
    features = read_index(folder)["features"]
    where = f"{folder}: shards"
    joints = features["body_rot6d"]["shape"][0]
    if joints != spec.n_joints:
        raise SpecMismatchError(where, "n_joints (body_rot6d)", joints, spec.n_joints)
    shape = features["body_shape"]["shape"][0]
    if shape != spec.shape_dim:
        raise SpecMismatchError(where, "shape_dim (body_shape)", shape, spec.shape_dim)


# -- every network: mirrored windows -----------------------------------------------------------------


def mirrored_share(
    batch: dict[str, torch.Tensor], share: float, generator: torch.Generator, body: BodyModel
) -> dict[str, torch.Tensor]:
    """``batch`` with each window, with probability ``share``, replaced by its mirror image
    (``grip.sensors.mirror``: the left hand's sensors and targets become the right's, and the other way
    round); keys that are not features (``frame``) are kept. ``share`` 0 draws nothing from ``generator``."""
    if share <= 0.0:
        return batch
    size = next(iter(batch.values())).shape[0]
    rows = torch.rand(size, generator=generator) < share
    if not rows.any():
        return batch
    names = [name for name in batch if name in MIRRORED_FEATURES]
    rows = rows.to(batch[names[0]].device)
    mirrored = mirror_features({name: batch[name][rows] for name in names}, body)
    out = dict(batch)
    for name in names:
        out[name] = batch[name].clone()
        out[name][rows] = mirrored[name]
    return out


# -- CNet --------------------------------------------------------------------------------------------


def cnet_dataset(
    folder: str | Path, config: CNetConfig, sequences: list[str], cache_bytes: int = 64 << 20
) -> ShardDataset:
    return ShardDataset(folder, cnet_features(config), past=0, future=1, sequences=sequences, cache_bytes=cache_bytes)


def cnet_targets(window: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
    """Ground-truth hands (B, 2, 2, 15, 6) and sample distances (B, 2, 2, 99) of frames t and t+1."""
    return window["hands_gt_rot6d"][:, :2], window["proximity_gt_sd"][:, :2]


# -- RNet --------------------------------------------------------------------------------------------


def perturb_rot6d(rot6d: torch.Tensor, std: torch.Tensor | float, generator: torch.Generator) -> torch.Tensor:
    """(..., 6) rotations with Gaussian noise of ``std`` (rad, broadcast over (..., 3)) added to their axis-angle."""
    rotvec = sixd_to_axis_angle(rot6d.double())
    noise = torch.randn(rotvec.shape, generator=generator, dtype=torch.float64) * torch.as_tensor(std)
    return axis_angle_to_6d(rotvec + noise).to(rot6d.dtype)


def rnet_inputs_from_cnet(
    cnet: CNet,
    shard_dir: str | Path,
    out_dir: str | Path,
    body: BodyModel,
    sequences: list[str] | None = None,
    n_perturbed: int = 1,
    noise_std: float = 0.3,
    seed: int = 0,
    progress: bool = True,
) -> list[str]:
    """Write RNet's training inputs for the sequences of a shard folder into a new shard folder.

    For every sequence ``s`` (default: all in ``shard_dir``), the RNet folder gets ``s@cnet``
    (CNet's hands at every frame, ``CNet.predict_hands`` in eval mode) and ``s@perturbed<k>`` for
    k < ``n_perturbed`` (the ground-truth fingers with Gaussian noise of ``noise_std`` rad on
    their axis-angles, one draw per frame, seeded). Each holds ``hands_in_rot6d`` (T, 2, 15, 6),
    ``proximity_in`` (T, 2, 99) = exp(-w d) of the samples of THOSE hands, recomputed exactly
    against the object (the sequence file and cleaned mesh recorded in the shard attributes),
    plus ``body_rot6d``, ``body_shape`` and the ground truth copied from the shards.

    Returns the written RNet sequence ids.
    """
    sensor = sensor_config_from_shards(shard_dir)
    spec = InputSpec.from_body(body, sensor)
    check_equal(f"{shard_dir}: CNet input spec vs the shards' body and sensors", cnet.spec.to_json(), spec.to_json())
    index = read_index(shard_dir)
    sequences = list(index["sequences"]) if sequences is None else sequences
    generator = torch.Generator().manual_seed(seed)
    provenance = {
        "sensor_config": sensor.digest(),
        "sensor_config_json": json.dumps(asdict(sensor)),
        "source_shards": str(shard_dir),
        "n_perturbed": str(n_perturbed),
        "noise_std": str(noise_std),
    }
    written = []
    cnet.eval()
    config = ShardConfig(half_precision=("proximity_in",))
    with ShardWriter(out_dir, config, provenance=provenance) as writer:
        for sid in tqdm(sequences, desc="rnet inputs", unit="seq", disable=not progress):
            attrs = index["sequences"][sid]["attrs"]
            features = iter_sequence(shard_dir, sid, cnet_features(cnet.config))
            if sha256_file(Path(attrs["source"]), chars=16) != attrs["input_sha256"]:
                raise ValueError(f"{attrs['source']}: the sequence file changed since the shards were computed")
            seq = read_sequence(attrs["source"])
            distance = distance_for_mesh(Path(attrs["mesh"]))
            rig = sensor_rig(body, seq.shape, sensor)
            gt = torch.from_numpy(features["hands_gt_rot6d"])
            windows = sequence_windows(features, cnet_features(cnet.config, targets=False), future=1)
            hands = {"cnet": cnet.predict_hands(cnet_inputs(windows, cnet.spec, cnet.config))}
            hands |= {f"perturbed{k}": perturb_rot6d(gt, noise_std, generator) for k in range(n_perturbed)}
            common = {name: features[name] for name in ("body_rot6d", "body_shape", *GT_FEATURES)}
            for variant, rot6d in hands.items():
                fingers = sixd_to_matrix(rot6d.to(body.dtype))
                sensed = compute_sensors(body, seq, distance, sensor, fingers=fingers, rig=rig, ambient=False)
                item = {"hands_in_rot6d": rot6d.numpy(), "proximity_in": sensed.proximity, **common}
                writer.add(f"{sid}@{variant}", item, {"source_sequence": sid, "variant": variant.rstrip("0123456789")})
                written.append(f"{sid}@{variant}")
    return written


def rnet_sequences(folder: str | Path, source_ids: list[str], variants: tuple[str, ...] = RNET_VARIANTS) -> list[str]:
    """RNet folder ids of the given source sequences and variants ("cnet", "perturbed"), in folder order."""
    wanted = set(source_ids)
    return [
        sid
        for sid, entry in read_index(folder)["sequences"].items()
        if entry["attrs"]["source_sequence"] in wanted and entry["attrs"]["variant"] in variants
    ]


def rnet_dataset(folder: str | Path, sequences: list[str], cache_bytes: int = 64 << 20) -> ShardDataset:
    return ShardDataset(folder, RNET_FEATURES, past=0, future=0, sequences=sequences, cache_bytes=cache_bytes)


# -- ANet --------------------------------------------------------------------------------------------


def anet_dataset(
    folder: str | Path, config: ANetConfig, sequences: list[str], cache_bytes: int = 64 << 20
) -> ShardDataset:
    future = config.n_frames - 1
    return ShardDataset(folder, ANET_FEATURES, past=0, future=future, sequences=sequences, cache_bytes=cache_bytes)


def arm_noise_std(spec: InputSpec, per_arm: tuple[float, ...]) -> torch.Tensor:
    """(K, 1) noise std per arm joint (``per_arm`` for one arm's denoise joints, repeated for both arms)."""
    if 2 * len(per_arm) != spec.n_arm_joints:
        raise ValueError(
            f"arm noise has {len(per_arm)} values per arm, the body model denoises {spec.n_arm_joints // 2}"
        )
    return torch.tensor(per_arm * 2, dtype=torch.float64)[:, None]


def anet_batch(
    window: dict[str, torch.Tensor],
    model: ANet,
    std: torch.Tensor,
    generator: torch.Generator,
    scale: tuple[float, float] = (1.0, 1.0),
) -> tuple[dict[str, torch.Tensor], torch.Tensor, torch.Tensor]:
    """ANet windows (B, F, ...) -> named inputs, the input rotations (B, F, K, 3, 3) the corrections apply to,
    and the ground truth (B, F, K, 3, 3). Gaussian axis-angle noise of ``std`` (K, 1) rad, times a factor drawn
    per window from U(``scale``), goes on frames 1 .. F-1, and on frame 0 too when the model's
    ``current_frame`` is "noisy"."""
    spec, frames = model.spec, model.config.n_frames
    gt6d = window["body_rot6d"][:, :, torch.as_tensor(spec.arm_joints)]  # (B, F, K, 6)
    lo, hi = scale
    factor = lo + (hi - lo) * torch.rand((gt6d.shape[0], 1, 1, 1), generator=generator, dtype=torch.float64)
    first = 0 if model.config.current_frame == "noisy" else 1
    noisy = perturb_rot6d(gt6d[:, first:].cpu(), std * factor, generator).to(gt6d.device)
    noisy6d = torch.cat([gt6d[:, :first], noisy], dim=1)
    rot = sixd_to_matrix(noisy6d)
    inputs = anet_inputs(
        noisy6d[:, 0],
        rot,
        window["body_shape"][:, 0],
        window["proximity"][:, :2],
        window["future"][:, 0, :, : frames - 1, 1],
        window["object_velocity"][:, :frames],
    )
    return inputs, rot, sixd_to_matrix(gt6d)
