"""Brute-force oracle for the rasterizer: NumPy float64 ray casting through every sample.

Independent of jaxrtg.raster and reference.raster: rays come from ``Camera.generate_rays``,
hits from Möller–Trumbore against every triangle, and "ambiguous" samples (where a correct
rasterizer may pick either of two answers because of rounding) are flagged from screen-space
distances to the projected edge lines.
"""

from __future__ import annotations

from types import SimpleNamespace

import jax
import numpy as np


def sample_grid(camera, offsets):
    """(H, W, S, 2) float64 continuous pixel coordinates of every sample."""
    h, w = camera.height, camera.width
    off = np.asarray(offsets, np.float64)
    x = np.arange(w)[None, :, None] + off[:, 0]
    y = np.arange(h)[:, None, None] + off[:, 1]
    return np.stack(np.broadcast_arrays(x, np.broadcast_to(y, (h, w, len(off)))), axis=-1)


def raycast(vertices, faces, camera, offsets, *, edge_tol: float = 1e-3, depth_rtol: float = 1e-6,
            cull_backfaces: bool = False):
    """Nearest hit per sample and an ambiguity mask.

    Returns a namespace with tri_id (H, W, S) (-1 miss), depth (view depth), bary (H, W, S, 3),
    cos (H, W, S) |cos| of the angle between the ray and the hit triangle's normal,
    ambiguous (H, W, S) bool: the sample is within ``edge_tol`` pixels of an edge line of a
    triangle it (nearly) lies in, two hits are within ``depth_rtol`` in depth, or the nearest
    hit is within ``depth_rtol`` of the near/far plane.
    """
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces)
    xy = sample_grid(camera, offsets)
    shape = xy.shape[:-1]
    with jax.enable_x64(True):
        o, d = camera.generate_rays(xy.reshape(-1, 2))
    o, d = np.asarray(o, np.float64), np.asarray(d, np.float64)
    eye = np.asarray(camera.eye, np.float64)
    right, up, fwd = (np.asarray(a, np.float64) for a in (camera.right, camera.up, camera.forward))
    near, far = float(camera.near), float(camera.far)
    r = len(d)
    tri = v[f]  # (F, 3, 3)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    e1, e2 = b - a, c - a
    # Möller–Trumbore, all rays x all triangles.
    pvec = np.cross(d[:, None, :], e2[None])  # (R, F, 3)
    det = np.einsum("rfk,fk->rf", pvec, e1)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        tvec = o[:, None, :] - a[None]
        u = np.einsum("rfk,rfk->rf", tvec, pvec) * inv
        qvec = np.cross(tvec, e1[None])
        w = np.einsum("rk,rfk->rf", d, qvec) * inv
        t = np.einsum("rfk,fk->rf", qvec, e2) * inv
    depth = t * (d @ fwd)[:, None]
    hit = (det != 0) & (u >= 0) & (w >= 0) & (u + w <= 1) & (t > 0) & (depth >= near) & (depth <= far)
    if cull_backfaces:
        normal = np.cross(e1, e2)
        front = np.einsum("fk,fk->f", normal, eye - a) > 0
        hit &= front[None]
    dh = np.where(hit, depth, np.inf)
    order = np.argsort(dh, axis=1, kind="stable")
    best = order[:, 0] if len(f) else np.zeros(r, int)
    best_d = dh[np.arange(r), best] if len(f) else np.full(r, np.inf)
    tri_id = np.where(np.isfinite(best_d), best, -1)
    second = dh[np.arange(r), order[:, 1]] if len(f) > 1 else np.full(r, np.inf)
    with np.errstate(invalid="ignore"):
        ambiguous = np.isfinite(best_d) & (np.abs(second - best_d) <= depth_rtol * np.abs(best_d))
    ambiguous |= np.isfinite(best_d) & ((np.abs(best_d - near) <= depth_rtol * near)
                                        | (np.abs(best_d - far) <= depth_rtol * far))
    # Screen distance (pixels) of each sample to each edge line: the edge plane through the eye
    # has s(p) = n . dir(p), affine in p; distance = s / |grad s|.
    h, wd = camera.height, camera.width
    sy = float(camera.tan_half_fov)
    sx = sy * wd / h
    raw = (((xy[..., 0] / wd) * 2 - 1)[..., None] * sx * right + ((1 - (xy[..., 1] / h) * 2))[..., None] * sy * up
           + fwd).reshape(-1, 3)
    dist = []
    for p, q, other in ((b, c, a), (c, a, b), (a, b, c)):
        n = np.cross(p - eye, q - eye)
        n = n * np.sign(np.einsum("fk,fk->f", n, other - eye))[:, None]
        grad = np.hypot((n @ right) * sx * 2 / wd, (n @ up) * sy * 2 / h)
        with np.errstate(divide="ignore", invalid="ignore"):
            dist.append((raw @ n.T) / grad[None])
    dist = np.stack(dist)  # (3, R, F)
    near_edge = np.all(dist >= -edge_tol, axis=0) & (np.min(np.abs(dist), axis=0) <= edge_tol)
    ambiguous |= np.any(near_edge & (det != 0), axis=1)
    normal = np.cross(e1, e2)
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
    cos = np.abs(np.einsum("rk,rk->r", d, normal[best])) if len(f) else np.ones(r)
    bary = np.zeros((r, 3))
    sel = tri_id >= 0
    uu, ww = u[np.arange(r), best], w[np.arange(r), best]
    bary[sel] = np.stack([1 - uu - ww, uu, ww], axis=1)[sel]
    return SimpleNamespace(tri_id=tri_id.reshape(shape), depth=np.where(sel, best_d, np.inf).reshape(shape),
                           bary=bary.reshape(shape + (3,)), ambiguous=ambiguous.reshape(shape),
                           cos=np.where(sel, cos, 1.0).reshape(shape))
