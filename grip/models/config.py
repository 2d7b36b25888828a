"""Network configs (dataclasses) and the input spec the networks are built for.

Sizes are never hard-coded: an ``InputSpec`` comes from a body model and a sensor config
(``InputSpec.from_body``); each network derives its input and output sizes from its
config and the spec. Both are saved with every model file and checked when one is loaded.
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import asdict, dataclass
from typing import Any

from grip.body.base import HANDS, N_FINGER_JOINTS, N_HAND_SAMPLES, BodyModel
from grip.sensors.features import SensorConfig

AMBIENT_KINDS = ("distance", "voxel", "none")
CONSISTENCY_KINDS = ("latent", "output", "none")


class SpecMismatchError(ValueError):
    """A stored spec or config does not match what it is used with; names the field."""

    def __init__(self, where: str, field: str, stored: Any, given: Any) -> None:
        self.field, self.stored, self.given = field, stored, given
        super().__init__(f"{where}: field {field!r} is {stored!r} in the file but {given!r} here")


def to_json(config: Any) -> dict[str, Any]:
    """A dataclass as a JSON-serialisable dict (tuples become lists, nested dataclasses dicts)."""
    return _json_ready(asdict(config))


def _json_ready(value: Any) -> Any:
    """Tuples as lists, recursively (what a JSON round trip gives back, so stored and fresh values compare)."""
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_ready(v) for v in value]
    return value


def from_json(cls: type, data: dict[str, Any], where: str = "config") -> Any:
    """Rebuild a (possibly nested) dataclass written by ``to_json``; unknown fields raise, missing ones take
    their defaults."""
    unknown = sorted(set(data) - {f.name for f in dataclasses.fields(cls)})
    if unknown:
        raise ValueError(f"{where}: unknown {cls.__name__} fields {unknown}")
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for name, value in data.items():
        kind = hints[name]
        if dataclasses.is_dataclass(kind):
            value = from_json(kind, value, f"{where}.{name}")
        elif typing.get_origin(kind) is tuple:
            value = tuple(value)
        kwargs[name] = value
    return cls(**kwargs)


def check_equal(where: str, stored: dict[str, Any], given: dict[str, Any], prefix: str = "") -> None:
    """Raise ``SpecMismatchError`` on the first field (recursively, ``a.b``) that differs."""
    for key in sorted(set(stored) | set(given)):
        a, b = stored.get(key), given.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            check_equal(where, a, b, f"{prefix}{key}.")
        elif a != b:
            raise SpecMismatchError(where, prefix + key, a, b)


@dataclass(frozen=True)
class InputSpec:
    """What the networks read, for one body model and one sensor config.

    Attributes:
        body_model: the body model's id (``BodyModel.model_id``: name, version, topology).
        n_joints: joints of the body model (the rows of ``body_rot6d``).
        body_joints: (Nb,) joint indices read as the body pose (``body.body_joints()``).
        arm_joints: the joints ANet denoises, left arm then right arm (``arm_joints(side).denoise``).
        shape_dim: length of the shape vector.
        sensor: the sensor config the features were computed with.
        n_hand_samples, n_finger_joints: per hand (99 and 15).
    """

    body_model: str
    n_joints: int
    body_joints: tuple[int, ...]
    arm_joints: tuple[int, ...]
    shape_dim: int
    sensor: SensorConfig
    n_hand_samples: int = N_HAND_SAMPLES
    n_finger_joints: int = N_FINGER_JOINTS

    @classmethod
    def from_body(cls, body: BodyModel, sensor: SensorConfig) -> InputSpec:
        arms = tuple(int(j) for side in HANDS for j in body.arm_joints(side).denoise)
        return cls(
            body_model=body_id(body),
            n_joints=body.n_joints,
            body_joints=tuple(int(j) for j in body.body_joints()),
            arm_joints=arms,
            shape_dim=int(body.shape_dim),
            sensor=sensor,
        )

    def to_json(self) -> dict[str, Any]:
        """The spec as JSON; of the sensor config only what changes the features (no ``chunk_frames``)."""
        data = to_json(self)
        data["sensor"].pop("chunk_frames")
        return data

    @property
    def n_body_joints(self) -> int:
        return len(self.body_joints)

    @property
    def n_ambient(self) -> int:
        return self.sensor.n_ambient

    @property
    def n_future_stored(self) -> int:
        """Future frames of cues stored in the shards (a model may read fewer)."""
        return self.sensor.n_future

    @property
    def n_arm_joints(self) -> int:
        """Arm joints of both arms together."""
        return len(self.arm_joints)


def body_id(body: BodyModel) -> str:
    """The id that names a body model in specs (``model_id`` where the backend has one, else its name)."""
    return str(getattr(body, "model_id", body.name))


@dataclass(frozen=True)
class CNetConfig:
    """CNet: two frames of body and sensor inputs -> both hands at t and t+1.

    Attributes:
        encoder_widths: residual blocks of the encoder (dropout after each).
        latent: size of each code (global code of t, residual code of t+1).
        decoder_width, decoder_blocks: the shared decoder: latent -> width, then more blocks.
        dropout: after each encoder block.
        n_future: future frames of cues read (<= the stored ``sensor.n_future``).
        ambient: "distance" (exp(-5 d)), "voxel" (occupancy) or "none".
        proximity: read the stage-1 proximity sensor.
        consistency: "latent" (LTC: code(t+1) = code(t) + residual), "output" (two independent
            codes, a consistency loss on the decoded outputs) or "none" (two independent codes).
    """

    encoder_widths: tuple[int, ...] = (2048, 1024)
    latent: int = 256
    decoder_width: int = 1024
    decoder_blocks: int = 2
    dropout: float = 0.3
    n_future: int = 10
    ambient: str = "distance"
    proximity: bool = True
    consistency: str = "latent"

    def __post_init__(self) -> None:
        if self.ambient not in AMBIENT_KINDS:
            raise ValueError(f"CNetConfig.ambient must be one of {AMBIENT_KINDS}, got {self.ambient!r}")
        if self.consistency not in CONSISTENCY_KINDS:
            raise ValueError(f"CNetConfig.consistency must be one of {CONSISTENCY_KINDS}, got {self.consistency!r}")
        if self.n_future < 0 or self.decoder_blocks < 1 or not self.encoder_widths:
            raise ValueError("CNetConfig needs n_future >= 0, decoder_blocks >= 1 and encoder widths")


@dataclass(frozen=True)
class RNetConfig:
    """RNet: one frame's body pose, CNet hands and recomputed proximity -> refined hands.

    The output is a residual added to the input hands in 6D (zero-initialised head), so an
    untrained RNet returns CNet's hands.
    """

    width: int = 1024
    blocks: int = 4


@dataclass(frozen=True)
class ANetConfig:
    """ANet: current arm rotations and the next noisy frames -> corrections of ``n_frames`` frames.

    ``n_frames`` = the current frame plus ``n_frames - 1`` noisy future frames (6 in the paper).
    ``current_frame`` says how the network was trained, and so how inference runs it:

    * "clean" (the paper): trained with the ground-truth current frame; inference feeds each step
      the previous step's output for it (autoregressive), so its errors can accumulate;
    * "noisy": trained with the current frame as noisy as the others; inference runs every window
      of the input arms independently and averages the estimates of each frame (no feedback).
    """

    width: int = 512
    encoder_blocks: int = 4
    decoder_blocks: int = 4
    latent: int = 64
    n_frames: int = 6
    current_frame: str = "clean"

    def __post_init__(self) -> None:
        if self.n_frames < 2 or self.encoder_blocks < 1 or self.decoder_blocks < 1:
            raise ValueError("ANetConfig needs n_frames >= 2 and at least one encoder and decoder block")
        if self.current_frame not in ("clean", "noisy"):
            raise ValueError(f"ANetConfig.current_frame is 'clean' or 'noisy', got {self.current_frame!r}")
