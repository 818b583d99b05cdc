"""Interleaved sampling (Keller & Heidrich 2001; Segovia et al. 2006) for the IR gather.

With k x k interleaving, pixel (x, y) belongs to class c = (y mod k) k + (x mod k) and VPL j to
class j mod k^2; each class gathers only its own VPLs, their flux weighted k^2, so the gather
does 1/k^2 of the work and every pixel's estimate stays unbiased (noisier). A geometry-aware
blur then averages each pixel with the neighbours of its (2 floor(k/2) + 1)^2 window whose
normal is within 25 degrees (dot > 0.9) and whose view depth is within 5 %, so every class
contributes and edges stay sharp.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.gi.gather import gather
from jaxrtg.gi.paraboloid import dot
from jaxrtg.gi.rsm import VPLs

__all__ = ["interleaved_gather", "geometry_blur"]


@functools.partial(jax.jit, static_argnames=("radius",))
def geometry_blur(values, normal, depth, radius: int):
    """Geometry-aware box blur of per-sample values (H, W, S, C) over a (2 radius + 1)^2 pixel
    window, with normals (H, W, S, 3) and view depth (H, W, S) (+inf background)."""
    h, w = values.shape[:2]
    acc = jnp.zeros_like(values)
    wsum = jnp.zeros(values.shape[:3], values.dtype)
    def pad(a, fill):
        widths = [(radius, radius), (radius, radius)] + [(0, 0)] * (a.ndim - 2)
        return jnp.pad(a, widths, constant_values=fill)

    pv, pn, pd = pad(values, 0.0), pad(normal, 0.0), pad(depth, jnp.inf)
    fin = jnp.isfinite(depth)
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            sl = lambda a: a[radius + dy:radius + dy + h, radius + dx:radius + dx + w]  # noqa
            ok = (dot(sl(pn), normal) > 0.9) & fin \
                & (jnp.abs(sl(pd) - depth) <= 0.05 * depth)
            wt = ok.astype(values.dtype)
            acc = acc + wt[..., None] * sl(pv)
            wsum = wsum + wt
    return jnp.where((wsum > 0)[..., None], acc / jnp.maximum(wsum, 1.0)[..., None], values)


def interleaved_gather(points, normals, albedo, vpls: VPLs, g, k: int, *, visibility, data,
                       clamp, resolution, devices=None):
    """The gather (:func:`~jaxrtg.gi.gather`) with k x k interleaving and the blur, for
    receivers that are the samples of G-buffer ``g`` (H, W, S) flattened. Returns (M, 3)."""
    h, w, spp = g.tri_id.shape
    yy, xx = np.mgrid[0:h, 0:w]
    cls = np.repeat(((yy % k) * k + (xx % k)).reshape(-1), spp)
    vcls = np.arange(len(vpls)) % (k * k)
    out = jnp.zeros((points.shape[0], 3), jnp.float32)
    for c in range(k * k):
        ri, vi = np.flatnonzero(cls == c), np.flatnonzero(vcls == c)
        if not len(ri) or not len(vi):
            continue
        sub = VPLs(vpls.position[vi], vpls.normal[vi], vpls.flux[vi] * float(k * k))
        d = data
        if visibility == "ism":
            d = data[vi]
        elif visibility == "exact":
            d = data[vi][:, ri]
        part = gather(points[ri], normals[ri], albedo[ri], sub, visibility=visibility, data=d,
                      clamp=clamp, resolution=resolution, devices=devices)
        out = out.at[ri].set(part)
    blurred = geometry_blur(out.reshape(h, w, spp, 3), normals.reshape(h, w, spp, 3), g.depth,
                            radius=k // 2)
    return blurred.reshape(-1, 3)
