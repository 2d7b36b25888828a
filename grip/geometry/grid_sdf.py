"""A differentiable signed distance for optimisation: trilinear reads of the object's grids.

``GridSDF`` reads the fine grid (2.5 mm near the surface) of a ``MeshDistance`` where a
point lies inside it and the coarse grid (1 cm, 45 cm margin) elsewhere, with
``torch.nn.functional.grid_sample`` so gradients flow to the points. It is only as
exact as the grid spacing: final grasps are checked with the exact structure
(``MeshDistance.signed_distance``) and the exact boolean volume.
"""

from __future__ import annotations

import numpy as np
import torch
from torch.nn import functional

from grip.geometry.distance import MeshDistance


class GridSDF:
    """Trilinear signed distance (negative inside) from the grids of ``distance``."""

    def __init__(self, distance: MeshDistance) -> None:
        self.grids = [self._grid(distance.fine), self._grid(distance.coarse)]

    @staticmethod
    def _grid(grid: dict) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        sd = torch.as_tensor(np.asarray(grid["sd"], dtype=np.float32))  # (nx, ny, nz)
        origin = torch.as_tensor(np.asarray(grid["origin"], dtype=np.float32))
        extent = (torch.as_tensor(np.asarray(grid["counts"]), dtype=torch.float32) - 1) * float(grid["spacing"])
        return sd[None, None], origin, extent

    @staticmethod
    def _unit(grid: tuple[torch.Tensor, torch.Tensor, torch.Tensor], points: torch.Tensor) -> torch.Tensor:
        """(N, 3) points -> (N, 3) grid coordinates, in [-1, 1] inside the grid."""
        _, origin, extent = grid
        return (points - origin) / extent * 2 - 1

    @staticmethod
    def _sample(grid: tuple[torch.Tensor, torch.Tensor, torch.Tensor], unit: torch.Tensor) -> torch.Tensor:
        """(N, 3) grid coordinates -> (N,) trilinear values (the border's beyond it)."""
        coords = unit.flip(-1).reshape(1, -1, 1, 1, 3)  # grid_sample wants (z, y, x) for a (x, y, z) volume
        values = functional.grid_sample(grid[0], coords, mode="bilinear", padding_mode="border", align_corners=True)
        return values.reshape(-1)

    def __call__(self, points: torch.Tensor) -> torch.Tensor:
        """(..., 3) points in the object frame -> (...) signed distances (float32).

        Each point is read from one grid only: the fine one where it lies inside it, else the coarse one.
        """
        flat = points.reshape(-1, 3).to(torch.float32)
        unit = self._unit(self.grids[0], flat)
        inside = (unit.detach().abs() <= 1).all(-1)
        if bool(inside.all()):
            return self._sample(self.grids[0], unit).reshape(points.shape[:-1])
        fine, coarse = torch.nonzero(inside)[:, 0], torch.nonzero(~inside)[:, 0]
        coarse_unit = self._unit(self.grids[1], flat[coarse])
        values = torch.cat([self._sample(self.grids[0], unit[fine]), self._sample(self.grids[1], coarse_unit)])
        order = torch.empty(len(flat), dtype=torch.long)
        order[torch.cat([fine, coarse])] = torch.arange(len(flat))
        return values[order].reshape(points.shape[:-1])
