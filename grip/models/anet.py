"""ANet, the arm denoising network: the arm joints of F frames (the current one and F - 1 noisy next).

Inputs (named, per sample; F = ``config.n_frames``; K = ``spec.n_arm_joints``, left arm then right):

* ``arm_rot6d`` (K, 6): the current rotations of the arm joints (clean-ish, or as noisy as the rest
  when ``config.current_frame`` is "noisy");
* ``arm_residual6d`` (F - 1, K, 6): residual rotations of the next noisy frames, each relative to
  the frame before: R_{k-1}^T R_k for k = 1 .. F - 1 (R_0 = the current rotations);
* ``body_shape`` (S,);
* ``proximity`` (2 frames t, t+1, 2 hands, 99): stage-1 proximity;
* ``rates`` (2 hands, F - 1): rate of the mean hand-object distance at t+1 .. t+F-1 (the future cues);
* ``object_velocity`` (F, 3): m/s at t .. t+F-1.

The encoder maps the input to a global code z_0 and F - 1 residual codes r_k; the codes of the
frames are their cumulative sums z_k = z_0 + r_1 + ... + r_k (LTC over F frames). ONE decoder maps
each code to per-joint corrections C_k (K, 6) (6D, initially the identity): the denoised rotation
of frame k is R_k C_k, with R_k the input rotation of that frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from grip.models.blocks import flatten_inputs, n_features, residual_stack
from grip.models.cnet import identity_6d
from grip.models.config import ANetConfig, InputSpec


@dataclass
class ANetOutput:
    """corrections6d (B, F, K, 6); codes (B, F, latent)."""

    corrections6d: torch.Tensor
    codes: torch.Tensor


class ANet(nn.Module):
    """See the module docstring. ``ANet(config, spec)``; ``forward(inputs) -> ANetOutput``."""

    kind = "anet"

    def __init__(self, config: ANetConfig, spec: InputSpec) -> None:
        super().__init__()
        if config.n_frames - 1 > spec.n_future_stored:
            raise ValueError(
                f"ANetConfig.n_frames = {config.n_frames} needs {config.n_frames - 1} future frames of cues, "
                f"the sensor config has {spec.n_future_stored}"
            )
        self.config, self.spec = config, spec
        self.shapes = input_shapes(config, spec)
        n_in = n_features(self.shapes)
        self.input_norm = nn.BatchNorm1d(n_in)
        self.encoder = residual_stack(n_in, [config.width] * config.encoder_blocks)
        self.to_codes = nn.Linear(config.width, config.n_frames * config.latent)
        self.decoder = nn.Sequential(
            residual_stack(config.latent, [config.width] * config.decoder_blocks),
            nn.Linear(config.width, spec.n_arm_joints * 6),
        )
        head = self.decoder[-1]
        with torch.no_grad():
            nn.init.zeros_(head.weight)
            head.bias.copy_(identity_6d(spec.n_arm_joints))

    def forward(self, inputs: dict[str, torch.Tensor]) -> ANetOutput:
        x = self.input_norm(flatten_inputs(inputs, self.shapes, "ANet"))
        batch, frames, latent = x.shape[0], self.config.n_frames, self.config.latent
        codes = self.to_codes(self.encoder(x)).reshape(batch, frames, latent).cumsum(dim=1)
        out = self.decoder(codes.transpose(0, 1).reshape(frames * batch, latent))  # one decoder, all frames
        corrections = out.reshape(frames, batch, self.spec.n_arm_joints, 6).transpose(0, 1)
        return ANetOutput(corrections6d=corrections, codes=codes)


def input_shapes(config: ANetConfig, spec: InputSpec) -> dict[str, tuple[int, ...]]:
    """Named per-sample input shapes, in concatenation order."""
    k, f = spec.n_arm_joints, config.n_frames
    return {
        "arm_rot6d": (k, 6),
        "arm_residual6d": (f - 1, k, 6),
        "body_shape": (spec.shape_dim,),
        "proximity": (2, 2, spec.n_hand_samples),
        "rates": (2, f - 1),
        "object_velocity": (f, 3),
    }
