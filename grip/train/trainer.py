"""Training: one generic loop (``fit``) and the CNet, RNet and ANet trainers built on it.

The loop: Adam (lr 1e-3), batches of 256, ReduceLROnPlateau (factor 0.2, patience 8) and early
stopping (patience 16) on the validation metric (vertex error in mm for CNet and RNet, mean
arm-joint angle error in degrees for ANet), at most ``max_epochs``. Per epoch it writes, into
``out_dir``:

* ``model.safetensors``: the best weights so far (a model file, ``grip.models.load_model``);
* ``train_state.safetensors``: everything to resume (weights, Adam state, scheduler, RNG
  states, history, configs), written atomically (temporary name, then rename);
* ``log.csv`` (one row per epoch, rewritten from the stored history) and ``curves.png``.

``resume=True`` continues from ``train_state.safetensors`` and, on the same device and thread
count, reproduces the uninterrupted run bit for bit: the epoch permutation and any training
noise come from one seeded generator whose state is saved, dropout's global RNG state is saved,
and nothing nondeterministic runs on CPU. A run whose stored configs, input spec or sequence
ids differ from the new call is refused (only ``max_epochs``, ``device``, ``num_workers`` and
``pin_memory`` may change).
"""

from __future__ import annotations

import csv
import logging
import math
import os
import random
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib.figure
import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader, Dataset
from tqdm import tqdm

from grip.body.base import BodyModel
from grip.geometry.rotations import sixd_to_matrix
from grip.models.anet import ANet
from grip.models.checkpoint import STATE_FORMAT, load_train_state, read_header, save_model, save_train_state
from grip.models.cnet import CNet
from grip.models.config import ANetConfig, CNetConfig, InputSpec, RNetConfig, check_equal, to_json
from grip.models.handfk import CanonicalHand
from grip.models.inputs import cnet_inputs, rnet_inputs
from grip.models.losses import LossConfig, anet_loss, cnet_loss, rnet_loss
from grip.models.rnet import RNet
from grip.runtime import resolve_device
from grip.sensors.precompute import sensor_config_from_shards
from grip.train.data import (
    anet_batch,
    anet_dataset,
    arm_noise_std,
    check_shards_fit,
    cnet_dataset,
    cnet_targets,
    mirrored_share,
    rnet_dataset,
    rnet_sequences,
)

log = logging.getLogger(__name__)

MODEL_FILE = "model.safetensors"
STATE_FILE = "train_state.safetensors"
LOG_FILE = "log.csv"
CURVES_FILE = "curves.png"
RESUMABLE_CHANGES = ("max_epochs", "device", "num_workers", "pin_memory", "cache_mb")


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings, shared by the three trainers (saved with every training state).

    Attributes:
        device: "cpu", or "cuda" / "cuda:N" (refused when CUDA is not available).
        num_workers, pin_memory: DataLoader settings for GPU users (0 workers: deterministic, simplest).
        cache_mb: decoded shard blocks kept in memory per process and dataset; the default (4 GB) holds a
            ~450K-frame CNet training set (9 KB a frame as stored): shuffled reads decompress each chunk
            once instead of once per window (3x faster epochs on the 60K-frame set).
        half_weights: store ``model.safetensors`` as float16 (loading casts back to float32).
        arm_noise: ANet's training noise (rad, axis-angle) per arm joint it denoises (shoulder, elbow).
        arm_noise_scale: the range of a factor drawn per window that scales ``arm_noise`` ((1, 1): the
            paper's fixed level; a range trains one network for noise it was not told the level of).
        arm_balance: weigh each arm joint's rotation loss by ``arm_noise`` ^ (-2 arm_balance), normalised to
            mean 1: 0 is uniform (the paper's loss, where the elbows' larger noise dominates), 1 makes the
            shoulders' small noise count as much as the elbows', 0.5 is in between.
        mirror_share: the share of training windows replaced by their mirror image (left and right swapped,
            ``grip.train.data.mirrored_share``): 0.5 gives each hand as many grasps as the other, whatever
            sides the data holds; validation windows are never mirrored.
    """

    lr: float = 1e-3
    batch_size: int = 256
    max_epochs: int = 200
    plateau_factor: float = 0.2
    plateau_patience: int = 8
    early_stop_patience: int = 16
    seed: int = 0
    device: str = "cpu"
    num_workers: int = 0
    pin_memory: bool = False
    cache_mb: int = 4096
    half_weights: bool = False
    arm_noise: tuple[float, ...] = (0.01, 0.03)
    arm_noise_scale: tuple[float, float] = (1.0, 1.0)
    arm_balance: float = 0.0
    mirror_share: float = 0.0
    loss: LossConfig = field(default_factory=LossConfig)

    def __post_init__(self) -> None:
        lo, hi = self.arm_noise_scale
        if not 0.0 <= lo <= hi:
            raise ValueError(f"train.arm_noise_scale {self.arm_noise_scale}: needs 0 <= low <= high")
        if self.arm_balance < 0.0:
            raise ValueError(f"train.arm_balance {self.arm_balance}: needs >= 0")
        if not 0.0 <= self.mirror_share <= 1.0:
            raise ValueError(f"train.mirror_share {self.mirror_share}: needs 0 <= share <= 1")


@dataclass
class TrainResult:
    """Where a run wrote its files, and how it ended."""

    model_path: Path
    state_path: Path
    log_path: Path
    curves_path: Path
    best_metric: float
    best_epoch: int
    epochs: int
    stopped_early: bool


StepFn = Callable[[dict[str, torch.Tensor], int, torch.Generator], tuple[torch.Tensor, dict[str, float], torch.Tensor]]


@dataclass
class Task:
    """What ``fit`` trains.

    ``step(batch, epoch, generator) -> (loss, logged terms, metric)`` runs the model on one
    batch (on the device) and returns its loss, float terms to log and the batch's mean
    validation metric; ``generator`` is the source of any random noise. ``identity`` holds
    JSON values a resumed run must match (model config, spec, sequence ids). ``augment(batch, generator)``
    (optional) changes training batches only, before ``step``.
    """

    name: str
    model: nn.Module
    train: Dataset
    val: Dataset
    step: StepFn
    metric: str
    identity: dict[str, Any]
    augment: Callable[[dict[str, torch.Tensor], torch.Generator], dict[str, torch.Tensor]] | None = None


def seed_everything(seed: int) -> None:
    """Seed torch, numpy and Python's RNGs (before a model is built, so its initial weights follow the seed)."""
    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)
    random.seed(seed)


def _batches(n: int, batch_size: int, generator: torch.Generator | None) -> list[list[int]]:
    """Index batches of one epoch, shuffled when a generator is given; a trailing batch of one is dropped
    in training (batch norm needs two samples)."""
    order = torch.randperm(n, generator=generator) if generator is not None else torch.arange(n)
    batches = [chunk.tolist() for chunk in order.split(batch_size)]
    if generator is not None and len(batches) > 1 and len(batches[-1]) < 2:
        batches.pop()
    return batches


def _loader(dataset: Dataset, batches: list[list[int]], config: TrainConfig) -> DataLoader:
    return DataLoader(dataset, batch_sampler=batches, num_workers=config.num_workers, pin_memory=config.pin_memory)


def _to(batch: dict[str, torch.Tensor], device: torch.device, non_blocking: bool) -> dict[str, torch.Tensor]:
    return {k: v.to(device, non_blocking=non_blocking) for k, v in batch.items()}


def _run_epoch(
    task: Task,
    loader: DataLoader,
    epoch: int,
    generator: torch.Generator,
    device: torch.device,
    config: TrainConfig,
    optimizer: torch.optim.Optimizer | None,
    bar: tqdm | None,
) -> dict[str, float]:
    """One pass (training when ``optimizer`` is given, else validation); size-weighted means of the logs."""
    sums: dict[str, float] = {}
    count = 0
    for batch in loader:
        batch = _to(batch, device, config.pin_memory)
        size = int(batch["frame"].shape[0])
        if optimizer is None:
            with torch.no_grad():
                loss, logs, metric = task.step(batch, epoch, generator)
        else:
            if task.augment is not None:
                batch = task.augment(batch, generator)
            loss, logs, metric = task.step(batch, epoch, generator)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
        logs = {**logs, task.metric: float(metric)}
        for key, value in logs.items():
            sums[key] = sums.get(key, 0.0) + value * size
        count += size
        if bar is not None:
            bar.update(1)
            bar.set_postfix({k: f"{v:.4g}" for k, v in logs.items()}, refresh=False)
    return {key: value / max(count, 1) for key, value in sums.items()}


def fit(
    task: Task, out_dir: str | Path, config: TrainConfig, progress: bool = True, resume: bool = False
) -> TrainResult:
    """Train ``task`` into ``out_dir`` (see the module docstring); continue a stored run with ``resume``."""
    if len(task.train) < 2 or len(task.val) < 1:
        sizes = f"{len(task.train)} and {len(task.val)}"
        raise ValueError(f"{task.name}: needs >= 2 training and >= 1 validation frames, got {sizes} (check the ids)")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = {"model": MODEL_FILE, "state": STATE_FILE, "log": LOG_FILE, "curves": CURVES_FILE}
    paths = {name: out / file for name, file in files.items()}
    device = resolve_device(config.device)
    model = task.model.to(device)
    # fused: one kernel for all parameters (CPU and CUDA); 7.5 vs 25.6 ms a step for the default CNet here
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr, fused=True)
    scheduler = torch.optim.lr_scheduler.ReduceLROnPlateau(
        optimizer, mode="min", factor=config.plateau_factor, patience=config.plateau_patience
    )
    generator = torch.Generator().manual_seed(config.seed)
    fixed = {k: v for k, v in to_json(config).items() if k not in RESUMABLE_CHANGES}
    identity = {"task": task.name, "train_config": fixed, **task.identity}
    meta: dict[str, Any] = {
        "epoch": 0,
        "history": [],
        "best_metric": math.inf,
        "best_epoch": -1,
        "bad_epochs": 0,
        "stopped_early": False,
        "identity": identity,
    }
    if paths["state"].exists():
        if not resume:
            raise FileExistsError(f"{paths['state']} exists: pass resume=True to continue it, or use a new folder")
        stored = read_header(paths["state"], STATE_FORMAT)["meta"]["identity"]
        check_equal(f"{paths['state']}: the stored run", stored, identity)  # before any tensor is loaded
        meta = load_train_state(paths["state"], model, optimizer, scheduler, generator)
    elif resume:
        log.info("%s: no training state yet, starting a new run", out)
    for epoch in range(meta["epoch"], config.max_epochs):
        if meta["stopped_early"]:
            break
        start = time.perf_counter()
        train_batches = _batches(len(task.train), config.batch_size, generator)
        val_batches = _batches(len(task.val), config.batch_size, None)
        total = len(train_batches) + len(val_batches)
        with tqdm(total=total, desc=f"{task.name} epoch {epoch}", unit="batch", disable=not progress) as bar:
            model.train()
            loader = _loader(task.train, train_batches, config)
            train = _run_epoch(task, loader, epoch, generator, device, config, optimizer, bar)
            model.eval()
            val_generator = torch.Generator().manual_seed(config.seed + 1)  # the same noise every validation
            loader = _loader(task.val, val_batches, config)
            val = _run_epoch(task, loader, epoch, val_generator, device, config, None, bar)
        metric = val[task.metric]
        scheduler.step(metric)
        row = {"epoch": epoch, "lr": optimizer.param_groups[0]["lr"], "seconds": time.perf_counter() - start}
        row |= {f"train_{k}": v for k, v in train.items()} | {f"val_{k}": v for k, v in val.items()}
        meta["history"].append(row)
        if metric < meta["best_metric"]:
            meta.update(best_metric=metric, best_epoch=epoch, bad_epochs=0)
            info = {"epoch": epoch, f"val_{task.metric}": metric, **task.identity}
            save_model(model, paths["model"], half=config.half_weights, info=info)
        else:
            meta["bad_epochs"] += 1
        meta["stopped_early"] = meta["bad_epochs"] >= config.early_stop_patience
        meta["epoch"] = epoch + 1
        save_train_state(paths["state"], model, optimizer, scheduler, generator, meta)
        write_log(paths["log"], meta["history"])
        plot_curves(paths["curves"], meta["history"], task.metric)
    return TrainResult(
        model_path=paths["model"],
        state_path=paths["state"],
        log_path=paths["log"],
        curves_path=paths["curves"],
        best_metric=meta["best_metric"],
        best_epoch=meta["best_epoch"],
        epochs=meta["epoch"],
        stopped_early=meta["stopped_early"],
    )


def write_log(path: Path, history: list[dict[str, float]]) -> None:
    """The per-epoch history as CSV (atomic rewrite)."""
    columns = list(dict.fromkeys(key for row in history for key in row))
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns)
        writer.writeheader()
        writer.writerows(history)
    os.replace(tmp, path)


def plot_curves(path: Path, history: list[dict[str, float]], metric: str) -> None:
    """Training curves (loss, validation metric, learning rate) as a PNG (atomic rewrite)."""
    epochs = [row["epoch"] for row in history]
    fig = matplotlib.figure.Figure(figsize=(13, 3.6))  # no pyplot: no global backend or figure registry
    axes = fig.subplots(1, 3)
    for split in ("train", "val"):
        axes[0].plot(epochs, [row[f"{split}_loss"] for row in history], marker=".", label=split)
        axes[1].plot(epochs, [row[f"{split}_{metric}"] for row in history], marker=".", label=split)
    axes[2].plot(epochs, [row["lr"] for row in history], marker=".")
    for ax, title, scale in zip(axes, ("loss", metric, "learning rate"), ("log", "linear", "log"), strict=True):
        ax.set_title(title)
        ax.set_xlabel("epoch")
        ax.set_yscale(scale)
    axes[0].legend()
    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}.png")
    fig.savefig(tmp, dpi=90)
    os.replace(tmp, path)


# -- the three trainers ----------------------------------------------------------------------------


def _spec(shard_dir: str | Path, body: BodyModel) -> InputSpec:
    spec = InputSpec.from_body(body, sensor_config_from_shards(shard_dir))
    check_shards_fit(shard_dir, spec)
    return spec


def _mirroring(config: TrainConfig, body: BodyModel):
    """The training batches' mirror augmentation (``TrainConfig.mirror_share``), or None without one."""
    if config.mirror_share <= 0.0:
        return None
    return lambda batch, generator: mirrored_share(batch, config.mirror_share, generator, body)


def _identity(model: nn.Module, train_ids: list[str], val_ids: list[str]) -> dict[str, Any]:
    return {
        "model_config": to_json(model.config),
        "spec": model.spec.to_json(),
        "train_ids": list(train_ids),
        "val_ids": list(val_ids),
    }


def train_cnet(
    shard_dir: str | Path,
    out_dir: str | Path,
    config: TrainConfig,
    train_ids: list[str],
    val_ids: list[str],
    body: BodyModel,
    model_config: CNetConfig | None = None,
    progress: bool = True,
    resume: bool = False,
) -> TrainResult:
    """Train CNet on the sequences ``train_ids`` of a shard folder, validating on ``val_ids``."""
    spec, model_config = _spec(shard_dir, body), model_config or CNetConfig()
    seed_everything(config.seed)
    model = CNet(model_config, spec)
    hand = CanonicalHand(body).to(resolve_device(config.device))
    output_consistency = model_config.consistency == "output"

    def step(batch: dict[str, torch.Tensor], epoch: int, generator: torch.Generator):
        target, gt_sd = cnet_targets(batch)
        out = model(cnet_inputs(batch, spec, model_config))
        return cnet_loss(out, target, gt_sd, hand, config.loss, epoch, spec.sensor.proximity_weight, output_consistency)

    cache = config.cache_mb << 20
    train = cnet_dataset(shard_dir, model_config, train_ids, cache)
    val = cnet_dataset(shard_dir, model_config, val_ids, cache)
    task = Task(
        "cnet", model, train, val, step, "vertex_mm", _identity(model, train_ids, val_ids), _mirroring(config, body)
    )
    return fit(task, out_dir, config, progress, resume)


def train_rnet(
    rnet_dir: str | Path,
    out_dir: str | Path,
    config: TrainConfig,
    train_ids: list[str],
    val_ids: list[str],
    body: BodyModel,
    model_config: RNetConfig | None = None,
    progress: bool = True,
    resume: bool = False,
) -> TrainResult:
    """Train RNet on an RNet folder (``rnet_inputs_from_cnet``); ids are the SOURCE sequence ids.

    Training reads both variants of the training sequences (CNet outputs and perturbed ground
    truth); validation reads the CNet outputs of ``val_ids`` (what RNet sees at inference).
    """
    spec = _spec(rnet_dir, body)
    seed_everything(config.seed)
    model = RNet(model_config or RNetConfig(), spec)
    hand = CanonicalHand(body).to(resolve_device(config.device))

    def step(batch: dict[str, torch.Tensor], epoch: int, generator: torch.Generator):
        inputs = rnet_inputs(batch, spec)
        pred = model(inputs)
        gt, gt_sd = batch["hands_gt_rot6d"][:, 0], batch["proximity_gt_sd"][:, 0]
        return rnet_loss(pred, inputs["hands_rot6d"], gt, gt_sd, hand, config.loss, epoch, spec.sensor.proximity_weight)

    cache = config.cache_mb << 20
    train = rnet_dataset(rnet_dir, rnet_sequences(rnet_dir, train_ids), cache)
    val = rnet_dataset(rnet_dir, rnet_sequences(rnet_dir, val_ids, ("cnet",)), cache)
    task = Task(
        "rnet", model, train, val, step, "vertex_mm", _identity(model, train_ids, val_ids), _mirroring(config, body)
    )
    return fit(task, out_dir, config, progress, resume)


def train_anet(
    shard_dir: str | Path,
    out_dir: str | Path,
    config: TrainConfig,
    train_ids: list[str],
    val_ids: list[str],
    body: BodyModel,
    model_config: ANetConfig | None = None,
    progress: bool = True,
    resume: bool = False,
) -> TrainResult:
    """Train ANet on a shard folder: the file's arms are the ground truth, noise is drawn per batch
    (``config.arm_noise``); the stage-1 proximity of the clean arms stands in for the noisy arms' one."""
    spec, model_config = _spec(shard_dir, body), model_config or ANetConfig()
    seed_everything(config.seed)
    model = ANet(model_config, spec)
    std = arm_noise_std(spec, config.arm_noise)
    weights = std[:, 0].pow(-2.0 * config.arm_balance)
    weights = (weights / weights.mean()).float()

    def step(batch: dict[str, torch.Tensor], epoch: int, generator: torch.Generator):
        inputs, rot_in, gt = anet_batch(batch, model, std, generator, config.arm_noise_scale)
        pred = rot_in @ sixd_to_matrix(model(inputs).corrections6d)
        return anet_loss(pred, gt, config.loss, weights)

    cache = config.cache_mb << 20
    train = anet_dataset(shard_dir, model_config, train_ids, cache)
    val = anet_dataset(shard_dir, model_config, val_ids, cache)
    task = Task(
        "anet", model, train, val, step, "angle_deg", _identity(model, train_ids, val_ids), _mirroring(config, body)
    )
    return fit(task, out_dir, config, progress, resume)
