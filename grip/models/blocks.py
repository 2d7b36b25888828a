"""Residual MLP blocks, the building unit of CNet, RNet and ANet."""

from __future__ import annotations

import math

import torch
from torch import nn

NEGATIVE_SLOPE = 0.2


class ResidualBlock(nn.Module):
    """linear -> batch norm -> LeakyReLU(0.2) -> linear -> batch norm, plus a skip, then LeakyReLU.

    The skip is the identity when ``n_in == n_out`` and a linear projection otherwise.
    (B, n_in) -> (B, n_out).
    """

    def __init__(self, n_in: int, n_out: int, hidden: int | None = None) -> None:
        super().__init__()
        hidden = n_out if hidden is None else hidden
        self.body = nn.Sequential(
            nn.Linear(n_in, hidden),
            nn.BatchNorm1d(hidden),
            nn.LeakyReLU(NEGATIVE_SLOPE),
            nn.Linear(hidden, n_out),
            nn.BatchNorm1d(n_out),
        )
        self.skip = nn.Identity() if n_in == n_out else nn.Linear(n_in, n_out)
        self.act = nn.LeakyReLU(NEGATIVE_SLOPE)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.skip(x) + self.body(x))


def residual_stack(n_in: int, widths: list[int] | tuple[int, ...], dropout: float = 0.0) -> nn.Sequential:
    """Residual blocks of the given output ``widths`` in turn, each followed by dropout when ``dropout`` > 0."""
    layers: list[nn.Module] = []
    for width in widths:
        layers.append(ResidualBlock(n_in, width))
        if dropout > 0:
            layers.append(nn.Dropout(dropout))
        n_in = width
    return nn.Sequential(*layers)


def flatten_inputs(inputs: dict[str, torch.Tensor], shapes: dict[str, tuple[int, ...]], where: str) -> torch.Tensor:
    """Concatenate named inputs (B, *shape) in the order of ``shapes`` into (B, n); a wrong one raises, named."""
    missing = [name for name in shapes if name not in inputs]
    if missing:
        raise KeyError(f"{where}: missing inputs {missing} (expects {list(shapes)})")
    batch = inputs[next(iter(shapes))].shape[0]
    parts = []
    for name, shape in shapes.items():
        x = inputs[name]
        if tuple(x.shape) != (batch, *shape):
            raise ValueError(f"{where}: input {name!r} has shape {tuple(x.shape)}, expected {(batch, *shape)}")
        parts.append(x.reshape(batch, -1))
    return torch.cat(parts, dim=1)


def n_features(shapes: dict[str, tuple[int, ...]]) -> int:
    """Total flattened size of named per-sample shapes."""
    return sum(math.prod(shape) for shape in shapes.values())
