"""Batched inference: the GRIP pipeline over whole sequences (``Pipeline``), and over many sequence files.

For one sequence of T frames (hands (left, right); K arm joints = ``spec.arm_joints``, left arm
then right; F = ANet's ``n_frames``):

1. ANet (optional) denoises the arms, as its ``ANetConfig.current_frame`` says ("clean":
   autoregressive, one frame per step; "noisy": every window independently, frames the chordal
   mean of their windows' estimates; see ``grip.inference.steps``). Its sensor inputs (proximity
   of t and t+1, distance rates, object velocity) are computed on the INPUT arms with the stage-1
   hands (training read those of the clean arms: the best available).
2. Stage-1 sensors on the body with the (denoised) arms and the stage-1 hands of the sensor
   config (``SensorConfig.hand_input``; the mean hand by default): ``sequence_features``, as
   the shards hold them.
3. CNet on the window (t, t+1) of every frame, edge frames repeated, batched: frame t's hands
   (``CNet.predict_hands``); with ``mirror``, once more on the mirror-image features (below).
4. The proximity sensor recomputed exactly on CNet's hands (``compute_sensors(fingers=...)``).
5. RNet (optional) refines CNet's hands with it.
6. The contact projection (optional, ``projection``: a ``ProjectionConfig``): the hands smoothed in time
   and their fingers moved out of the object (``grip.inference.projection``): the final hands.

Each stage is a method (``denoise``, ``stage1_features``, ``cnet_hands``, ``recomputed_proximity``,
``refine_hands``, ``project_hands``) that ``predict_sequence`` chains and the workflow's one-stage commands
(``grip.inference.stages``) call alone. ``grip.inference.upgrade.predict_many(pipeline, paths, out)``
runs it over sequence files and writes each upgraded sequence.
"""

from __future__ import annotations

import copy
import hashlib
import json
from pathlib import Path

import numpy as np
import torch

import grip
from grip.body import load_body_model
from grip.body.base import BodyModel
from grip.body.mirror import body_mirror
from grip.data.sequence import Sequence
from grip.files import portable_path, sha256_file
from grip.geometry.distance import MeshDistance
from grip.geometry.rotations import sixd_to_matrix
from grip.inference import MIRROR_MODES
from grip.inference.projection import ContactProjection, ProjectionConfig, ProjectionReport
from grip.inference.steps import (
    FPS,
    Prediction,
    denoise_arms,
    object_velocity,
    refine,
    replace_joints,
    timed,
    with_rotvec,
)
from grip.inference.weights import body_for_weights, sensor_config_of, state_digest
from grip.models import ANet, CNet, RNet, load_model
from grip.models.config import InputSpec, check_equal, to_json
from grip.models.inputs import cnet_features, cnet_inputs, sequence_windows
from grip.models.verify import verify_weights
from grip.runtime import ProcessCache, resolve_device, torch_threads
from grip.sensors.features import SensorConfig, SensorRig, compute_sensors, sensor_rig, sequence_features
from grip.sensors.mirror import mirror_features, mirror_hands6d

STAGE_CACHE = 4  # stage pipelines a process keeps (``Pipeline.for_stage``)
_STAGE_PIPELINES: ProcessCache[Pipeline] = ProcessCache(STAGE_CACHE)


class Pipeline:
    """The GRIP networks for one body model and sensor config; see the module docstring.

    ``Pipeline(body, cnet, rnet=None, anet=None, sensor_config=None)`` takes built networks (their
    input specs must match ``body`` and the sensor config, default: CNet's); ``from_files`` loads
    model files, ``for_stage`` one model file for one stage. ``batch_size`` frames go through CNet
    and RNet at once. The networks run in ``dtype``: float32 (the default), or bfloat16 (opt-in: fast
    on CPUs with AMX and on GPUs, at bfloat16's ~3 significant digits; the networks are then copies,
    the given ones unchanged). ``step_threads``: torch threads for per-frame work (ANet's steps;
    ``StreamingPredictor``'s default), see ``grip.runtime.torch_threads``. ``verified_by``: network ->
    how its file was verified (``WeightsCheck.verified_by``: "card" or "header"); a network missing
    there (built in memory, or a file allowed unverified) counts as unverified in the provenance.
    ``projection``: the settings of the contact projection after the networks, or None (the networks'
    hands as they are). ``mirror`` (CNet and RNet): "none" (one pass), "left" (a second pass on the
    mirror-image features, ``grip.sensors.mirror``, whose right hand, mirrored back, is the left hand: the
    left hand goes through what the network learnt for the right, where the training data holds more
    grasps) or "average" (both hands the mean of the two passes); the body model must be left-right
    symmetric (``grip.body.mirror``). Each stage combines its passes, so RNet refines the pair CNet's two
    passes made (measured to raise penetration with ``left``: bench/README.md, "left against right").
    """

    def __init__(
        self,
        body: BodyModel,
        cnet: CNet | None,
        rnet: RNet | None = None,
        anet: ANet | None = None,
        sensor_config: SensorConfig | None = None,
        device: str = "cpu",
        batch_size: int = 1024,
        weights_sha256: dict[str, str] | None = None,
        dtype: torch.dtype = torch.float32,
        step_threads: int | None = 1,
        verified_by: dict[str, str] | None = None,
        projection: ProjectionConfig | None = None,
        mirror: str = "none",
    ) -> None:
        given = {k: m for k, m in (("anet", anet), ("cnet", cnet), ("rnet", rnet)) if m is not None}
        if not given:
            raise ValueError("a pipeline needs at least one network")
        self.body, self.step_threads = body, step_threads
        self.sensor_config = sensor_config or (cnet if cnet is not None else next(iter(given.values()))).spec.sensor
        self.spec = InputSpec.from_body(body, self.sensor_config)
        self.device, self.batch_size, self.dtype = resolve_device(device), batch_size, dtype
        for kind, model in given.items():
            if model.kind != kind:
                raise ValueError(f"a {model.kind!r} network was given as the {kind}")
            where = f"{kind} input spec vs the body model and sensor config"
            check_equal(where, model.spec.to_json(), self.spec.to_json())
        hashes = weights_sha256 or {}
        self.weights_sha256 = {k: hashes.get(k) or state_digest(m) for k, m in given.items()}
        self.verified_by = {k: (verified_by or {}).get(k, "") for k in given}
        copied = dtype != torch.float32  # cast copies, so the given networks stay float32
        self.models = {k: (copy.deepcopy(m) if copied else m).eval().to(self.device, dtype) for k, m in given.items()}
        self.cnet, self.rnet, self.anet = (self.models.get(k) for k in ("cnet", "rnet", "anet"))
        self.projection = None if projection is None else ContactProjection(body, projection)
        if mirror not in MIRROR_MODES:
            raise ValueError(f"mirror must be one of {MIRROR_MODES}, got {mirror!r}")
        self.mirror = mirror
        if mirror != "none":
            body_mirror(body)  # MirrorError now, not at the first sequence, for a body that is not symmetric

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
        allow_unverified: bool = False,
        projection: ProjectionConfig | None = None,
        mirror: str = "none",
    ) -> Pipeline:
        """Load model files, each first verified (``verify_weights``: its card's sha256, else its header
        digest; ``WeightsVerificationError`` unless ``allow_unverified``) and checked against ``body`` and
        CNet's sensor config; their sha256 and whether they were verified go into the provenance.
        ``projection``: as in ``Pipeline``."""
        paths = {k: Path(p) for k, p in (("cnet", cnet_path), ("rnet", rnet_path), ("anet", anet_path)) if p}
        checks = {kind: verify_weights(path, allow_unverified) for kind, path in paths.items()}
        sensor = sensor_config_of(cnet_path)
        models = {kind: load_model(path, body, sensor, kind=kind) for kind, path in paths.items()}
        hashes = {kind: check.sha256 for kind, check in checks.items()}
        verified = {kind: check.verified_by for kind, check in checks.items()}
        rnet, anet = models.get("rnet"), models.get("anet")
        return cls(
            body,
            models["cnet"],
            rnet,
            anet,
            sensor,
            device,
            batch_size,
            hashes,
            dtype,
            verified_by=verified,
            projection=projection,
            mirror=mirror,
        )

    @classmethod
    def for_stage(
        cls,
        kind: str,
        path: str | Path,
        batch_size: int = 1024,
        allow_unverified: bool = False,
        smplx_dir: str | Path | None = None,
        projection: ProjectionConfig | None = None,
        mirror: str = "none",
    ) -> Pipeline:
        """The pipeline of one model file (``kind`` "anet", "cnet" or "rnet") for running its stage alone
        (``grip.inference.stages``): verified first as in ``from_files``, then the body model and sensor
        config its header names (SMPL-X weights: from ``smplx_dir``), on the CPU in float32, per-frame work
        on the caller's torch threads; ``projection`` (the RNet stage's) as in ``Pipeline``.

        Verified at every call; built once per process for the same file bytes (sha256) and settings, so the
        sequences of a chunk job share the network, its rigs and the projection's surfaces (the last
        ``STAGE_CACHE`` kept)."""
        check = verify_weights(path, allow_unverified)
        settings = None if projection is None else json.dumps(projection.to_json(), sort_keys=True)
        key = (cls, kind, check.sha256, check.verified_by, batch_size, str(smplx_dir), settings, mirror)

        def build() -> Pipeline:
            body, sensor = body_for_weights(path, smplx_dir), sensor_config_of(path)
            model = load_model(path, body, sensor, kind=kind)
            models = {k: model if k == kind else None for k in ("cnet", "rnet", "anet")}
            return cls(
                body,
                **models,
                sensor_config=sensor,
                batch_size=batch_size,
                weights_sha256={kind: check.sha256},
                step_threads=None,
                verified_by={kind: check.verified_by},
                projection=projection,
                mirror=mirror,
            )

        return _STAGE_PIPELINES.get(key, build)

    @property
    def weights_verified(self) -> bool:
        """True when every network's file was verified (``verify_weights``)."""
        return all(self.verified_by.values())

    @property
    def config_hash(self) -> str:
        """16 hex digits naming the stages, the networks' configs and the sensor config (not the weights)."""
        data = {"sensor": self.sensor_config.digest(), "fps": FPS, "dtype": str(self.dtype)}
        data |= {kind: to_json(model.config) for kind, model in self.models.items()}
        if self.projection is not None:
            data["projection"] = self.projection.config.to_json()
        if self.mirror != "none":
            data["mirror"] = self.mirror
        return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]

    def rig(self, shape: np.ndarray) -> SensorRig:
        """The sensor rig of a body shape (``grip.sensors.features.sensor_rig``: cached per process)."""
        return sensor_rig(self.body, shape, self.sensor_config)

    def for_sequence(self, seq: Sequence, smplx_dir: str | Path | None = None) -> Pipeline:
        """This pipeline on ``seq``'s own variant of the weights' body model (an SMPL-X subject of another gender
        than the weights': GRAB and InterCap name each subject's): the networks read shape and pose, not the
        template, so the sensors and forward kinematics use the subject's model. Itself when nothing differs."""
        gender = getattr(self.body, "gender", seq.gender)
        if seq.body_model != self.body.name or seq.gender == gender:
            return self
        body = load_body_model(seq.body_model, model_dir=smplx_dir, gender=seq.gender, dtype=self.body.dtype)
        spec = InputSpec.from_body(body, self.sensor_config)
        mine, theirs = self.spec.to_json(), spec.to_json()
        mine.pop("body_model")
        theirs.pop("body_model")
        check_equal(f"{body.name} ({seq.gender}) against the weights' ({gender})", mine, theirs)
        other = copy.copy(self)
        other.body, other.spec = body, spec
        if self.projection is not None:
            other.projection = ContactProjection(body, self.projection.config)
        return other

    def check_sequence(self, seq: Sequence) -> None:
        """ValueError unless ``seq`` is for this body model (name, joints, gender) and at the networks' 30 fps."""
        seq.check_body_model(self.body)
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
        """CNet's input features of every frame, (T, ...) named as in the shards (``sequence_features``)."""
        config = self.cnet.config
        features = sequence_features(
            self.body, seq, distance, self.sensor_config, rig, ambient=config.ambient != "none", ground_truth=False
        )
        return {name: features[name] for name in cnet_features(config, targets=False)}

    def cnet_hands(self, features: dict[str, np.ndarray]) -> torch.Tensor:
        """CNet's hands (T, 2, 15, 6) (raw 6D) from every frame's features (T, ...), e.g. ``stage1_features``."""
        return self.with_mirror(self._cnet_pass, features)

    def _cnet_pass(self, features: dict[str, np.ndarray]) -> torch.Tensor:
        windows = sequence_windows(features, cnet_features(self.cnet.config, targets=False), future=1)
        return self.cnet.predict_hands(cnet_inputs(windows, self.spec, self.cnet.config), self.batch_size)

    def with_mirror(self, network, features: dict[str, np.ndarray]) -> torch.Tensor:
        """``network(features)`` -> (T, 2, 15, 6) hands (features named as in the shards, (T, ...) or windows
        (T, F, ...)), with ``mirror`` applied: "left": the left hand is the
        network's RIGHT hand on the mirror-image features, mirrored back; "average": both hands the mean of
        the two passes' raw 6D; "none": one pass."""
        hands = network(features)
        if self.mirror == "none":
            return hands
        mirrored = mirror_hands6d(network(mirror_features(features, self.body)), self.body)
        if self.mirror == "left":
            return torch.stack([mirrored[:, 0], hands[:, 1]], dim=1)
        return 0.5 * (hands + mirrored)

    def proximity_of(self, seq: Sequence, distance: MeshDistance, rig: SensorRig, fingers: torch.Tensor) -> np.ndarray:
        """(T, 2, 99) exp(-w d) of the samples of the hands ``fingers`` (T, 2, 15, 3, 3), exact distances."""
        sensed = compute_sensors(self.body, seq, distance, self.sensor_config, fingers=fingers, rig=rig, ambient=False)
        return sensed.proximity

    def recomputed_proximity(
        self, seq: Sequence, distance: MeshDistance, rig: SensorRig, hands6d: torch.Tensor
    ) -> np.ndarray:
        """(T, 2, 99) exp(-w d) of the samples of the hands (T, 2, 15, 6), exact distances."""
        return self.proximity_of(seq, distance, rig, sixd_to_matrix(hands6d.to(self.body.dtype)))

    def refine_hands(
        self, rot6d: np.ndarray, hands6d: torch.Tensor, shape: np.ndarray, proximity: np.ndarray
    ) -> torch.Tensor:
        """RNet's hands (T, 2, 15, 6) from body rotations (T, J, 6), hands (T, 2, 15, 6), the body shape (S,)
        and the proximity recomputed on those hands (T, 2, 99) (``grip.inference.steps.refine``)."""
        features = {"body_rot6d": rot6d, "hands_in_rot6d": hands6d, "proximity_in": proximity}
        return self.with_mirror(
            lambda f: refine(
                self.rnet, f["body_rot6d"], f["hands_in_rot6d"], shape, f["proximity_in"], self.batch_size
            ),
            features,
        )

    def project_hands(
        self, seq: Sequence, hands: torch.Tensor, distance: MeshDistance
    ) -> tuple[torch.Tensor, ProjectionReport | None]:
        """The contact projection's hands (T, 2, 15, 3, 3) from hands (T, 2, 15, 3, 3) on ``seq``'s body and
        object, and its report; the hands unchanged and None without a projection."""
        if self.projection is None:
            return hands, None
        return self.projection.project(seq, hands, distance)

    def predict_sequence(self, seq: Sequence, distance: MeshDistance) -> Prediction:
        """All stages on one sequence (``distance``: its object's, from the cleaned mesh)."""
        if self.cnet is None:
            raise ValueError("this pipeline has no CNet (built for one stage): it cannot predict hands")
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
            hands6d = self.cnet_hands(features)
        hands_cnet = sixd_to_matrix(hands6d)
        hands, proximity = hands_cnet, None
        if self.rnet is not None:
            with timed(timings, "recompute"):
                proximity = self.recomputed_proximity(seq, distance, rig, hands6d)
            with timed(timings, "rnet"):
                hands = sixd_to_matrix(self.refine_hands(features["body_rot6d"], hands6d, seq.shape, proximity))
        report = None
        if self.projection is not None:
            with timed(timings, "projection"):
                hands, report = self.project_hands(seq, hands, distance)
        timings["total"] = sum(timings.values())
        return Prediction(
            seq.sequence_id, hands, hands_cnet, arms, proximity, self.spec.arm_joints, timings, projection=report
        )

    # -- files ----------------------------------------------------------------------------------

    def provenance(self, source: Path | None = None) -> dict[str, str]:
        """What an upgraded file records: hands predicted, the stages, weights and config hashes, source."""
        out = {
            "hands": "grip-predicted",
            "hands_stages": "+".join([*self.models, *(["projection"] if self.projection is not None else [])]),
            "arms": "grip-anet-denoised" if self.anet is not None else "input",
            "predict_config_hash": self.config_hash,
            "predict_grip_version": grip.__version__,
        }
        out |= {f"predict_{kind}_sha256": digest for kind, digest in self.weights_sha256.items()}
        if self.projection is not None:
            out["predict_projection"] = json.dumps(self.projection.config.to_json(), sort_keys=True)
        out["predict_mirror"] = self.mirror
        out["predict_weights_verified"] = "true" if self.weights_verified else "false"
        out |= {f"predict_{kind}_verified_by": by or "unverified" for kind, by in self.verified_by.items()}
        if source is not None:
            out |= {"predict_source_file": portable_path(source), "predict_source_sha256": sha256_file(source)}
        return out
