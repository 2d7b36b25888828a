"""Shared fixtures: the real Anny model, and a SMPL-X FORMAT FIXTURE file built from it."""

from __future__ import annotations

import grip  # noqa: F401  (first: sets OMP_WAIT_POLICY before torch loads OpenMP)

# isort: split
import pytest
import torch

from grip.body.anny_backend import AnnyBody
from tests.fixtures.smplx_format_fixture import build_smplx_format_fixture


@pytest.fixture(scope="session")
def anny() -> AnnyBody:
    return AnnyBody(dtype=torch.float64)


@pytest.fixture(scope="session")
def smplx_dir(tmp_path_factory, anny):
    folder = tmp_path_factory.mktemp("smplx_format_fixture")
    build_smplx_format_fixture(folder, anny)
    return folder


@pytest.fixture(scope="session")
def smplx_body(smplx_dir, tmp_path_factory):
    import os

    from grip.body.smplx_backend import SmplxBody

    os.environ["GRIP_CACHE_DIR"] = str(tmp_path_factory.mktemp("grip_cache"))
    try:
        return SmplxBody(smplx_dir, dtype=torch.float64)
    finally:
        del os.environ["GRIP_CACHE_DIR"]


@pytest.fixture(params=["anny", "smplx"])
def body(request):
    return request.getfixturevalue("anny" if request.param == "anny" else "smplx_body")


def random_rotations(body, batch: int, scale: float = 0.4, seed: int = 0) -> torch.Tensor:
    from grip.geometry.rotations import axis_angle_to_matrix

    gen = torch.Generator().manual_seed(seed)
    return axis_angle_to_matrix(scale * torch.randn(batch, body.n_joints, 3, generator=gen, dtype=torch.float64))
