"""Inference: frames/s of the GRIP pipeline with full-size networks, batched and streaming.

Workload: the demo's reach-and-grasp (approach, contact, manipulation) tiled to 2,000 frames
(``--quick``: 600), with the sensors benchmark's object (pybullet_data's duck, cleaned, 5,000
faces) where the demo's box was. Networks: the packaged weights where present
(``grip/models/weights``), else the default (paper) sizes with random weights: the work per
frame is the same. Anny, float32; sensors with the default config (2 x 1,024 ambient points).

* ``batched_frames_per_s``: stage-1 sensors + CNet + proximity recomputed on CNet's hands +
  RNet over the whole sequence (``Pipeline.predict_sequence``, batch 1,024), best of 3 runs;
  ``batched_seconds_per_stage`` of the best run. Target >= 1,000.
* ``anet_frames_per_s``: ANet alone (its stage-1 sensors on the input arms, then the network as its
  ``current_frame`` says: every window batched for "noisy", one step per frame for "clean");
  ``anet_mode`` names it, ``anet_autoregressive_frames_per_s`` runs the same weights one step per
  frame (the "clean" path) in the same run.
* ``streaming_frames_per_s``: one sequence pushed frame by frame through ``StreamingPredictor``
  (CNet + recompute + RNet, the paper's runtime setting; each frame's sensors, CNet and RNet at
  batch 1), ``streaming_with_anet_frames_per_s`` with ANet in front. Target >= 60.
* ``flops_per_frame``: 2 x in x out x rows of every ``nn.Linear`` call of CNet and RNet for one
  frame, counted by forward hooks on a batch of one (CNet as ``CNet.predict_hands`` runs it: its
  decoder once, for frame t);
  batch norms, activations and the sensors are not counted. ``anet_flops_per_frame`` likewise.
* ``matmul_gflops``: best of a 4,096^2 float32 matmul on this machine; ``network_gflops`` =
  flops_per_frame x frames / the CNet + RNet seconds of the batched run, and their ratio
  ``network_over_matmul``.
* ``batched_bf16_frames_per_s`` and ``bf16_max_hand_angle_error_deg``: the same with the
  networks in bfloat16 (``Pipeline(dtype=torch.bfloat16)``, opt-in), and its largest hand-joint
  rotation difference from float32 (with these weights).
* ``streaming_two_threads_frames_per_s``: the streaming path with two torch threads instead of
  the default one (``Pipeline.step_threads``).
"""

from __future__ import annotations

import copy
import dataclasses
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from torch import nn

from bench.sensors import bench_object
from bench.timing import best_rate
from grip.body.anny_backend import AnnyBody
from grip.data.sequence import Sequence
from grip.demo import make_demo_sequence
from grip.geometry.rotations import geodesic_angle
from grip.inference import DEFAULT_WEIGHTS, Pipeline, Prediction, StreamingPredictor, stream_sequence
from grip.mesh.cleaned import distance_for_mesh
from grip.models import ANet, ANetConfig, CNet, CNetConfig, InputSpec, RNet, RNetConfig
from grip.sensors import SensorConfig


def tiled(seq: Sequence, frames: int) -> Sequence:
    """The sequence repeated to ``frames`` frames (labels dropped)."""
    index = np.arange(frames) % seq.n_frames
    fields = ("root_orient", "root_transl", "pose", "object_rotation", "object_transl")
    tile = {k: getattr(seq, k)[index] for k in fields}
    return dataclasses.replace(seq, **tile, hands_gt=None, contact=None, phase=None)


def pipeline_for(body: AnnyBody) -> Pipeline:
    """CNet, RNet and ANet: the packaged weights where present, else the default sizes with random weights."""
    torch.manual_seed(0)
    if DEFAULT_WEIGHTS["cnet"].is_file() and DEFAULT_WEIGHTS["rnet"].is_file():
        anet_path = DEFAULT_WEIGHTS["anet"] if DEFAULT_WEIGHTS["anet"].is_file() else None
        loaded = Pipeline.from_files(DEFAULT_WEIGHTS["cnet"], DEFAULT_WEIGHTS["rnet"], anet_path, body=body)
        if loaded.anet is not None:
            return loaded
        anet = ANet(ANetConfig(), loaded.spec)
        return Pipeline(body, loaded.cnet, loaded.rnet, anet, loaded.sensor_config)
    spec = InputSpec.from_body(body, SensorConfig())
    return Pipeline(body, CNet(CNetConfig(), spec), RNet(RNetConfig(), spec), ANet(ANetConfig(), spec))


def linear_flops(model: nn.Module, forward: Callable[[dict[str, torch.Tensor]], object]) -> int:
    """FLOPs of the ``nn.Linear`` calls of ``forward`` on a batch of one of ``model``'s inputs (2 x in x out
    per row), counted by forward hooks."""
    total = 0

    def count(module: nn.Linear, args: tuple, output: torch.Tensor) -> None:
        nonlocal total
        total += 2 * module.in_features * module.out_features * args[0].shape[0]

    handles = [m.register_forward_hook(count) for m in model.modules() if isinstance(m, nn.Linear)]
    with torch.inference_mode():
        forward({name: torch.rand(1, *shape) for name, shape in model.shapes.items()})
    for handle in handles:
        handle.remove()
    return total


def matmul_gflops(size: int = 4096, repeats: int = 3) -> float:
    a, b = torch.randn(size, size), torch.randn(size, size)
    return best_rate(lambda: a @ b, 2 * size**3, repeats) / 1e9


def best_prediction(pipeline: Pipeline, seq: Sequence, distance, repeats: int):
    """The fastest of ``repeats`` runs (after a warm-up) of ``predict_sequence``."""
    pipeline.predict_sequence(seq, distance)
    runs = [pipeline.predict_sequence(seq, distance) for _ in range(repeats)]
    return min(runs, key=lambda p: p.timings["total"])


def best_streams(pipelines: dict[str, Pipeline], seq: Sequence, distance, repeats: int) -> dict[str, Prediction]:
    """The fastest of ``repeats`` streaming runs of each pipeline, interleaved (after a warm-up each)."""
    best: dict[str, Prediction] = {}
    for pipeline in pipelines.values():
        stream_sequence(pipeline, tiled(seq, 20), distance)
    for _ in range(repeats):
        for name, pipeline in pipelines.items():
            run = stream_sequence(pipeline, seq, distance)
            if name not in best or run.timings["stream"] < best[name].timings["stream"]:
                best[name] = run
    return best


def run(quick: bool = False) -> dict:
    body = AnnyBody(dtype=torch.float32)
    with tempfile.TemporaryDirectory() as tmp:
        mesh, _ = bench_object(Path(tmp))
        distance = distance_for_mesh(Path(tmp) / "duck_5k.ply")
    base, _, _ = make_demo_sequence(body)
    base.object_rotation[:] = np.eye(3)
    frames, repeats = (600, 2) if quick else (2000, 3)
    seq, short = tiled(base, frames), tiled(base, 150 if quick else 300)
    full = pipeline_for(body)
    hands = Pipeline(body, full.cnet, full.rnet, sensor_config=full.sensor_config)

    best = best_prediction(hands, seq, distance, repeats)
    batched = frames / best.timings["total"]
    bf16 = Pipeline(body, full.cnet, full.rnet, sensor_config=full.sensor_config, dtype=torch.bfloat16)
    best_bf16 = best_prediction(bf16, seq, distance, repeats)
    bf16_error = torch.rad2deg(geodesic_angle(best_bf16.hands, best.hands)).max()
    anet_rate = best_rate(lambda: full.denoise(short, distance, full.rig(short.shape)), short.n_frames, 2)
    stepped = copy.deepcopy(full.anet)
    stepped.config = dataclasses.replace(stepped.config, current_frame="clean")
    stepwise = Pipeline(body, full.cnet, None, stepped, full.sensor_config)
    stepwise_rate = best_rate(lambda: stepwise.denoise(short, distance, full.rig(short.shape)), short.n_frames, 2)
    two_threads = Pipeline(body, full.cnet, full.rnet, sensor_config=full.sensor_config, step_threads=None)
    streams = best_streams({"hands": hands, "anet": full, "two_threads": two_threads}, short, distance, repeats)
    streamed = streams["hands"]
    flops = linear_flops(full.cnet, lambda x: full.cnet.predict_hands(x, 1)) + linear_flops(full.rnet, full.rnet)
    gflops = matmul_gflops(repeats=3 if quick else 5)
    network_gflops = flops * frames / (best.timings["cnet"] + best.timings["rnet"]) / 1e9
    per_frame_ms = {k: round(1000 * v / short.n_frames, 2) for k, v in streamed.timings.items() if k != "total"}
    return {
        "benchmark": "inference",
        "quick": quick,
        "weights": {kind: "packaged" if path.is_file() else "random" for kind, path in DEFAULT_WEIGHTS.items()},
        "torch_threads": torch.get_num_threads(),
        "frames": frames,
        "object_faces": len(mesh.faces),
        "batched_frames_per_s": round(batched, 1),
        "batched_seconds_per_stage": {k: round(v, 4) for k, v in best.timings.items()},
        "batched_bf16_frames_per_s": round(frames / best_bf16.timings["total"], 1),
        "bf16_max_hand_angle_error_deg": round(float(bf16_error), 3),
        "anet_frames_per_s": round(anet_rate, 1),
        "anet_mode": full.anet.config.current_frame,
        "anet_autoregressive_frames_per_s": round(stepwise_rate, 1),
        "streaming_frames_per_s": round(short.n_frames / streamed.timings["stream"], 1),
        "streaming_ms_per_frame": per_frame_ms,
        "streaming_with_anet_frames_per_s": round(short.n_frames / streams["anet"].timings["stream"], 1),
        "streaming_two_threads_frames_per_s": round(short.n_frames / streams["two_threads"].timings["stream"], 1),
        "streaming_latency_frames": StreamingPredictor(hands, distance, base.shape).latency_frames,
        "streaming_latency_with_anet_frames": StreamingPredictor(full, distance, base.shape).latency_frames,
        "flops_per_frame": flops,
        "anet_flops_per_frame": linear_flops(full.anet, full.anet),
        "cnet_parameters": sum(p.numel() for p in full.cnet.parameters()),
        "rnet_parameters": sum(p.numel() for p in full.rnet.parameters()),
        "matmul_gflops": round(gflops, 1),
        "network_gflops": round(network_gflops, 1),
        "network_over_matmul": round(network_gflops / gflops, 3),
    }
