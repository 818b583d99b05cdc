"""Paraboloid (hemispherical) map geometry of a VPL, shared by ISM splatting and lookup.

A VPL at p with unit normal n sees the hemisphere about n. A direction w (unit, in the VPL's
frame (t, b, n) as (l_x, l_y, l_z), l_z >= 0) maps to the unit disc at
``m = (l_x, l_y) / (1 + l_z)`` and to continuous pixel coordinates of an R x R map at
``((m_x + 1) / 2 · R, (1 - m_y) / 2 · R)`` (x right, y down, as every map in jaxrtg). A pixel
spans
``4 / (R (1 + |m|^2))`` radians: 4/R at the centre, 2/R at the rim (``lod.Views``'s pixel angle).
Maps store the Euclidean distance |x - p|.
"""

from __future__ import annotations

import jax.numpy as jnp

__all__ = ["frame", "project", "pixel_angle", "unproject", "dot"]


def dot(a, b):
    """Dot product over the last axis of size 3, component by component: ``jnp.sum`` over a
    minor axis of 3 makes XLA:CPU loops several times slower (docs/lod.md)."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def frame(n):
    """Unit tangents (t, b) (..., 3) completing unit normals n (..., 3) to a right-handed
    orthonormal frame (Duff et al. 2017, branchless)."""
    sign = jnp.where(n[..., 2] >= 0, 1.0, -1.0).astype(n.dtype)
    a = -1.0 / (sign + n[..., 2])
    b = n[..., 0] * n[..., 1] * a
    t = jnp.stack([1.0 + sign * n[..., 0] ** 2 * a, sign * b, -sign * n[..., 0]], axis=-1)
    bt = jnp.stack([b, sign + n[..., 1] ** 2 * a, -n[..., 1]], axis=-1)
    return t, bt


def project(x, p, n, t, b, resolution: int):
    """Points x (..., 3) in the maps of VPLs (p, n, t, b) (..., 3) (broadcasting): continuous
    pixel coordinates (..., 2), distance (...,), l_z = cos of the angle to the normal (...,),
    and |m|^2 (...,). Points behind the VPL (l_z < 0) map inside the disc (not meaningful:
    callers mask them)."""
    w = x - p
    d = jnp.sqrt(dot(w, w))
    inv = 1.0 / jnp.maximum(d, 1e-30)
    lx = dot(w, t) * inv
    ly = dot(w, b) * inv
    lz = dot(w, n) * inv
    s = 1.0 / (1.0 + jnp.maximum(lz, 0.0))
    mx, my = lx * s, ly * s
    px = (mx + 1.0) * (0.5 * resolution)
    py = (1.0 - my) * (0.5 * resolution)
    return jnp.stack([px, py], axis=-1), d, lz, mx * mx + my * my


def pixel_angle(m2, resolution: int):
    """Angular size (radians) of a map pixel at |m|^2 = ``m2``."""
    return 4.0 / (resolution * (1.0 + m2))


def unproject(xy, n, t, b, resolution: int):
    """Unit world directions (..., 3) through continuous pixel coordinates ``xy`` (..., 2) of
    VPL maps (frames (n, t, b) (..., 3)), and whether each lies on the hemisphere's disc."""
    mx = 2.0 * xy[..., 0] / resolution - 1.0
    my = 1.0 - 2.0 * xy[..., 1] / resolution
    m2 = mx * mx + my * my
    lz = (1.0 - m2) / (1.0 + m2)
    s = 1.0 + lz
    w = (mx * s)[..., None] * t + (my * s)[..., None] * b + lz[..., None] * n
    return w, m2 <= 1.0
