"""Point-based GI by micro-rendering (``gi.render(scene, method="pbgi")``): one frame.

Stages (each timed in ``stats["ms"]``):

1. ``surfels``, ``tree``: stratified surfels with albedo, their ManyLoDs tree (part 1);
2. ``gbuffer``: the camera's G-buffer (``raster.gbuffer``) and albedo;
3. ``shadow_maps``, ``direct``: cube shadow maps, direct light at the G-buffer samples;
4. ``radiance``: direct light at the surfels (:func:`~jaxrtg.gi.radiance.surfel_radiance`) and
   directional node radiance (:func:`~jaxrtg.gi.radiance.directional_node_radiance`);
5. ``micro``: receivers' cuts (one ``lod.cut``) and micro-buffers
   (:func:`~jaxrtg.gi.micro.micro_irradiance`); with ``receivers="stride:k"``, ``upsample``:
   the bilateral interpolation to every sample, and a second ``micro`` pass for the samples
   no cache point could serve;
6. indirect = albedo / pi · E at every sample; ``image = direct + indirect``.

Receivers: ``"pixels"`` gathers at every G-buffer sample; ``"stride:k"`` at one cache point
per k x k pixel tile (sample 0 of the tile's centre pixel), then each sample interpolates
irradiance from the 2 x 2 cache points around it: bilinear weights times acceptance (normals
within 25 degrees, ``n_c · n > 0.9``, and the sample within ``0.02 · depth`` of the cache
point's tangent plane). A sample with no accepted cache point becomes a receiver of its own.
"""

from __future__ import annotations

import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.gi.cubemap import cube_visibility, light_arrays, shadow_maps
from jaxrtg.gi.direct import direct_radiance
from jaxrtg.gi.frame import GIResult, sample_receivers, timed
from jaxrtg.gi.materials import albedo_table
from jaxrtg.gi.micro import CHUNK, micro_irradiance
from jaxrtg.gi.radiance import directional_node_radiance, surfel_radiance
from jaxrtg.gi.ism import TAU
from jaxrtg.gi.surfels import surfel_tree
from jaxrtg.gi.surfels import surfels as make_surfels
from jaxrtg.gi.validate import check_camera, check_count, check_power_of_two, check_scene
from jaxrtg.raster import gbuffer

__all__ = ["pbgi_frame", "parse_receivers", "upsample_weights"]


def parse_receivers(spec) -> int:
    """The cache stride of a ``receivers`` option: ``"pixels"`` -> 1, ``"stride:k"`` -> k."""
    if spec == "pixels":
        return 1
    if isinstance(spec, str) and spec.startswith("stride:"):
        tail = spec[len("stride:"):]
        if tail.isdigit() and int(tail) >= 1:
            return int(tail)
    raise InputError(f"receivers must be 'pixels' or 'stride:k' (k >= 1), got {spec!r}")


def upsample_weights(position, normal, depth, valid, k: int):
    """Bilateral weights of the stride-k cache for every sample.

    Args:
        position, normal: (H, W, S, 3) G-buffer samples; depth (H, W, S) view depth;
            valid (H, W, S) bool (a surface was hit).
        k: the stride.

    Returns:
        ``(cache, idx, w)``: cache (C,) flat sample indices of the cache points (valid ones
        only), idx (H W S, 4) indices into ``cache`` (0 where unused) and w (H W S, 4)
        normalized weights (all zero for a sample no cache point serves).
    """
    h, w, s = depth.shape
    hc, wc = -(-h // k), -(-w // k)
    cy = np.minimum(np.arange(hc) * k + k // 2, h - 1)
    cx = np.minimum(np.arange(wc) * k + k // 2, w - 1)
    flat = (cy[:, None] * w + cx[None, :]) * s              # sample 0 of each tile centre
    pos, nrm = position.reshape(-1, 3), normal.reshape(-1, 3)
    cvalid = valid.reshape(-1)[flat]
    slot = np.full(hc * wc, -1, np.int64)
    slot[cvalid.reshape(-1)] = np.arange(int(cvalid.sum()))
    cache = flat.reshape(-1)[cvalid.reshape(-1)]
    u = (np.arange(w) - k // 2) / k
    v = (np.arange(h) - k // 2) / k
    x0 = np.clip(np.floor(u).astype(int), 0, wc - 1)
    y0 = np.clip(np.floor(v).astype(int), 0, hc - 1)
    fx = np.clip(u - x0, 0, 1)
    fy = np.clip(v - y0, 0, 1)
    idx, wts = [], []
    for dy in (0, 1):
        for dx in (0, 1):
            yi = np.minimum(y0 + dy, hc - 1)
            xi = np.minimum(x0 + dx, wc - 1)
            bil = (fy if dy else 1 - fy)[:, None] * (fx if dx else 1 - fx)[None, :]
            sl = slot[(yi[:, None] * wc + xi[None, :])]                 # (H, W)
            sl = np.repeat(sl[..., None], s, axis=2).reshape(-1)
            c = np.maximum(sl, 0)
            cp, cn = pos[cache[c]], nrm[cache[c]]
            ok = (sl >= 0) & valid.reshape(-1) \
                & (np.sum(cn * nrm, axis=1) > 0.9) \
                & (np.abs(np.sum(cn * (pos - cp), axis=1)) <= 0.02 * depth.reshape(-1))
            wt = np.repeat(bil[..., None], s, axis=2).reshape(-1) * ok
            idx.append(c)
            wts.append(wt)
    idx, wts = np.stack(idx, 1), np.stack(wts, 1)
    tot = wts.sum(1, keepdims=True)
    wts = np.where(tot > 1e-6, wts / np.maximum(tot, 1e-30), 0.0)
    return cache, idx, wts


def pbgi_frame(scene, camera=None, *, surfels: int = 1 << 16, micro_resolution: int = 16,
               receivers: str = "pixels", tau: float = TAU, bounces: int = 1, spp: int = 1,
               shadow_resolution: int = 512, seed: int = 0, chunk: int = CHUNK):
    """One PBGI frame (see the module docstring); ``gi.render(method="pbgi")`` calls it.

    Args:
        scene, camera: the scene and camera (default ``scene.camera``).
        surfels: surfels of the tree.
        micro_resolution: R of the R x R micro-buffers (a power of two).
        receivers: ``"pixels"`` or ``"stride:k"``.
        tau: the cut threshold (map pixels).
        bounces: indirect bounces (1).
        spp: G-buffer samples per pixel (box filter).
        shadow_resolution: cube shadow map texels per face.
        seed: the surfels' seed.
        chunk: receivers per micro-buffer splat call.

    Returns:
        :class:`~jaxrtg.gi.GIResult`; stats: ``ms``, ``receivers`` (micro-buffers rendered),
        ``fallback`` (samples the cache could not serve), ``surfels``, ``pairs``,
        ``footprints``, ``empty_before``, ``empty_after``, ``overflow``.
    """
    check_scene(scene)
    camera = check_camera(scene, camera)
    check_count(surfels, "surfels")
    check_power_of_two(micro_resolution, "micro_resolution")
    stride = parse_receivers(receivers)
    if not (isinstance(tau, (int, float)) and math.isfinite(tau) and tau > 0):
        raise InputError(f"tau must be a finite number > 0, got {tau!r}")
    if isinstance(bounces, bool) or bounces != 1:
        raise InputError(f"bounces must be 1 (PBGI gathers one bounce), got {bounces!r}")
    ms: dict = {}
    t0 = time.perf_counter()
    s = make_surfels(scene, surfels, seed=seed)
    ms["surfels"] = (time.perf_counter() - t0) * 1e3
    tree = timed(ms, "tree", surfel_tree, s)
    g = timed(ms, "gbuffer", gbuffer, scene, camera, spp=spp)
    x, nx, rho = timed(ms, "gbuffer", sample_receivers, g, albedo_table(scene))
    maps = timed(ms, "shadow_maps", shadow_maps, scene, resolution=shadow_resolution)
    lp, lpow = (jnp.asarray(a, jnp.float32) for a in light_arrays(scene))
    direct = timed(ms, "direct", lambda: direct_radiance(lp, lpow, x, nx, rho,
                                                          cube_visibility(maps, x, nx)))
    b = timed(ms, "radiance", surfel_radiance, scene, s, maps=maps)
    node_l = timed(ms, "radiance", directional_node_radiance, tree, b, s.area, s.normal)
    h, w, spp_ = g.tri_id.shape
    valid = np.asarray(g.tri_id).reshape(-1) >= 0
    xh, nh = np.asarray(x), np.asarray(nx)
    e = np.zeros((len(valid), 3), np.float32)
    stats = dict(pairs=0, footprints=0, overflow=False, fallback=0)
    empties = []

    def micro(idx):
        t1 = time.perf_counter()
        ei, st = micro_irradiance(tree, node_l, xh[idx], nh[idx], resolution=micro_resolution,
                                  tau=tau, chunk=chunk)
        ei = np.asarray(jax.block_until_ready(ei))
        ms["micro"] = ms.get("micro", 0.0) + (time.perf_counter() - t1) * 1e3
        stats["pairs"] += st["pairs"]
        stats["footprints"] += st["footprints"]
        stats["overflow"] |= st["overflow"]
        empties.append((len(idx), st["empty_before"], st["empty_after"]))
        return ei

    if stride == 1:
        idx = np.flatnonzero(valid)
        if len(idx):
            e[idx] = micro(idx)
        count = len(idx)
    else:
        t1 = time.perf_counter()
        depth = np.asarray(g.depth)
        cache, nb, wt = upsample_weights(xh.reshape(h, w, spp_, 3), nh.reshape(h, w, spp_, 3),
                                         depth, valid.reshape(h, w, spp_), stride)
        ms["upsample"] = (time.perf_counter() - t1) * 1e3
        ec = micro(cache) if len(cache) else np.zeros((0, 3), np.float32)
        t1 = time.perf_counter()
        if len(cache):
            e = np.einsum("nk,nkc->nc", wt, ec[nb]).astype(np.float32)
        lost = np.flatnonzero(valid & (wt.sum(1) == 0))
        ms["upsample"] += (time.perf_counter() - t1) * 1e3
        if len(lost):
            e[lost] = micro(lost)
        stats["fallback"] = int(len(lost))
        count = len(cache) + len(lost)
    indirect = rho / math.pi * jnp.asarray(e)
    to_img = lambda a: np.asarray(a, np.float32).reshape(h, w, spp_, 3).mean(axis=2)  # noqa
    d, i = to_img(direct), to_img(indirect)
    n = sum(c for c, _, _ in empties) or 1
    stats.update(ms={k: round(v, 3) for k, v in ms.items()}, receivers=int(count),
                 surfels=len(s), method="pbgi",
                 empty_before=sum(c * a for c, a, _ in empties) / n,
                 empty_after=sum(c * a for c, _, a in empties) / n)
    return GIResult(d, i, d + i, stats)
