"""Streaming inference: frames in one at a time, each frame's hands out as soon as its look-ahead is in.

CNet at frame t reads frames t and t+1 and the future cues of t+1 .. t+n (n = CNet's
``n_future``), so frame t is emitted when frame t + L has arrived, L = max(n, 1): 10 frames =
1/3 s at 30 fps for the paper's model, plus the compute of one frame. With ANet, the arms of
frame a need the input frames up to a + F - 1 (F = ANet's ``n_frames``), so the hands see frame a
F - 1 frames later: L + F - 1 frames in all (15 = 0.5 s for the defaults). ``latency_frames``
gives it. Only those frames are buffered; each frame's stage-1 sensors are computed once, when
it arrives.

``flush()`` ends the sequence: the frames still waiting are emitted with the last frame
repeated, as in training and in the batched pipeline. The outputs equal
``Pipeline.predict_sequence``'s on the same sequence, up to the float rounding of per-frame
versus batched products (the same functions compute both).

The contact projection (``grip.inference.projection``) smooths over time and works on a whole
sequence, so the emitted frames are the networks' hands; ``stream_sequence`` runs the pipeline's
projection, if it has one, on the whole streamed sequence (as ``predict_sequence`` does).
"""

from __future__ import annotations

import dataclasses
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch

from grip.data.sequence import Sequence
from grip.geometry.distance import MeshDistance
from grip.geometry.rotations import axis_angle_to_matrix, project_to_rotation, sixd_to_matrix
from grip.inference.steps import (
    FPS,
    Prediction,
    anet_step,
    object_velocity,
    replace_joints,
    timed,
    with_rotvec,
)
from grip.models.cnet import AMBIENT_FEATURE
from grip.models.inputs import cnet_inputs
from grip.runtime import torch_threads
from grip.sensors.features import SensorFeatures, body_rot6d, compute_sensors, future_cues

if TYPE_CHECKING:
    from grip.inference.pipeline import Pipeline


@dataclass
class FrameOutput:
    """One emitted frame (float32).

    Attributes:
        frame: its index in the stream.
        hands: (2, 15, 3, 3) final finger rotations; hands_cnet: (2, 15, 3, 3) CNet's.
        arms: (K, 3, 3) ANet's arm rotations, or None without ANet.
        proximity_refine: (2, 99) the proximity recomputed on CNet's hands, or None without RNet.
    """

    frame: int
    hands: torch.Tensor
    hands_cnet: torch.Tensor
    arms: torch.Tensor | None
    proximity_refine: np.ndarray | None


@dataclass
class _Frame:
    """One frame of body and object motion (``arms``: ANet's (K, 3, 3), once denoised)."""

    rotvec: np.ndarray  # (J, 3) axis-angles, root first
    root_transl: np.ndarray  # (3,)
    object_rotation: np.ndarray  # (3, 3)
    object_transl: np.ndarray  # (3,)
    arms: torch.Tensor | None = None


def mean_distance(proximity_sd: np.ndarray) -> torch.Tensor:
    """(B, 2, 99) signed distances -> (B, 2) mean of max(d, 0), the quantity of the future cues."""
    return torch.from_numpy(proximity_sd).clamp_min(0).mean(dim=-1)


class _Stage(ABC):
    """Frames in, one result per frame out once ``lookahead`` later frames are in (edges repeated on flush)."""

    lookahead: int

    def __init__(self) -> None:
        self.records: dict[int, object] = {}
        self.received = 0
        self.next = 0

    @abstractmethod
    def record(self, frame: _Frame) -> object:
        """What the stage keeps of an arriving frame."""

    @abstractmethod
    def emit(self, t: int, window: list, frames: list[int]) -> object:
        """The result for frame t from the records of frames t .. t + lookahead (their indices ``frames``:
        the last one repeated on flush)."""

    def push(self, frame: _Frame) -> list:
        self.records[self.received] = self.record(frame)
        self.received += 1
        return [self._emit(None) for _ in range(max(0, self.received - self.lookahead - self.next))]

    def flush(self) -> list:
        last = self.received - 1
        return [self._emit(last) for _ in range(self.received - self.next)]

    def _emit(self, last: int | None) -> object:
        t = self.next
        frames = [t + k if last is None else min(t + k, last) for k in range(self.lookahead + 1)]
        result = self.emit(t, [self.records[j] for j in frames], frames)
        del self.records[t]
        self.next += 1
        return result


@dataclass
class _ArmRecord:
    frame: _Frame
    arms: torch.Tensor  # (K, 3, 3) the input arms
    proximity: np.ndarray  # (2, 99) stage-1, on the input arms
    mean: torch.Tensor  # (2,)
    velocity: np.ndarray  # (3,)


class _ArmStage(_Stage):
    """ANet as its ``current_frame`` says (``grip.inference.steps``): frames in, frames with denoised arms out."""

    def __init__(self, owner: StreamingPredictor) -> None:
        super().__init__()
        self.owner, self.anet = owner, owner.pipeline.anet
        self.joints = list(owner.pipeline.spec.arm_joints)
        self.lookahead = self.anet.config.n_frames - 1
        self.current: torch.Tensor | None = None  # "clean" ANet: its estimate of the next frame
        self.sums: dict[int, torch.Tensor] = {}  # "noisy" ANet: summed estimates of frames still open
        self.previous_transl: np.ndarray | None = None

    def record(self, frame: _Frame) -> _ArmRecord:
        with timed(self.owner.timings, "anet"):
            sensors = self.owner.sensors(frame, ambient=False)
            previous = frame.object_transl if self.previous_transl is None else self.previous_transl
            self.previous_transl = frame.object_transl
            transl = np.stack([previous, frame.object_transl])  # frame 0: velocity 0, as in the batched path
            arms = axis_angle_to_matrix(torch.as_tensor(frame.rotvec[None, self.joints]))[0].float()
            velocity = object_velocity(transl, self.owner.fps)[-1]
            return _ArmRecord(frame, arms, sensors.proximity[0], mean_distance(sensors.proximity_sd)[0], velocity)

    def emit(self, t: int, window: list[_ArmRecord], frames: list[int]) -> _Frame:
        with timed(self.owner.timings, "anet"):
            noisy = self.anet.config.current_frame == "noisy"
            current = window[0].arms if noisy or self.current is None else self.current
            rates = future_cues(torch.stack([r.mean for r in window]), self.lookahead, self.owner.fps)[0, :, :, 1]
            following = torch.stack([r.arms for r in window[1:]])
            proximity = np.stack([window[0].proximity, window[1].proximity])
            velocity = np.stack([r.velocity for r in window])
            denoised = anet_step(self.anet, current, following, self.owner.shape, proximity, rates, velocity)
            if noisy:  # every window's estimates summed per frame; frame t has all of its own now
                for j, estimate in zip(frames, denoised, strict=True):
                    self.sums[j] = self.sums.get(j, 0) + estimate
                arms = project_to_rotation(self.sums.pop(t))
            else:
                self.current, arms = denoised[1], denoised[0]
        frame = window[0].frame
        rotvec = replace_joints(frame.rotvec[None], self.joints, arms[None])[0]
        return dataclasses.replace(frame, rotvec=rotvec, arms=arms)


@dataclass
class _HandRecord:
    frame: _Frame
    rot6d: np.ndarray  # (J, 6)
    features: dict[str, np.ndarray]  # stage-1 proximity (2, 99) and ambient or voxel (2, A)
    mean: torch.Tensor  # (2,)


class _HandStage(_Stage):
    """Stage-1 sensors, CNet, the recomputed proximity and RNet: frames in, ``FrameOutput`` out."""

    def __init__(self, owner: StreamingPredictor) -> None:
        super().__init__()
        self.owner, pipeline = owner, owner.pipeline
        self.cnet, self.rnet, self.spec = pipeline.cnet, pipeline.rnet, pipeline.spec
        self.config = self.cnet.config
        self.ambient = AMBIENT_FEATURE.get(self.config.ambient)
        self.lookahead = max(self.config.n_future, 1)
        self.shape = owner.shape.astype(np.float32)

    def record(self, frame: _Frame) -> _HandRecord:
        with timed(self.owner.timings, "sensors"):
            sensors = self.owner.sensors(frame, ambient=self.ambient is not None)
        features = {"proximity": sensors.proximity[0]}
        if self.ambient == "ambient":
            features["ambient"] = sensors.ambient[0]
        elif self.ambient == "voxel":
            features["voxel"] = sensors.voxel[0].astype(np.float32)
        return _HandRecord(frame, body_rot6d(frame.rotvec[None])[0], features, mean_distance(sensors.proximity_sd)[0])

    def emit(self, t: int, window: list[_HandRecord], frames: list[int]) -> FrameOutput:
        pair = window[:2]
        batch = {"body_rot6d": np.stack([r.rot6d for r in pair]), "body_shape": self.shape[None]}
        batch |= {name: np.stack([r.features[name] for r in pair]) for name in pair[0].features}
        inputs = {k: torch.as_tensor(v)[None] for k, v in batch.items()}
        n = self.config.n_future
        if n > 0:
            inputs["future"] = future_cues(torch.stack([r.mean for r in window[: n + 1]]), n, self.owner.fps)[:1][None]
        timings = self.owner.timings
        network = self.owner.pipeline
        with timed(timings, "cnet"):
            hands6d = network.with_mirror(
                lambda f: self.cnet.predict_hands(cnet_inputs(f, self.spec, self.config), 1), inputs
            )
        hands_cnet = sixd_to_matrix(hands6d)
        hands, proximity = hands_cnet, None
        if self.rnet is not None:
            with timed(timings, "recompute"):
                fingers = sixd_to_matrix(hands6d.to(self.owner.body.dtype))
                proximity = self.owner.sensors(window[0].frame, fingers=fingers, ambient=False).proximity
            with timed(timings, "rnet"):
                hands = sixd_to_matrix(network.refine_hands(window[0].rot6d[None], hands6d, self.shape, proximity))
        frame = window[0].frame
        return FrameOutput(t, hands[0], hands_cnet[0], frame.arms, None if proximity is None else proximity[0])


class StreamingPredictor:
    """``push`` one frame at a time, get the frames that became ready; ``flush`` at the end (module docstring).

    ``StreamingPredictor(pipeline, distance, shape, fps=30)``: the networks, the object's distance
    structure, the body shape (S,). A frame is its joint rotations (J, 3) axis-angle (root first,
    the input hands included, as in ``Sequence.joint_rotvec()``), root translation (3,), object
    rotation (3, 3) and translation (3,). ``push`` and ``flush`` run with ``pipeline.step_threads``
    torch threads (one by default, see ``grip.runtime.torch_threads``).
    """

    def __init__(self, pipeline: Pipeline, distance: MeshDistance, shape: np.ndarray, fps: float = FPS) -> None:
        if abs(fps - FPS) > 1e-6:
            raise ValueError(f"the networks run at {FPS:g} fps, the stream is at {fps:g}: resample it first")
        self.pipeline, self.distance, self.fps = pipeline, distance, float(fps)
        self.body = pipeline.body
        self.shape = np.asarray(shape)
        self.rig = pipeline.rig(self.shape)
        self.arm_stage = _ArmStage(self) if pipeline.anet is not None else None
        self.hand_stage = _HandStage(self)
        self.finished = False
        self.timings: dict[str, float] = {}  # seconds per stage so far

    @property
    def latency_frames(self) -> int:
        """Frames between a frame's arrival and its output (0 would be: out at once)."""
        return self.hand_stage.lookahead + (self.arm_stage.lookahead if self.arm_stage is not None else 0)

    def sensors(self, frame: _Frame, fingers: torch.Tensor | None = None, ambient: bool = True) -> SensorFeatures:
        """The sensors of one frame (stage-1 hands, or ``fingers`` (1, 2, 15, 3, 3)): ``compute_sensors``."""
        seq = Sequence(
            sequence_id="stream",
            body_model=self.body.name,
            shape=self.shape,
            root_orient=frame.rotvec[None, 0],
            root_transl=frame.root_transl[None],
            pose=frame.rotvec[None, 1:],
            fps=self.fps,
            object_id="stream",
            object_mesh="stream",
            object_mesh_sha256="",
            object_rotation=frame.object_rotation[None],
            object_transl=frame.object_transl[None],
        )
        config = self.pipeline.sensor_config
        return compute_sensors(self.body, seq, self.distance, config, fingers=fingers, rig=self.rig, ambient=ambient)

    def push(
        self,
        joint_rotvec: np.ndarray,
        root_transl: np.ndarray,
        object_rotation: np.ndarray,
        object_transl: np.ndarray,
    ) -> list[FrameOutput]:
        """Add the next frame; the outputs of the frames it completed (none until ``latency_frames`` are in)."""
        if self.finished:
            raise RuntimeError("this stream was flushed; start a new StreamingPredictor")
        frame = _Frame(*(np.asarray(x) for x in (joint_rotvec, root_transl, object_rotation, object_transl)))
        with torch_threads(self.pipeline.step_threads):
            frames = self.arm_stage.push(frame) if self.arm_stage is not None else [frame]
            return [out for f in frames for out in self.hand_stage.push(f)]

    def flush(self) -> list[FrameOutput]:
        """End the stream: the outputs of every frame still waiting (the last frame repeated as look-ahead)."""
        self.finished = True
        with torch_threads(self.pipeline.step_threads):
            frames = self.arm_stage.flush() if self.arm_stage is not None else []
            outputs = [out for f in frames for out in self.hand_stage.push(f)]
            return outputs + self.hand_stage.flush()


def stream_sequence(pipeline: Pipeline, seq: Sequence, distance: MeshDistance) -> Prediction:
    """A whole sequence through a ``StreamingPredictor``, frame by frame, as a ``Prediction`` (timings: the
    stages', and "stream" = "total" = the wall time)."""
    pipeline.check_sequence(seq)
    start = time.perf_counter()
    predictor = StreamingPredictor(pipeline, distance, seq.shape, seq.fps)
    rotvec = seq.joint_rotvec()
    outputs: list[FrameOutput] = []
    for t in range(seq.n_frames):
        outputs += predictor.push(rotvec[t], seq.root_transl[t], seq.object_rotation[t], seq.object_transl[t])
    outputs += predictor.flush()
    arms = torch.stack([o.arms for o in outputs]) if pipeline.anet is not None else None
    proximity = np.stack([o.proximity_refine for o in outputs]) if pipeline.rnet is not None else None
    hands, report, timings = torch.stack([o.hands for o in outputs]), None, dict(predictor.timings)
    if pipeline.projection is not None:
        body_seq = seq if arms is None else with_rotvec(seq, replace_joints(rotvec, pipeline.spec.arm_joints, arms))
        with timed(timings, "projection"):
            hands, report = pipeline.project_hands(body_seq, hands, distance)
    seconds = time.perf_counter() - start
    return Prediction(
        sequence_id=seq.sequence_id,
        hands=hands,
        hands_cnet=torch.stack([o.hands_cnet for o in outputs]),
        arms=arms,
        proximity_refine=proximity,
        arm_joints=pipeline.spec.arm_joints,
        timings={**timings, "stream": seconds, "total": seconds},
        projection=report,
    )
