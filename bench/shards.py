"""Feature shards: write and read throughput and size on disk, lzf vs gzip x float16 vs float32.

Synthetic features shaped like the real ones, from a smooth scene (a sphere of radius 4-8 cm
moving around each hand along a sum of slow sinusoids, 30 fps): ``ambient`` (T, 2, 1024) =
exp(-5 d) at an 8 x 8 x 16 sensor grid around the hand, ``proximity`` (T, 2, 99) = exp(-50 d)
at 99 hand-surface points, ``proximity_sd`` (T, 2, 99) the signed distances in metres, and
``future`` (T, 2, 10, 2) the hand-object distance and its rate over the next 10 frames.
Compression depends on the values, so they are smooth in time and space, not noise.

For each combination of compression (lzf, gzip) and ambient/proximity precision (float16,
float32) this writes every sequence into a fresh shard folder (default chunking, 256 frames)
and measures write frames/s and MB/s (uncompressed stored bytes per second), random training
windows/s (``ShardDataset``, past 1, future 10, all four features), sequential whole-sequence
reads (``iter_sequence``) in frames/s, and bytes per frame on disk. One extra row,
``lzf_f16_chunk32``, shows what shorter chunks do to random reads. The files are read right
after being written, so reads come from the page cache: decoding cost, not disk.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

from grip.data.shards import ShardConfig, ShardDataset, ShardWriter, iter_sequence

FPS = 30.0
FEATURES = ["ambient", "proximity", "proximity_sd", "future"]
HALF = ("ambient", "proximity")


def _sensor_grid() -> np.ndarray:
    """Ambient sensor positions in the hand frame, an 8 x 8 x 16 grid over 16 x 16 x 32 cm: (1024, 3)."""
    axes = [np.linspace(-0.08, 0.08, 8), np.linspace(-0.08, 0.08, 8), np.linspace(-0.06, 0.26, 16)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def _hand_points(rng: np.random.Generator) -> np.ndarray:
    """99 points on an ellipsoidal hand surface (semi-axes 4.5 x 2 x 9 cm, centre 9 cm out): (99, 3)."""
    directions = rng.normal(size=(99, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    return directions * np.array([0.045, 0.02, 0.09]) + np.array([0.0, 0.0, 0.09])


def _trajectory(rng: np.random.Generator, n_frames: int) -> np.ndarray:
    """Object centre in each hand's frame, a sum of 3 slow sinusoids per axis around the palm: (T, 2, 3)."""
    t = np.arange(n_frames)[:, None, None, None] / FPS
    freq = rng.uniform(0.05, 0.6, size=(1, 2, 3, 3))
    amp = rng.uniform(0.02, 0.12, size=(1, 2, 3, 3))
    phase = rng.uniform(0, 2 * np.pi, size=(1, 2, 3, 3))
    centre = np.array([0.0, 0.07, 0.1])
    return centre + (amp * np.sin(2 * np.pi * freq * t + phase)).sum(axis=-1)


def synthetic_sequence(n_frames: int, seed: int) -> dict[str, np.ndarray]:
    """One sequence's features (float32): ambient (T,2,1024), proximity and proximity_sd (T,2,99), future (T,2,10,2)."""
    rng = np.random.default_rng(seed)
    grid, surface = _sensor_grid(), _hand_points(rng)
    radius = rng.uniform(0.04, 0.08)
    centre = _trajectory(rng, n_frames)[:, :, None, :]  # (T, 2, 1, 3)
    ambient_d = np.maximum(np.linalg.norm(grid - centre, axis=-1) - radius, 0.0)
    signed = np.linalg.norm(surface - centre, axis=-1) - radius  # (T, 2, 99)
    nearest = signed.min(axis=-1)  # (T, 2) hand-object distance
    ahead = np.clip(np.arange(n_frames)[:, None] + np.arange(1, 11)[None, :], 0, n_frames - 1)  # (T, 10)
    future_d = nearest[ahead]  # (T, 10, 2)
    future_v = (future_d - nearest[:, None, :]) * FPS / np.arange(1, 11)[None, :, None]
    future = np.stack([future_d, future_v], axis=-1).transpose(0, 2, 1, 3)  # (T, 2, 10, 2)
    return {
        "ambient": np.exp(-5.0 * ambient_d).astype(np.float32),
        "proximity": np.exp(-50.0 * np.maximum(signed, 0.0)).astype(np.float32),
        "proximity_sd": signed.astype(np.float32),
        "future": future.astype(np.float32),
    }


def _dataset(total_frames: int, seed: int = 0) -> dict[str, dict[str, np.ndarray]]:
    """Sequences of 600-1400 frames until ``total_frames`` (the last one shortened): id -> features."""
    rng, data, left = np.random.default_rng(seed), {}, total_frames
    while left > 0:
        n = min(int(rng.integers(600, 1401)), left)
        data[f"seq_{len(data):04d}"] = synthetic_sequence(n, seed=len(data))
        left -= n
    return data


def _write(folder: Path, data: dict, config: ShardConfig) -> tuple[float, int]:
    """Write all sequences; (seconds, uncompressed stored bytes)."""
    start = time.perf_counter()
    with ShardWriter(folder, config, provenance={"benchmark": "shards"}) as writer:
        for sid, features in data.items():
            writer.add(sid, features)
    seconds = time.perf_counter() - start
    stored = sum(a.size * (2 if name in config.half_precision else 4) for f in data.values() for name, a in f.items())
    return seconds, stored


def _random_windows(folder: Path, n_windows: int, budget_s: float, rounds: int = 3) -> float:
    """Random (past 1, future 10) windows of all four features per second: the best of ``rounds`` rounds,
    each of ``n_windows`` windows or ``budget_s / rounds`` seconds, whichever ends first.

    The block cache is off, so every window decodes its chunks: the case of a data set much
    larger than the cache (here the whole benchmark set would fit and flatter long chunks).
    """
    ds = ShardDataset(folder, FEATURES, past=1, future=10, cache_bytes=0)
    rng, best = np.random.default_rng(1), 0.0
    ds[0]  # open the file outside the timing
    for _ in range(rounds):
        start, done = time.perf_counter(), 0
        for i in rng.integers(0, len(ds), n_windows):
            ds[int(i)]
            done += 1
            if time.perf_counter() - start > budget_s / rounds:
                break
        best = max(best, done / (time.perf_counter() - start))
    ds.close()
    return best


def _sequential(folder: Path, data: dict) -> tuple[float, float]:
    """(frames/s reading every sequence whole, max abs error of ambient/proximity against the input)."""
    start, frames, error = time.perf_counter(), 0, 0.0
    for sid, features in data.items():
        back = iter_sequence(folder, sid, FEATURES)
        frames += len(back["ambient"])
        error = max(error, *(float(np.abs(back[n] - features[n]).max()) for n in HALF))
    return frames / (time.perf_counter() - start), error


def _measure(root: Path, name: str, data: dict, config: ShardConfig, quick: bool) -> dict[str, float]:
    """All figures of one storage choice, keys prefixed by ``name``."""
    folder = root / name
    frames = sum(len(f["ambient"]) for f in data.values())
    seconds, stored = _write(folder, data, config)
    on_disk = sum(p.stat().st_size for p in folder.glob("shard-*.h5"))
    windows = _random_windows(folder, 2000 if quick else 10000, 1.8 if quick else 15.0)
    sequential, error = _sequential(folder, data)
    return {
        f"{name}_write_frames_per_s": round(frames / seconds, 1),
        f"{name}_write_mb_per_s": round(stored / seconds / 1e6, 1),
        f"{name}_random_windows_per_s": round(windows, 1),
        f"{name}_sequential_frames_per_s": round(sequential, 1),
        f"{name}_bytes_per_frame": round(on_disk / frames, 1),
        f"{name}_compression_ratio": round(stored / on_disk, 2),
        f"{name}_half_max_abs_error": float(f"{error:.3g}"),
    }


def _recommend(result: dict, names: list[str]) -> str:
    """Fastest random-window reads; among choices within 25 % of it, the fewest bytes per frame."""
    best = max(result[f"{n}_random_windows_per_s"] for n in names)
    close = [n for n in names if result[f"{n}_random_windows_per_s"] >= 0.75 * best]
    return min(close, key=lambda n: result[f"{n}_bytes_per_frame"])


def _choices(quick: bool) -> dict[str, ShardConfig]:
    """The 2 x 2 grid (compression x ambient/proximity precision) at the default 256-frame chunks, then
    shorter chunks for the float16 choices (quick: 32 frames; full: 16, 32 and 64)."""
    choices = {
        f"{comp}_{'f16' if half else 'f32'}": ShardConfig(compression=comp, half_precision=HALF if half else ())
        for comp in ("lzf", "gzip")
        for half in (True, False)
    }
    for chunk in (32,) if quick else (16, 32, 64):
        for comp in ("lzf", "gzip"):
            choices[f"{comp}_f16_chunk{chunk}"] = ShardConfig(compression=comp, half_precision=HALF, chunk_frames=chunk)
    return choices


def run(quick: bool = False) -> dict:
    """Benchmark the storage choices on ~20k (quick) or ~100k frames; a flat JSON-serialisable dict."""
    start = time.perf_counter()
    data = _dataset(20_000 if quick else 100_000)
    frames = sum(len(f["ambient"]) for f in data.values())
    input_mb = sum(a.nbytes for f in data.values() for a in f.values()) / 1e6
    result: dict = {"benchmark": "shards", "quick": quick, "cpu_count": os.cpu_count()}
    result.update({"sequences": len(data), "frames": frames, "input_mb_float32": round(input_mb, 1)})
    choices = _choices(quick)
    with tempfile.TemporaryDirectory(prefix="grip-bench-shards-") as tmp:
        for name, config in choices.items():
            result.update(_measure(Path(tmp), name, data, config, quick))
    grid = _recommend(result, [n for n in choices if "chunk" not in n])
    best = _recommend(result, list(choices))
    result.update(
        {
            "recommended_at_default_chunks": grid,
            "recommended": best,
            "recommended_compression": choices[best].compression,
            "recommended_half_precision": list(choices[best].half_precision),
            "recommended_chunk_frames": choices[best].chunk_frames,
            "recommended_rule": "fastest random-window reads; among choices within 25% of it, fewest bytes/frame",
            "random_reads_uncached": True,
            "reads_from_page_cache": True,
            "elapsed_s": round(time.perf_counter() - start, 1),
        }
    )
    return result
