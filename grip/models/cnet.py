"""CNet, the consistency network: both hands at frames t and t+1 from body motion and hand sensors.

Inputs (named, per sample; F = 2 frames t, t+1; H = 2 hands (left, right)):

* ``body_rot6d`` (F, Nb, 6): rotations of ``spec.body_joints`` (6D, first two columns);
* ``body_shape`` (S,);
* ``proximity`` (F, H, 99): stage-1 proximity exp(-50 d)  [if ``config.proximity``];
* ``ambient`` (F, H, A) exp(-5 d), or ``voxel`` (F, H, A) occupancy  [per ``config.ambient``];
* ``future`` (H, n, 2): mean hand-object distance and its rate at t+1 .. t+n, from frame t
  [if ``config.n_future`` > 0; the first n of the stored cues]. As in the paper's input
  (d_{t:t+n}) and its 4830 numbers for SMPL-X: one set of cues, not one per frame (those of
  t+1 would repeat n - 1 of them).

The concatenated input is batch-normalised, encoded (residual blocks, dropout) and mapped
to two codes. With latent temporal consistency (LTC) they are the global code z_t and a
residual r, and z_{t+1} = z_t + r; otherwise (the ablations) they are two independent codes.
ONE decoder module decodes both codes (one call on the 2B stacked codes) to both hands'
15 x 6D rotations and the 2 x 99 proximity values (sigmoid).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from grip.geometry.rotations import matrix_to_6d
from grip.models.blocks import flatten_inputs, n_features, residual_stack
from grip.models.config import CNetConfig, InputSpec

N_FRAMES = 2
N_HANDS = 2
AMBIENT_FEATURE = {"distance": "ambient", "voxel": "voxel"}


def identity_6d(count: int) -> torch.Tensor:
    """(count * 6,) the identity rotation's 6D, repeated: the rotation heads' initial bias."""
    return matrix_to_6d(torch.eye(3)).repeat(count)


@dataclass
class CNetOutput:
    """rot6d (B, 2 frames, 2 hands, 15, 6); proximity (B, 2, 2, 99) in (0, 1); codes (B, 2, latent)
    decoded for t and t+1; residual (B, latent) (LTC only, else None)."""

    rot6d: torch.Tensor
    proximity: torch.Tensor
    codes: torch.Tensor
    residual: torch.Tensor | None


class HandDecoder(nn.Module):
    """The shared decoder: code (B, latent) -> rotations (B, 2, 15, 6), proximity (B, 2, 99)."""

    def __init__(self, latent: int, width: int, blocks: int, spec: InputSpec) -> None:
        super().__init__()
        self.n_fingers, self.n_samples = spec.n_finger_joints, spec.n_hand_samples
        self.trunk = residual_stack(latent, [width] * blocks)
        self.rotation = nn.Linear(width, N_HANDS * self.n_fingers * 6)
        self.proximity = nn.Linear(width, N_HANDS * self.n_samples)
        with torch.no_grad():
            self.rotation.bias.copy_(identity_6d(N_HANDS * self.n_fingers))

    def forward(self, code: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.trunk(code)
        rot = self.rotation(h).reshape(-1, N_HANDS, self.n_fingers, 6)
        prox = torch.sigmoid(self.proximity(h)).reshape(-1, N_HANDS, self.n_samples)
        return rot, prox


class CNet(nn.Module):
    """See the module docstring. ``CNet(config, spec)``; ``forward(inputs) -> CNetOutput``."""

    kind = "cnet"

    def __init__(self, config: CNetConfig, spec: InputSpec) -> None:
        super().__init__()
        if config.n_future > spec.n_future_stored:
            raise ValueError(
                f"CNetConfig.n_future = {config.n_future} exceeds the {spec.n_future_stored} future frames "
                "of the sensor config"
            )
        self.config, self.spec = config, spec
        self.shapes = input_shapes(config, spec)
        n_in = n_features(self.shapes)
        self.input_norm = nn.BatchNorm1d(n_in)
        self.encoder = residual_stack(n_in, config.encoder_widths, config.dropout)
        self.to_codes = nn.Linear(config.encoder_widths[-1], 2 * config.latent)
        self.decoder = HandDecoder(config.latent, config.decoder_width, config.decoder_blocks, spec)

    def forward(self, inputs: dict[str, torch.Tensor]) -> CNetOutput:
        x = self.input_norm(flatten_inputs(inputs, self.shapes, "CNet"))
        first, second = self.to_codes(self.encoder(x)).chunk(2, dim=1)
        ltc = self.config.consistency == "latent"
        following = first + second if ltc else second
        batch = x.shape[0]
        rot, prox = self.decoder(torch.cat([first, following], dim=0))  # one decoder, both frames
        return CNetOutput(
            rot6d=rot.reshape(N_FRAMES, batch, *rot.shape[1:]).transpose(0, 1),
            proximity=prox.reshape(N_FRAMES, batch, *prox.shape[1:]).transpose(0, 1),
            codes=torch.stack([first, following], dim=1),
            residual=second if ltc else None,
        )

    @torch.inference_mode()
    def predict_hands(self, inputs: dict[str, torch.Tensor], batch_size: int = 1024) -> torch.Tensor:
        """Both hands at frame t, (B, 2, 15, 6) float32 on the CPU, for named inputs (B, ...) of windows (t, t+1).

        ``forward`` decodes the codes of t and t+1; inference reads frame t only, so only frame t's
        code (the first) is decoded: the same values, without the second decoder pass. The inputs go
        to the network's device and dtype in batches of ``batch_size``; call ``eval()`` first.
        """
        weight = next(self.parameters())
        n_frames, out = next(iter(inputs.values())).shape[0], []
        for start in range(0, n_frames, batch_size):
            chunk = {k: v[start : start + batch_size].to(weight.device, weight.dtype) for k, v in inputs.items()}
            x = self.input_norm(flatten_inputs(chunk, self.shapes, "CNet"))
            code = self.to_codes(self.encoder(x))[:, : self.config.latent]
            out.append(self.decoder(code)[0].float().cpu())
        return torch.cat(out)


def input_shapes(config: CNetConfig, spec: InputSpec) -> dict[str, tuple[int, ...]]:
    """Named per-sample input shapes, in concatenation order (see the module docstring)."""
    shapes: dict[str, tuple[int, ...]] = {
        "body_rot6d": (N_FRAMES, spec.n_body_joints, 6),
        "body_shape": (spec.shape_dim,),
    }
    if config.proximity:
        shapes["proximity"] = (N_FRAMES, N_HANDS, spec.n_hand_samples)
    if config.ambient != "none":
        shapes[AMBIENT_FEATURE[config.ambient]] = (N_FRAMES, N_HANDS, spec.n_ambient)
    if config.n_future > 0:
        shapes["future"] = (N_HANDS, config.n_future, 2)
    return shapes
