"""Warp kernels for the distance queries (compiled once, cached under WARP_CACHE_PATH).

Imported lazily by ``grip.geometry.distance``: importing this module initialises warp.
"""
# ruff: noqa: UP018, SIM108  (warp needs float(...) for mutable locals and plain if-blocks)

import warp as wp

wp.config.log_level = wp.LOG_WARNING
wp.init()


@wp.func
def closest_on_tri(p: wp.vec3, a: wp.vec3, b: wp.vec3, c: wp.vec3) -> wp.vec4:
    """Closest point on triangle abc to p (Ericson 5.1.5); w = 1 when strictly inside the face."""
    ab = b - a
    ac = c - a
    ap = p - a
    d1 = wp.dot(ab, ap)
    d2 = wp.dot(ac, ap)
    if d1 <= 0.0 and d2 <= 0.0:
        return wp.vec4(a[0], a[1], a[2], 0.0)
    bp = p - b
    d3 = wp.dot(ab, bp)
    d4 = wp.dot(ac, bp)
    if d3 >= 0.0 and d4 <= d3:
        return wp.vec4(b[0], b[1], b[2], 0.0)
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        q = a + v * ab
        return wp.vec4(q[0], q[1], q[2], 0.0)
    cp = p - c
    d5 = wp.dot(ab, cp)
    d6 = wp.dot(ac, cp)
    if d6 >= 0.0 and d5 <= d6:
        return wp.vec4(c[0], c[1], c[2], 0.0)
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        q = a + w * ac
        return wp.vec4(q[0], q[1], q[2], 0.0)
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        q = b + w * (c - b)
        return wp.vec4(q[0], q[1], q[2], 0.0)
    denom = 1.0 / (va + vb + vc)
    v = vb * denom
    w = vc * denom
    q = a + ab * v + ac * w
    return wp.vec4(q[0], q[1], q[2], 1.0)


@wp.func
def tri_sample(sd: wp.array3d(dtype=float), i: int, j: int, k: int, fx: float, fy: float, fz: float) -> float:
    """Trilinear interpolation in cell (i, j, k) at fractions (fx, fy, fz)."""
    c000 = sd[i, j, k]
    c001 = sd[i, j, k + 1]
    c010 = sd[i, j + 1, k]
    c011 = sd[i, j + 1, k + 1]
    c100 = sd[i + 1, j, k]
    c101 = sd[i + 1, j, k + 1]
    c110 = sd[i + 1, j + 1, k]
    c111 = sd[i + 1, j + 1, k + 1]
    c00 = c000 * (1.0 - fz) + c001 * fz
    c01 = c010 * (1.0 - fz) + c011 * fz
    c10 = c100 * (1.0 - fz) + c101 * fz
    c11 = c110 * (1.0 - fz) + c111 * fz
    c0 = c00 * (1.0 - fy) + c01 * fy
    c1 = c10 * (1.0 - fy) + c11 * fy
    return c0 * (1.0 - fx) + c1 * fx


@wp.kernel
def grid_query(
    pts: wp.array(dtype=wp.vec3),
    out: wp.array(dtype=float),
    fsd: wp.array3d(dtype=float),
    fface: wp.array3d(dtype=wp.int32),
    forigin: wp.vec3,
    fspacing: float,
    csd: wp.array3d(dtype=float),
    corigin: wp.vec3,
    cspacing: float,
    tv: wp.array(dtype=wp.vec3),
    tn: wp.array(dtype=wp.vec3),
    adj: wp.array2d(dtype=wp.int32),
):
    """Signed distance per point.

    Inside the fine grid: the exact distance to the nearest of the candidate faces, i.e. the 8
    corner nodes' closest faces and their edge neighbours (neighbours catch ties between
    coplanar faces); signed by the face normal when the closest point is inside a face, else by
    the interpolated grid. Outside: trilinear on the coarse grid plus the distance to it.
    """
    t = wp.tid()
    p = pts[t]
    u = (p - forigin) / fspacing
    nx = fsd.shape[0]
    ny = fsd.shape[1]
    nz = fsd.shape[2]
    if (
        u[0] >= 0.0
        and u[1] >= 0.0
        and u[2] >= 0.0
        and u[0] <= float(nx - 1)
        and u[1] <= float(ny - 1)
        and u[2] <= float(nz - 1)
    ):
        i = wp.min(int(wp.floor(u[0])), nx - 2)
        j = wp.min(int(wp.floor(u[1])), ny - 2)
        k = wp.min(int(wp.floor(u[2])), nz - 2)
        approx = tri_sample(fsd, i, j, k, u[0] - float(i), u[1] - float(j), u[2] - float(k))
        best = float(1.0e9)
        sgn = float(0.0)
        for c in range(8):
            f = fface[i + c // 4, j + (c // 2) % 2, k + c % 2]
            seen = 0
            for e in range(c):
                if fface[i + e // 4, j + (e // 2) % 2, k + e % 2] == f:
                    seen = 1
            if seen == 0:
                for n in range(4):
                    g = f
                    if n > 0:
                        g = adj[f, n - 1]
                    if g >= 0:
                        r = closest_on_tri(p, tv[3 * g], tv[3 * g + 1], tv[3 * g + 2])
                        q = wp.vec3(r[0], r[1], r[2])
                        d = wp.length(p - q)
                        if d < best:
                            best = d
                            if r[3] > 0.5:
                                sgn = wp.sign(wp.dot(p - q, tn[g]))
                            else:
                                sgn = 0.0
        if sgn == 0.0:
            sgn = wp.sign(approx)
            if sgn == 0.0:
                sgn = 1.0
        out[t] = sgn * best
    else:
        mx = csd.shape[0]
        my = csd.shape[1]
        mz = csd.shape[2]
        top = corigin + cspacing * wp.vec3(float(mx - 1), float(my - 1), float(mz - 1))
        q = wp.vec3(
            wp.clamp(p[0], corigin[0], top[0]), wp.clamp(p[1], corigin[1], top[1]), wp.clamp(p[2], corigin[2], top[2])
        )
        v = (q - corigin) / cspacing
        i = wp.min(int(wp.floor(v[0])), mx - 2)
        j = wp.min(int(wp.floor(v[1])), my - 2)
        k = wp.min(int(wp.floor(v[2])), mz - 2)
        out[t] = tri_sample(csd, i, j, k, v[0] - float(i), v[1] - float(j), v[2] - float(k)) + wp.length(p - q)


@wp.kernel
def bvh_query(
    mesh: wp.uint64,
    pts: wp.array(dtype=wp.vec3),
    dist: wp.array(dtype=float),
    face: wp.array(dtype=wp.int32),
    winding: int,
    lo: wp.vec3,
    hi: wp.vec3,
):
    """Exact signed distance and closest face with the mesh BVH (sign by normals, or by winding number).

    A point outside the box [lo, hi] around the mesh is outside it: only its closest point is queried.
    """
    i = wp.tid()
    p = pts[i]
    if p[0] < lo[0] or p[1] < lo[1] or p[2] < lo[2] or p[0] > hi[0] or p[1] > hi[1] or p[2] > hi[2]:
        r = wp.mesh_query_point_no_sign(mesh, p, 1.0e6)
        q = wp.mesh_eval_position(mesh, r.face, r.u, r.v)
        dist[i] = wp.length(p - q)
        face[i] = r.face
    else:
        if winding == 1:
            r = wp.mesh_query_point_sign_winding_number(mesh, p, 1.0e6)
        else:
            r = wp.mesh_query_point_sign_normal(mesh, p, 1.0e6)
        q = wp.mesh_eval_position(mesh, r.face, r.u, r.v)
        dist[i] = wp.length(p - q) * r.sign
        face[i] = r.face
