"""Batched inference: the GRIP pipeline over whole sequences, and over many sequence files.

For one sequence of T frames (hands (left, right); K arm joints = ``spec.arm_joints``, left arm
then right; F = ANet's ``n_frames``):

1. ANet (optional) denoises the arms, as its ``ANetConfig.current_frame`` says:
   * "clean" (the paper): trained with a CLEAN current frame and noisy next frames
     (``grip.train.data.anet_batch``). At inference no clean frame exists, so ANet runs
     autoregressively, one frame per step: the current frame of step t is what step t - 1 gave
     for frame t (the first frame is taken as given), the next F - 1 frames are the input arms.
     Step t emits R_t C_0 for frame t and keeps R_{t+1} C_1 as the next current frame. Its
     errors feed back, and can grow.
   * "noisy": trained with every frame noisy, so every window t .. t+F-1 of the INPUT arms is
     run independently (batched); frame t is the chordal mean of the estimates R_t C_k of the
     windows t-k that hold it (k < F). Nothing feeds back.
   Its sensor inputs (proximity of t and t+1, distance rates, object velocity) are computed on
   the INPUT arms with the stage-1 hands (training read those of the clean arms: the best available).
2. Stage-1 sensors on the body with the (denoised) arms and the stage-1 hands of the sensor
   config (``SensorConfig.hand_input``; the mean hand by default).
3. CNet on the window (t, t+1) of every frame, edge frames repeated, batched: frame t's hands.
4. The proximity sensor recomputed exactly on CNet's hands (``compute_sensors(fingers=...)``).
5. RNet (optional) refines CNet's hands with it: the final hands.

``Pipeline.predict_many`` runs this over sequence files and writes each upgraded sequence
(``upgraded_sequence``): the input with the predicted fingers (and denoised arms) in ``pose``,
everything else unchanged, its provenance naming the weights, the config and the source file.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import hashlib
import json
import logging
import os
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

import grip
from grip.body import load_body_model
from grip.body.base import BodyModel
from grip.data.sequence import Sequence, read_sequence, write_sequence
from grip.files import sha256_file
from grip.geometry.distance import MeshDistance
from grip.geometry.rotations import (
    axis_angle_to_6d,
    matrix_to_6d,
    matrix_to_axis_angle,
    project_to_rotation,
    sixd_to_matrix,
)
from grip.mesh.cleaned import distance_for_mesh
from grip.models import ANet, CNet, ModelFileError, RNet, load_model, read_header
from grip.models.blocks import flatten_inputs
from grip.models.cnet import AMBIENT_FEATURE
from grip.models.config import InputSpec, check_equal, to_json
from grip.paths import DEFAULT_WEIGHTS
from grip.sensors.features import SensorConfig, SensorRig, compute_sensors
from grip.sensors.precompute import resolve_mesh
from grip.train.data import cnet_features, cnet_inputs, rnet_inputs, sequence_windows
from grip.train.trainer import resolve_device

log = logging.getLogger(__name__)

FPS = 30.0  # the rate every network was trained at
RIG_CACHE = 32  # sensor rigs kept (one per body shape)


class MissingWeightsError(FileNotFoundError):
    """A model file that was asked for (or the default one) does not exist; the message names the way out."""


@dataclass
class Prediction:
    """The outputs for one sequence of T frames (float32).

    Attributes:
        hands: (T, 2, 15, 3, 3) final finger rotations (RNet's; CNet's when there is no RNet).
        hands_cnet: (T, 2, 15, 3, 3) CNet's finger rotations (the "w/o RNet" result).
        arms: (T, K, 3, 3) ANet's arm rotations of ``arm_joints``, or None without ANet.
        proximity_refine: (T, 2, 99) exp(-w d) recomputed on CNet's hands (RNet's input), or None.
        arm_joints: the joint indices of ``arms`` (left arm, then right).
        timings: seconds per stage ("anet", "sensors", "cnet", "recompute", "rnet"; "stream" for
            the streaming path) and "total".
    """

    sequence_id: str
    hands: torch.Tensor
    hands_cnet: torch.Tensor
    arms: torch.Tensor | None
    proximity_refine: np.ndarray | None
    arm_joints: tuple[int, ...]
    timings: dict[str, float]

    @property
    def n_frames(self) -> int:
        return int(self.hands.shape[0])


@dataclass
class PredictReport:
    """What ``predict_many`` did: written files (input -> output), failures (input -> error), time per stage."""

    written: dict[str, str] = field(default_factory=dict)
    failed: dict[str, str] = field(default_factory=dict)
    frames: int = 0
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def frames_per_s(self) -> float:
        """Frames over the models' and sensors' time (file reading and writing excluded)."""
        return self.frames / self.timings["total"] if self.timings.get("total") else 0.0


@contextlib.contextmanager
def timed(timings: dict[str, float], name: str) -> Iterator[None]:
    """Add the seconds the block takes to ``timings[name]``."""
    start = time.perf_counter()
    yield
    timings[name] = timings.get(name, 0.0) + time.perf_counter() - start


@contextlib.contextmanager
def torch_threads(count: int | None) -> Iterator[None]:
    """Run the block with ``count`` torch threads (None: unchanged), then restore the setting.

    Per-frame work (ANet's steps, the streaming path) is small products and matrix-vector
    products at batch 1: a second OpenMP thread does not speed them up, and its waits slow
    them down whenever another process uses the cores (measured on the 2-core benchmark
    machine under load: streaming median 55 frames/s with one thread, 41 with two).
    """
    if count is None:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(count)
    try:
        yield
    finally:
        torch.set_num_threads(before)


# -- small pieces shared with the streaming path --------------------------------------------------


def body_rot6d(rotvec: np.ndarray) -> np.ndarray:
    """(T, J, 3) axis-angles -> (T, J, 6) float32, as the shards store them."""
    return axis_angle_to_6d(torch.as_tensor(rotvec)).numpy().astype(np.float32)


def object_velocity(transl: np.ndarray, fps: float) -> np.ndarray:
    """(T, 3) object translations -> (T, 3) float32 velocity (m/s): backward difference, 0 at frame 0."""
    transl = np.asarray(transl, dtype=np.float64)
    return (np.diff(transl, axis=0, prepend=transl[:1]) * fps).astype(np.float32)


def replace_joints(rotvec: np.ndarray, joints: Iterable[int], rotations: torch.Tensor) -> np.ndarray:
    """A copy of (T, J, 3) axis-angles with the joints ``joints`` set to (T, K, 3, 3) ``rotations``."""
    out = rotvec.copy()
    out[:, list(joints)] = matrix_to_axis_angle(rotations.double()).numpy()
    return out


def with_rotvec(seq: Sequence, rotvec: np.ndarray) -> Sequence:
    """``seq`` with its joint rotations (T, J, 3) replaced (root first)."""
    return dataclasses.replace(seq, root_orient=rotvec[:, 0], pose=rotvec[:, 1:])


def _placement(model: nn.Module) -> tuple[torch.device, torch.dtype]:
    """Where a network's weights are, and their dtype (its inputs go there)."""
    weight = next(model.parameters())
    return weight.device, weight.dtype


@torch.inference_mode()
def cnet_hands(cnet: CNet, inputs: dict[str, torch.Tensor], batch_size: int) -> torch.Tensor:
    """CNet's hands at frame t, (B, 2, 15, 6) float32, for its named inputs (B, ...) of windows (t, t+1).

    ``CNet.forward`` decodes the codes of t and t+1; inference reads frame t only, so only frame
    t's code (the first) is decoded: the same values, without the second decoder pass.
    """
    device, dtype = _placement(cnet)
    n_frames, out = next(iter(inputs.values())).shape[0], []
    for start in range(0, n_frames, batch_size):
        chunk = {k: v[start : start + batch_size].to(device, dtype) for k, v in inputs.items()}
        x = cnet.input_norm(flatten_inputs(chunk, cnet.shapes, "CNet"))
        code = cnet.to_codes(cnet.encoder(x))[:, : cnet.config.latent]
        out.append(cnet.decoder(code)[0].float().cpu())
    return torch.cat(out)


@torch.inference_mode()
def anet_step(
    anet: ANet,
    current: torch.Tensor,
    following: torch.Tensor,
    shape: np.ndarray,
    proximity: np.ndarray,
    rates: np.ndarray | torch.Tensor,
    velocity: np.ndarray,
) -> torch.Tensor:
    """One ANet step: (K, 3, 3) current arms, (F - 1, K, 3, 3) next input arms, shape (S,), proximity
    (2 frames, 2, 99), distance rates (2, F - 1), object velocity (F, 3) -> (F, K, 3, 3) denoised arms."""
    rot = torch.cat([current[None], following]).float()
    inputs = {
        "arm_rot6d": matrix_to_6d(rot[0]),
        "arm_residual6d": matrix_to_6d(rot[:-1].transpose(-1, -2) @ rot[1:]),  # R_{k-1}^T R_k
        "body_shape": torch.as_tensor(shape, dtype=torch.float32),
        "proximity": torch.as_tensor(proximity),
        "rates": torch.as_tensor(rates),
        "object_velocity": torch.as_tensor(velocity),
    }
    device, dtype = _placement(anet)
    corrections = anet({k: v[None].to(device, dtype) for k, v in inputs.items()}).corrections6d[0]
    return rot @ sixd_to_matrix(corrections.float().cpu())


def denoise_arms(
    anet: ANet, arms: torch.Tensor, shape: np.ndarray, proximity: np.ndarray, future: np.ndarray, velocity: np.ndarray
) -> torch.Tensor:
    """ANet over a whole sequence as its ``current_frame`` says (module docstring): input arms (T, K, 3, 3),
    shape (S,), stage-1 proximity (T, 2, 99), future cues (T, 2, n, 2), object velocity (T, 3) -> (T, K, 3, 3)."""
    n_frames, window = arms.shape[0], anet.config.n_frames
    frames = np.minimum(np.arange(n_frames)[:, None] + np.arange(window), n_frames - 1)  # edges repeated
    if anet.config.current_frame == "noisy":
        return _denoise_windows(anet, arms, shape, proximity, future, velocity, frames)
    out = torch.empty(arms.shape, dtype=torch.float32)
    current = arms[0]
    for t in range(n_frames):
        j = frames[t]
        rates = future[t, :, : window - 1, 1]
        denoised = anet_step(anet, current, arms[j[1:]], shape, proximity[j[:2]], rates, velocity[j])
        out[t], current = denoised[0], denoised[1]
    return out


@torch.inference_mode()
def _denoise_windows(
    anet: ANet,
    arms: torch.Tensor,
    shape: np.ndarray,
    proximity: np.ndarray,
    future: np.ndarray,
    velocity: np.ndarray,
    frames: np.ndarray,
    batch_size: int = 4096,
) -> torch.Tensor:
    """ "noisy" ANet: every window (frames (T, F) of the input arms) independently, batched; each frame the
    chordal mean of the (up to F) estimates of the windows that hold it. -> (T, K, 3, 3)."""
    window = anet.config.n_frames
    rot = arms.float()[frames]  # (T, F, K, 3, 3)
    inputs = {
        "arm_rot6d": matrix_to_6d(rot[:, 0]),
        "arm_residual6d": matrix_to_6d(rot[:, :-1].transpose(-1, -2) @ rot[:, 1:]),
        "body_shape": torch.as_tensor(shape, dtype=torch.float32).expand(len(frames), -1),
        "proximity": torch.as_tensor(proximity)[frames[:, :2]],
        "rates": torch.as_tensor(future[:, :, : window - 1, 1]),
        "object_velocity": torch.as_tensor(velocity, dtype=torch.float32)[frames],
    }
    device, dtype = _placement(anet)
    corrections = torch.cat(
        [
            anet({k: v[i : i + batch_size].to(device, dtype) for k, v in inputs.items()}).corrections6d.float().cpu()
            for i in range(0, len(frames), batch_size)
        ]
    )
    estimates = rot @ sixd_to_matrix(corrections)  # (T, F, K, 3, 3)
    sums = torch.zeros(arms.shape, dtype=torch.float32).index_add_(
        0, torch.as_tensor(frames.reshape(-1)), estimates.reshape(-1, *arms.shape[1:])
    )
    return project_to_rotation(sums)


@torch.inference_mode()
def refine(
    rnet: RNet,
    rot6d: np.ndarray,
    hands6d: torch.Tensor,
    shape: np.ndarray,
    proximity: np.ndarray,
    batch_size: int,
) -> torch.Tensor:
    """RNet on B frames: body rotations (B, J, 6), CNet's hands (B, 2, 15, 6) (raw 6D, as in training), the
    body shape (S,), recomputed proximity (B, 2, 99) -> refined hands (B, 2, 15, 6)."""
    n_frames = hands6d.shape[0]
    window = {
        "body_rot6d": torch.as_tensor(rot6d)[:, None],
        "hands_in_rot6d": hands6d[:, None],
        "body_shape": torch.as_tensor(shape, dtype=torch.float32).expand(n_frames, -1)[:, None],
        "proximity_in": torch.as_tensor(proximity)[:, None],
    }
    inputs, (device, dtype) = rnet_inputs(window, rnet.spec), _placement(rnet)
    chunks = []
    for start in range(0, n_frames, batch_size):
        chunk = {k: v[start : start + batch_size].to(device, dtype) for k, v in inputs.items()}
        chunks.append(rnet(chunk).float().cpu())
    return torch.cat(chunks)


# -- hashes and model files ---------------------------------------------------------------------------


def state_digest(model: nn.Module) -> str:
    """``"state:"`` + sha256 of a network's config and weights, for one not loaded from a file."""
    digest = hashlib.sha256(json.dumps(to_json(model.config), sort_keys=True).encode())
    for name, tensor in sorted(model.state_dict().items()):
        digest.update(name.encode())
        digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return "state:" + digest.hexdigest()


def resolve_weights(kind: str, path: str | Path | None = None, required: bool = True) -> Path | None:
    """The model file of ``kind``: ``path`` when given (it must exist), else ``DEFAULT_WEIGHTS[kind]``;
    an absent default raises ``MissingWeightsError`` when ``required``, else gives None."""
    if path is not None:
        if not Path(path).is_file():
            raise MissingWeightsError(f"{kind} weights {path} do not exist")
        return Path(path)
    default = DEFAULT_WEIGHTS[kind]
    if default.is_file():
        return default
    if required:
        raise MissingWeightsError(
            f"no {kind} weights were given and the default {default} is absent: pass --{kind} PATH "
            f"(the model.safetensors that `grip train {kind}` writes)"
        )
    return None


def sensor_config_of(path: str | Path) -> SensorConfig:
    """The sensor config a model file's network reads (from its header's input spec)."""
    return SensorConfig(**read_header(path)["spec"]["sensor"])


def body_for_weights(path: str | Path, smplx_dir: str | Path | None = None, dtype=torch.float32) -> BodyModel:
    """The body model a model file was trained for (its header's ``body_model`` id: Anny, or SMPL-X of a
    gender, which needs ``smplx_dir``); ``load_model`` then checks the exact id."""
    body_id = str(read_header(path)["spec"]["body_model"])
    if body_id.startswith("anny"):
        return load_body_model("anny", dtype=dtype)
    if body_id.startswith("smplx-"):
        return load_body_model("smplx", model_dir=smplx_dir, gender=body_id.split("-")[1], dtype=dtype)
    raise ModelFileError(f"{path}: trained for body model {body_id!r}, which grip cannot load")


# -- the pipeline --------------------------------------------------------------------------------------


class Pipeline:
    """The GRIP networks for one body model and sensor config; see the module docstring.

    ``Pipeline(body, cnet, rnet=None, anet=None, sensor_config=None)`` takes built networks (their
    input specs must match ``body`` and the sensor config, default: CNet's); ``from_files`` loads
    model files. ``batch_size`` frames go through CNet and RNet at once. The networks run in
    ``dtype``: float32 (the default), or bfloat16 (opt-in: fast on CPUs with AMX and on GPUs,
    at bfloat16's ~3 significant digits; the networks are then copies, the given ones unchanged).
    ``step_threads``: torch threads for per-frame work (ANet's steps; ``StreamingPredictor``'s
    default), see ``torch_threads``.
    """

    def __init__(
        self,
        body: BodyModel,
        cnet: CNet,
        rnet: RNet | None = None,
        anet: ANet | None = None,
        sensor_config: SensorConfig | None = None,
        device: str = "cpu",
        batch_size: int = 1024,
        weights_sha256: dict[str, str] | None = None,
        dtype: torch.dtype = torch.float32,
        step_threads: int | None = 1,
    ) -> None:
        self.body, self.step_threads = body, step_threads
        self.sensor_config = sensor_config or cnet.spec.sensor
        self.spec = InputSpec.from_body(body, self.sensor_config)
        self.device, self.batch_size, self.dtype = resolve_device(device), batch_size, dtype
        given = {k: m for k, m in (("anet", anet), ("cnet", cnet), ("rnet", rnet)) if m is not None}
        for kind, model in given.items():
            if model.kind != kind:
                raise ValueError(f"a {model.kind!r} network was given as the {kind}")
            where = f"{kind} input spec vs the body model and sensor config"
            check_equal(where, model.spec.to_json(), self.spec.to_json())
        hashes = weights_sha256 or {}
        self.weights_sha256 = {k: hashes.get(k) or state_digest(m) for k, m in given.items()}
        copied = dtype != torch.float32  # cast copies, so the given networks stay float32
        self.models = {k: (copy.deepcopy(m) if copied else m).eval().to(self.device, dtype) for k, m in given.items()}
        self.cnet, self.rnet, self.anet = (self.models.get(k) for k in ("cnet", "rnet", "anet"))
        self._rigs: dict[bytes, SensorRig] = {}

    @classmethod
    def from_files(
        cls,
        cnet_path: str | Path,
        rnet_path: str | Path | None = None,
        anet_path: str | Path | None = None,
        *,
        body: BodyModel,
        device: str = "cpu",
        batch_size: int = 1024,
        dtype: torch.dtype = torch.float32,
    ) -> Pipeline:
        """Load model files (each checked against ``body`` and CNet's sensor config); their sha256 go
        into the provenance of what the pipeline writes."""
        sensor = sensor_config_of(cnet_path)
        paths = {k: Path(p) for k, p in (("cnet", cnet_path), ("rnet", rnet_path), ("anet", anet_path)) if p}
        models = {kind: load_model(path, body, sensor, kind=kind) for kind, path in paths.items()}
        hashes = {kind: sha256_file(path) for kind, path in paths.items()}
        rnet, anet = models.get("rnet"), models.get("anet")
        return cls(body, models["cnet"], rnet, anet, sensor, device, batch_size, hashes, dtype)

    @property
    def config_hash(self) -> str:
        """16 hex digits naming the stages, the networks' configs and the sensor config (not the weights)."""
        data = {"sensor": self.sensor_config.digest(), "fps": FPS, "dtype": str(self.dtype)}
        data |= {kind: to_json(model.config) for kind, model in self.models.items()}
        return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]

    def rig(self, shape: np.ndarray) -> SensorRig:
        """The sensor rig of a body shape (cached)."""
        key = np.asarray(shape, dtype=np.float64).tobytes()
        if key not in self._rigs:
            if len(self._rigs) >= RIG_CACHE:
                self._rigs.pop(next(iter(self._rigs)))
            self._rigs[key] = SensorRig(self.body, torch.as_tensor(shape, dtype=self.body.dtype), self.sensor_config)
        return self._rigs[key]

    def check_sequence(self, seq: Sequence) -> None:
        """ValueError unless ``seq`` is for this body model (and gender) and at the networks' 30 fps."""
        gender = getattr(self.body, "gender", seq.gender)
        if seq.body_model != self.body.name or seq.gender != gender:
            raise ValueError(
                f"sequence {seq.sequence_id!r} is for body model {seq.body_model} ({seq.gender}); "
                f"the networks are for {self.spec.body_model}"
            )
        if abs(seq.fps - FPS) > 1e-6:
            raise ValueError(
                f"sequence {seq.sequence_id!r} is at {seq.fps:g} fps; the networks run at {FPS:g} fps: "
                "resample it first (grip.data.resample)"
            )

    # -- stages --------------------------------------------------------------------------------

    def denoise(self, seq: Sequence, distance: MeshDistance, rig: SensorRig) -> torch.Tensor:
        """ANet's arms (T, K, 3, 3), from the input arms and their stage-1 sensors."""
        sensors = compute_sensors(self.body, seq, distance, self.sensor_config, rig=rig, ambient=False)
        arms = seq.joint_rotations(joints=list(self.spec.arm_joints)).float()
        velocity = object_velocity(seq.object_transl, seq.fps)
        with torch_threads(self.step_threads):
            return denoise_arms(self.anet, arms, seq.shape, sensors.proximity, sensors.future, velocity)

    def stage1_features(self, seq: Sequence, distance: MeshDistance, rig: SensorRig) -> dict[str, np.ndarray]:
        """CNet's input features of every frame, (T, ...) named as in the shards."""
        config = self.cnet.config
        with_ambient = config.ambient != "none"
        sensors = compute_sensors(self.body, seq, distance, self.sensor_config, rig=rig, ambient=with_ambient)
        shape = seq.shape.astype(np.float32)
        features = {
            "body_rot6d": body_rot6d(seq.joint_rotvec()),
            "body_shape": np.broadcast_to(shape, (seq.n_frames, shape.size)),
            "proximity": sensors.proximity,
            "future": sensors.future,
        }
        if with_ambient:
            ambient = sensors.ambient if config.ambient == "distance" else sensors.voxel.astype(np.float32)
            features[AMBIENT_FEATURE[config.ambient]] = ambient
        return features

    def recomputed_proximity(
        self, seq: Sequence, distance: MeshDistance, rig: SensorRig, hands6d: torch.Tensor
    ) -> np.ndarray:
        """(T, 2, 99) exp(-w d) of the samples of the hands (T, 2, 15, 6), exact distances."""
        fingers = sixd_to_matrix(hands6d.to(self.body.dtype))
        sensed = compute_sensors(self.body, seq, distance, self.sensor_config, fingers=fingers, rig=rig, ambient=False)
        return sensed.proximity

    def predict_sequence(self, seq: Sequence, distance: MeshDistance) -> Prediction:
        """All stages on one sequence (``distance``: its object's, from the cleaned mesh)."""
        self.check_sequence(seq)
        timings: dict[str, float] = {}
        rig, arms = self.rig(seq.shape), None
        if self.anet is not None:
            with timed(timings, "anet"):
                arms = self.denoise(seq, distance, rig)
                seq = with_rotvec(seq, replace_joints(seq.joint_rotvec(), self.spec.arm_joints, arms))
        with timed(timings, "sensors"):
            features = self.stage1_features(seq, distance, rig)
        with timed(timings, "cnet"):
            windows = sequence_windows(features, cnet_features(self.cnet.config, targets=False), future=1)
            hands6d = cnet_hands(self.cnet, cnet_inputs(windows, self.spec, self.cnet.config), self.batch_size)
        hands_cnet = sixd_to_matrix(hands6d)
        hands, proximity = hands_cnet, None
        if self.rnet is not None:
            with timed(timings, "recompute"):
                proximity = self.recomputed_proximity(seq, distance, rig, hands6d)
            with timed(timings, "rnet"):
                refined = refine(self.rnet, features["body_rot6d"], hands6d, seq.shape, proximity, self.batch_size)
                hands = sixd_to_matrix(refined)
        timings["total"] = sum(timings.values())
        return Prediction(seq.sequence_id, hands, hands_cnet, arms, proximity, self.spec.arm_joints, timings)

    # -- files ----------------------------------------------------------------------------------

    def provenance(self, source: Path | None = None) -> dict[str, str]:
        """What an upgraded file records: hands predicted, the stages, weights and config hashes, source."""
        out = {
            "hands": "grip-predicted",
            "hands_stages": "+".join(self.models),
            "arms": "grip-anet-denoised" if self.anet is not None else "input",
            "predict_config_hash": self.config_hash,
            "predict_grip_version": grip.__version__,
        }
        out |= {f"predict_{kind}_sha256": digest for kind, digest in self.weights_sha256.items()}
        if source is not None:
            out |= {"predict_source_file": str(source), "predict_source_sha256": sha256_file(source)}
        return out

    def predict_many(
        self,
        paths: Iterable[str | Path],
        out_dir: str | Path,
        mesh: str | Path | None = None,
        stream: bool = False,
        progress: bool = True,
    ) -> PredictReport:
        """Upgrade sequence files into ``out_dir/<input file name>``; a failing file is recorded and skipped.

        ``mesh``: one cleaned mesh for every sequence (default: each file's ``object/mesh``);
        ``stream``: run each sequence frame by frame through ``StreamingPredictor`` (same outputs).
        """
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        report, distances = PredictReport(), {}
        for path in tqdm([Path(p) for p in paths], desc="predict", unit="seq", disable=not progress):
            try:
                prediction = self._upgrade_file(path, out / path.name, mesh, distances, stream, report)
            except Exception as exc:  # one sequence's failure of any kind is recorded; the others go on
                report.failed[str(path)] = f"{type(exc).__name__}: {exc}"
                log.error("predict: %s: %s", path, exc)
                continue
            report.written[str(path)] = str(out / path.name)
            report.frames += prediction.n_frames
            for stage, seconds in prediction.timings.items():
                report.timings[stage] = report.timings.get(stage, 0.0) + seconds
        return report

    def _upgrade_file(
        self,
        path: Path,
        target: Path,
        mesh: str | Path | None,
        distances: dict[Path, MeshDistance],
        stream: bool,
        report: PredictReport,
    ) -> Prediction:
        if str(target) in report.written.values():
            raise ValueError(f"another input has the file name {path.name}: its output {target} was written already")
        if target.resolve() == path.resolve():
            raise ValueError(f"the output {target} would overwrite the input: choose another --out")
        seq = read_sequence(path)
        mesh_path = resolve_mesh(seq, path, Path(mesh) if mesh is not None else None)
        if mesh_path not in distances:
            distances[mesh_path] = distance_for_mesh(mesh_path)
        if stream:
            from grip.inference.streaming import stream_sequence

            prediction = stream_sequence(self, seq, distances[mesh_path])
        else:
            prediction = self.predict_sequence(seq, distances[mesh_path])
        relative = os.path.relpath(mesh_path.resolve(), target.parent.resolve())
        upgraded = upgraded_sequence(seq, prediction, self.body, self.provenance(path), relative)
        if mesh is not None:
            upgraded.object_mesh_sha256 = sha256_file(mesh_path, chars=16)
        write_sequence(upgraded, target)
        return prediction


def upgraded_sequence(
    seq: Sequence,
    prediction: Prediction,
    body: BodyModel,
    provenance: dict[str, str],
    object_mesh: str | None = None,
) -> Sequence:
    """``seq`` with the predicted fingers (and ANet's arms) in ``pose``; all else kept (``hands_gt``
    included), ``provenance`` added, ``object_mesh`` replaced when given (a path valid from the new
    file's folder). The creation time becomes the time of writing."""
    fingers = body.finger_joint_index().reshape(-1).tolist()
    hands = prediction.hands.reshape(prediction.n_frames, len(fingers), 3, 3)
    rotvec = replace_joints(seq.joint_rotvec(), fingers, hands)
    if prediction.arms is not None:
        rotvec = replace_joints(rotvec, prediction.arm_joints, prediction.arms)
    kept = {k: v for k, v in seq.provenance.items() if k != "created_utc"}
    upgraded = with_rotvec(seq, rotvec)
    return dataclasses.replace(
        upgraded, root_orient=seq.root_orient, object_mesh=object_mesh or seq.object_mesh, provenance=kept | provenance
    )
