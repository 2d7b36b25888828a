"""Exact point-triangle geometry, vectorised in torch."""

from __future__ import annotations

import torch


def _dot(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return (a * b).sum(-1)


def closest_point_on_triangle(
    p: torch.Tensor, a: torch.Tensor, b: torch.Tensor, c: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Closest points on triangles (a, b, c) to points p (all (..., 3), broadcast).

    Ericson's region tests (Real-Time Collision Detection, 5.1.5), branch-free.
    Returns the closest points (..., 3) and a bool mask (...) that is True where the
    closest point lies strictly inside the triangle (not on an edge or vertex).
    """
    eps = torch.finfo(p.dtype).tiny
    ab, ac = b - a, c - a
    ap, bp, cp = p - a, p - b, p - c
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    denom = va + vb + vc
    denom = torch.where(denom.abs() > eps, denom, torch.full_like(denom, eps))
    v, w = vb / denom, vc / denom
    out = a + ab * v[..., None] + ac * w[..., None]
    interior = torch.ones_like(va, dtype=torch.bool)

    def override(mask: torch.Tensor, point: torch.Tensor) -> None:
        nonlocal out, interior
        out = torch.where(mask[..., None], point, out)
        interior = interior & ~mask

    def ratio(num: torch.Tensor, den: torch.Tensor) -> torch.Tensor:
        return (num / torch.where(den.abs() > eps, den, torch.full_like(den, eps)))[..., None]

    # lowest priority first: edge BC, edge AC, vertex C, edge AB, vertex B, vertex A
    e43, e56 = d4 - d3, d5 - d6
    override((va <= 0) & (e43 >= 0) & (e56 >= 0), b + ratio(e43, e43 + e56) * (c - b))
    override((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + ratio(d2, d2 - d6) * ac)
    override((d6 >= 0) & (d5 <= d6), c.expand_as(out))
    override((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + ratio(d1, d1 - d3) * ab)
    override((d3 >= 0) & (d4 <= d3), b.expand_as(out))
    override((d1 <= 0) & (d2 <= 0), a.expand_as(out))
    return out, interior


def solid_angles(p: torch.Tensor, tri: torch.Tensor) -> torch.Tensor:
    """Signed solid angles (N, F) of triangles (F, 3, 3) seen from points (N, 3) (Van Oosterom-Strackee)."""
    r = tri[None] - p[:, None, None, :]  # (N, F, 3, 3)
    ra, rb, rc = r[..., 0, :], r[..., 1, :], r[..., 2, :]
    la, lb, lc = ra.norm(dim=-1), rb.norm(dim=-1), rc.norm(dim=-1)
    numerator = _dot(ra, torch.linalg.cross(rb, rc))
    denominator = la * lb * lc + _dot(ra, rb) * lc + _dot(rb, rc) * la + _dot(rc, ra) * lb
    return 2.0 * torch.atan2(numerator, denominator)
