"""RNet, the refinement network: CNet's hands refined with the proximity recomputed on them.

Inputs (named, per sample, one frame; hands ordered (left, right)):

* ``body_rot6d`` (Nb, 6): rotations of ``spec.body_joints``;
* ``hands_rot6d`` (2, 15, 6): the hands to refine (CNet's output, 6D);
* ``body_shape`` (S,);
* ``proximity`` (2, 99): exp(-50 d) of the 99 samples of THOSE hands (the caller recomputes it).

Output: refined hands (B, 2, 15, 6) = ``hands_rot6d`` + a predicted residual in 6D, decoded with
Gram-Schmidt by the caller. The residual head starts at zero, so an untrained RNet returns its
input hands, which is also its training target far from the object.
"""

from __future__ import annotations

import torch
from torch import nn

from grip.models.blocks import flatten_inputs, n_features, residual_stack
from grip.models.config import InputSpec, RNetConfig

N_HANDS = 2


class RNet(nn.Module):
    """See the module docstring. ``RNet(config, spec)``; ``forward(inputs) -> (B, 2, 15, 6)``."""

    kind = "rnet"

    def __init__(self, config: RNetConfig, spec: InputSpec) -> None:
        super().__init__()
        self.config, self.spec = config, spec
        self.shapes = input_shapes(spec)
        n_in = n_features(self.shapes)
        self.input_norm = nn.BatchNorm1d(n_in)
        self.trunk = residual_stack(n_in, [config.width] * config.blocks)
        self.head = nn.Linear(config.width, N_HANDS * spec.n_finger_joints * 6)
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)

    def forward(self, inputs: dict[str, torch.Tensor]) -> torch.Tensor:
        x = self.input_norm(flatten_inputs(inputs, self.shapes, "RNet"))
        hands = inputs["hands_rot6d"]
        return hands + self.head(self.trunk(x)).reshape(hands.shape)


def input_shapes(spec: InputSpec) -> dict[str, tuple[int, ...]]:
    """Named per-sample input shapes, in concatenation order."""
    return {
        "body_rot6d": (spec.n_body_joints, 6),
        "hands_rot6d": (N_HANDS, spec.n_finger_joints, 6),
        "body_shape": (spec.shape_dim,),
        "proximity": (N_HANDS, spec.n_hand_samples),
    }
