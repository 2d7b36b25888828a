"""Model files and training states: safetensors tensors plus a JSON header, never pickles.

Format (one file each, ``.safetensors``): the tensors, and in the safetensors metadata one key
``grip`` holding a JSON string. A single file cannot lose its description, and the header is
plain JSON that ``safetensors`` parses without executing anything; loading reads nothing else
(``torch.load`` / ``pickle`` are never called), so a pickle renamed to ``.safetensors`` fails
as "not a safetensors file".

* Model file (``grip.model`` v1): tensors = the module's ``state_dict`` (optionally float16,
  cast back to float32 on load); header = kind, model config, input spec (body model id,
  joints, shape size, the full sensor config), the sensor config's digest, stored dtype,
  free ``info`` and ``content_sha256`` (``content_digest``: sha256 of the rest of the header and
  of every tensor's name, dtype, shape and bytes; files written before it have none), which
  ``grip.models.verify.verify_weights`` checks where no ``card.json`` lists the file.
  ``load_model`` rebuilds the network and refuses a file whose spec differs from the given body
  model and sensor config, naming the field.
* Training state (``grip.train_state`` v1): tensors = ``model.*`` (state dict, float32),
  ``optim.<param>.<key>`` (Adam's per-parameter tensors, ``step`` included) and the RNG
  states as uint8: ``rng.torch`` (global: dropout), ``rng.generator`` (the trainer's: epoch
  order, noise), ``rng.cuda`` on GPU; header = the optimizer's param groups, the scheduler's
  state, numpy's and Python's RNG states, and the caller's metadata (epoch, history, configs).
"""

from __future__ import annotations

import hashlib
import json
import random
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import load_file, save_file
from torch import nn

import grip
from grip.body.base import BodyModel
from grip.files import atomic_path
from grip.models.anet import ANet
from grip.models.cnet import CNet
from grip.models.config import (
    ANetConfig,
    CNetConfig,
    InputSpec,
    RNetConfig,
    SpecMismatchError,
    check_equal,
    from_json,
    to_json,
)
from grip.models.rnet import RNet
from grip.sensors.features import SensorConfig

MODEL_FORMAT = "grip.model"
STATE_FORMAT = "grip.train_state"
FORMAT_VERSION = 1
HEADER_KEY = "grip"
CONTENT_KEY = "content_sha256"  # the model header's digest of itself and the tensors (``content_digest``)
MODEL_KINDS: dict[str, tuple[type[nn.Module], type]] = {
    "cnet": (CNet, CNetConfig),
    "rnet": (RNet, RNetConfig),
    "anet": (ANet, ANetConfig),
}


class ModelFileError(ValueError):
    """A model or training-state file is unreadable or of the wrong format; names the file."""


def _atomic_save(tensors: dict[str, torch.Tensor], header: dict[str, Any], path: Path) -> Path:
    """Write tensors + JSON header to ``path`` via a temporary name and a rename."""
    tensors = {k: v.detach().cpu().contiguous() for k, v in tensors.items()}
    with atomic_path(path) as tmp:
        save_file(tensors, str(tmp), metadata={HEADER_KEY: json.dumps(header)})
    return path


def read_header(path: str | Path, expected_format: str = MODEL_FORMAT) -> dict[str, Any]:
    """The JSON header of a grip safetensors file, without loading tensors; ModelFileError if not one."""
    path = Path(path)
    if not path.is_file():
        raise ModelFileError(f"{path}: does not exist")
    try:
        with safe_open(str(path), framework="pt") as f:
            metadata = f.metadata() or {}
    except (SafetensorError, OSError) as exc:
        raise ModelFileError(
            f"{path}: is not a safetensors file ({exc}); grip reads only safetensors + JSON, never pickles"
        ) from exc
    try:
        header = json.loads(metadata[HEADER_KEY])
    except (KeyError, json.JSONDecodeError) as exc:
        raise ModelFileError(f"{path}: has no grip header (metadata key {HEADER_KEY!r} with JSON)") from exc
    if header.get("format") != expected_format or header.get("format_version") != FORMAT_VERSION:
        raise ModelFileError(
            f"{path}: is {header.get('format')!r} v{header.get('format_version')}, "
            f"expected {expected_format!r} v{FORMAT_VERSION}"
        )
    return header


def content_digest(header: dict[str, Any], tensors: dict[str, torch.Tensor]) -> str:
    """sha256 of a model file's content: its header (without ``CONTENT_KEY``, keys sorted) and every tensor's
    name, dtype, shape and bytes (as stored: a float16 file's float16 bytes), in name order."""
    rest = json.loads(json.dumps({k: v for k, v in header.items() if k != CONTENT_KEY}))  # as a reader parses it
    digest = hashlib.sha256(json.dumps(rest, sort_keys=True).encode())
    for name in sorted(tensors):
        tensor = tensors[name].detach().cpu().contiguous().reshape(-1)
        digest.update(f"\n{name}:{tensor.dtype}:{tuple(tensors[name].shape)}\n".encode())
        digest.update(tensor.view(torch.uint8).numpy().tobytes())
    return digest.hexdigest()


def stored_content_digest(path: str | Path) -> tuple[str | None, str]:
    """(the ``content_sha256`` a model file's header holds, None if it holds none; the digest of its content now)."""
    path = Path(path)
    header = read_header(path)
    stored = header.get(CONTENT_KEY)
    return (stored if isinstance(stored, str) else None), content_digest(header, _load_tensors(path))


def _load_tensors(path: Path) -> dict[str, torch.Tensor]:
    try:
        return load_file(str(path))
    except (SafetensorError, OSError) as exc:
        raise ModelFileError(f"{path}: tensors are unreadable ({exc})") from exc


# -- model files --------------------------------------------------------------------------------


def save_model(model: nn.Module, path: str | Path, half: bool = False, info: dict[str, Any] | None = None) -> Path:
    """Write a model file: weights (float16 when ``half``) and the header (kind, config, spec)."""
    tensors = {
        k: (v.half() if half and v.is_floating_point() else v.float() if v.is_floating_point() else v)
        .detach()
        .cpu()
        .contiguous()
        for k, v in model.state_dict().items()
    }
    header = {
        "format": MODEL_FORMAT,
        "format_version": FORMAT_VERSION,
        "kind": model.kind,
        "config": to_json(model.config),
        "spec": model.spec.to_json(),
        "sensor_digest": model.spec.sensor.digest(),
        "stored_dtype": "float16" if half else "float32",
        "grip_version": grip.__version__,
        "info": info or {},
    }
    header[CONTENT_KEY] = content_digest(header, tensors)
    return _atomic_save(tensors, header, Path(path))


def build_model(kind: str, config: Any, spec: InputSpec) -> nn.Module:
    """A fresh network of ``kind`` ("cnet", "rnet", "anet")."""
    if kind not in MODEL_KINDS:
        raise ValueError(f"unknown model kind {kind!r}; one of {list(MODEL_KINDS)}")
    return MODEL_KINDS[kind][0](config, spec)


def load_model(path: str | Path, body: BodyModel, sensor_config: SensorConfig, kind: str | None = None) -> nn.Module:
    """Load a model file for ``body`` and ``sensor_config`` (eval mode, float32, CPU).

    Raises ModelFileError for a file that is not a grip model (or not of ``kind``), and
    SpecMismatchError naming the field when the file was made for another body model or
    other sensor settings.
    """
    return load_model_for_spec(path, InputSpec.from_body(body, sensor_config), kind)


def load_model_for_spec(path: str | Path, spec: InputSpec, kind: str | None = None) -> nn.Module:
    """``load_model`` against an explicit ``InputSpec``."""
    path = Path(path)
    header = read_header(path)
    stored_kind = header.get("kind")
    if stored_kind not in MODEL_KINDS or (kind is not None and stored_kind != kind):
        raise ModelFileError(f"{path}: holds a {stored_kind!r} model, expected {kind or list(MODEL_KINDS)!r}")
    stored_spec, given = header["spec"], spec.to_json()
    where = f"{path}: input spec"
    if stored_spec.get("body_model") != given["body_model"]:
        raise SpecMismatchError(where, "body_model", stored_spec.get("body_model"), given["body_model"])
    check_equal(where, stored_spec, given)
    if header.get("sensor_digest") != spec.sensor.digest():
        raise SpecMismatchError(where, "sensor_digest", header.get("sensor_digest"), spec.sensor.digest())
    config = from_json(MODEL_KINDS[stored_kind][1], header["config"], f"{path}: config")
    model = build_model(stored_kind, config, spec)
    tensors = {k: v.float() if v.is_floating_point() else v for k, v in _load_tensors(path).items()}
    try:
        model.load_state_dict(tensors, strict=True)
    except RuntimeError as exc:
        raise ModelFileError(f"{path}: weights do not fit the stored config ({exc})") from exc
    return model.eval()


# -- training states ----------------------------------------------------------------------------


def _rng_json() -> dict[str, Any]:
    name, keys, pos, has_gauss, cached = np.random.get_state()
    version, state, gauss = random.getstate()
    return {
        "numpy": [name, keys.tolist(), int(pos), int(has_gauss), float(cached)],
        "python": [version, list(state), gauss],
    }


def _set_rng_json(rng: dict[str, Any]) -> None:
    name, keys, pos, has_gauss, cached = rng["numpy"]
    np.random.set_state((name, np.asarray(keys, dtype=np.uint32), pos, has_gauss, cached))
    version, state, gauss = rng["python"]
    random.setstate((version, tuple(state), gauss))


def save_train_state(
    path: str | Path,
    model: nn.Module,
    optimizer: torch.optim.Optimizer,
    scheduler: torch.optim.lr_scheduler.ReduceLROnPlateau,
    generator: torch.Generator,
    meta: dict[str, Any],
) -> Path:
    """Everything a resumed run needs to continue bit-for-bit (see the module docstring)."""
    tensors = {f"model.{k}": v for k, v in model.state_dict().items()}
    optim = optimizer.state_dict()
    scalars: dict[str, dict[str, Any]] = {}
    for index, state in optim["state"].items():
        for key, value in state.items():
            if isinstance(value, torch.Tensor):
                tensors[f"optim.{index}.{key}"] = value
            else:
                scalars.setdefault(str(index), {})[key] = value
    tensors["rng.torch"] = torch.get_rng_state()
    tensors["rng.generator"] = generator.get_state()
    device = next(model.parameters()).device
    if device.type == "cuda":
        tensors["rng.cuda"] = torch.cuda.get_rng_state(device)
    header = {
        "format": STATE_FORMAT,
        "format_version": FORMAT_VERSION,
        "optimizer": {"param_groups": optim["param_groups"], "scalars": scalars},
        "scheduler": scheduler.state_dict(),
        "rng": _rng_json(),
        "meta": meta,
    }
    return _atomic_save(tensors, header, Path(path))


def load_train_state(
    path: str | Path,
    model: nn.Module,
    optimizer: torch.optim.Optimizer,
    scheduler: torch.optim.lr_scheduler.ReduceLROnPlateau,
    generator: torch.Generator,
) -> dict[str, Any]:
    """Restore a ``save_train_state`` file into the given objects (and the global RNGs); its ``meta``."""
    path = Path(path)
    header = read_header(path, STATE_FORMAT)
    tensors = _load_tensors(path)
    device = next(model.parameters()).device
    model.load_state_dict({k[6:]: v for k, v in tensors.items() if k.startswith("model.")}, strict=True)
    state: dict[int, dict[str, Any]] = {}
    for key, value in tensors.items():
        if key.startswith("optim."):
            _, index, name = key.split(".", 2)
            state.setdefault(int(index), {})[name] = value  # load_state_dict moves them
    for index, values in header["optimizer"]["scalars"].items():
        state.setdefault(int(index), {}).update(values)
    optimizer.load_state_dict({"state": state, "param_groups": header["optimizer"]["param_groups"]})
    scheduler.load_state_dict(header["scheduler"])
    torch.set_rng_state(tensors["rng.torch"])
    generator.set_state(tensors["rng.generator"])
    if "rng.cuda" in tensors and device.type == "cuda":
        torch.cuda.set_rng_state(tensors["rng.cuda"], device)
    _set_rng_json(header["rng"])
    return header["meta"]
