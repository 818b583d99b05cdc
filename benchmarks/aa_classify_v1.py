"""The classifier as it was before issue 16 (commit 9007eb9), kept as the same-run baseline of
``benchmarks/aa.py``: one jitted kernel over every sample of every pixel (four cluster-growing
rounds gathering (H, W, S, 3) normals, then scatters over all H * W * S samples for each
cluster's size, representative, position and normal sums), the light flags over an (H, W, L, 3)
array and the texture flags' two lookups on every pixel. Not used by jaxrtg; its output equals
``jaxrtg.aa.classify`` field by field (checked by the benchmark on every configuration).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.aa.clustering import material_flags, resolve_thresholds
from jaxrtg.aa.tables import texture_flags_of

MAX_SAMPLES, OFFSET_GRID, GROWN_CLUSTERS = 256, 4096, 4


@jax.jit
def _kernel(tri, mat, depth, position, normal, offsets, shin, spec, textured, texflag, lightflag, depth_tol, cos_tol,
            specular_tol):
    h, w, s = tri.shape
    m = jnp.clip(mat, 0, shin.shape[0] - 1)
    n = normal / jnp.linalg.norm(normal, axis=-1, keepdims=True).clip(1e-30)
    bg = tri < 0
    n_spec = jnp.where(spec[m], shin[m], 0.0)
    loner = (texflag[..., None] & textured[m] | lightflag[..., None]) & ~bg
    idx = jnp.arange(s, dtype=jnp.int32)

    def compatible(k):
        pick = lambda a: jnp.take_along_axis(a, k.reshape(h, w, 1, *([1] * (a.ndim - 3))), axis=2)  # noqa: E731
        tk, mk, zk, nk, bk = pick(tri), pick(mat), pick(depth), pick(n), pick(bg)
        same = (tri == tk) & ((mat == mk) | bg)
        dz = jnp.abs(depth - zk) < depth_tol * jnp.maximum(jnp.minimum(depth, zk), 1e-30)
        cos = jnp.clip(jnp.sum(n * nk, axis=-1), -1.0, 1.0)
        lobe = (n_spec * (1.0 - cos) < specular_tol) | (n_spec == 0.0)
        ok = dz & (cos > cos_tol) & lobe & ~loner & ~pick(loner)
        return same & (bk | ok) & (bg == bk)

    def body(_, state):
        lead_of, free = state
        active = jnp.any(free, axis=-1)
        k = jnp.argmax(free, axis=-1).astype(jnp.int32)
        join = free & (compatible(k) | (idx == k[..., None])) & active[..., None]
        return jnp.where(join, k[..., None], lead_of), free & ~join

    first_bg = jnp.argmax(bg, axis=-1).astype(jnp.int32)[..., None]
    lead_of = jnp.where(loner, idx, jnp.where(bg, first_bg, -1))
    lead_of, free = jax.lax.fori_loop(0, min(GROWN_CLUSTERS, s), body, (lead_of, lead_of < 0))
    lead_of = jnp.where(free, idx, lead_of)
    leader = lead_of == idx
    rank = jnp.cumsum(leader, axis=-1, dtype=jnp.int32) - 1
    cluster = jnp.take_along_axis(rank, lead_of, axis=-1)
    num = jnp.sum(leader, axis=-1, dtype=jnp.int32)
    slot = ((jnp.arange(h * w, dtype=jnp.int32) * s).reshape(h, w, 1) + cluster).ravel()
    count = jnp.zeros(h * w * s, jnp.int32).at[slot].add(1).reshape(h, w, s)
    qs = jnp.broadcast_to(jnp.round(offsets * OFFSET_GRID).astype(jnp.int32), (h, w, s, 2))
    qsum = jnp.zeros((h * w * s, 2), jnp.int32).at[slot].add(qs.reshape(-1, 2)).reshape(h, w, s, 2)
    mine = jnp.take_along_axis(qsum, cluster[..., None], axis=2)
    k = jnp.take_along_axis(count, cluster, axis=2)[..., None]
    key = jnp.sum(jnp.abs(k * qs - mine), axis=-1) * MAX_SAMPLES + idx
    best = jnp.full(h * w * s, jnp.iinfo(jnp.int32).max, jnp.int32).at[slot].min(key.ravel()).reshape(h, w, s)
    rep = jnp.where(count > 0, best % MAX_SAMPLES, -1)
    shade = (rep >= 0) & ~jnp.take_along_axis(bg, jnp.maximum(rep, 0), axis=-1)
    psum = jnp.zeros((h * w * s, 3), position.dtype).at[slot].add(position.reshape(-1, 3))
    nsum = jnp.zeros((h * w * s, 3), normal.dtype).at[slot].add(normal.reshape(-1, 3))
    kf = jnp.maximum(count, 1)[..., None].astype(position.dtype)
    return dict(cluster=cluster, rep=rep, count=count, shade=shade, num_clusters=num,
                position=psum.reshape(h, w, s, 3) / kf, normal=nsum.reshape(h, w, s, 3))


@jax.jit
def _light_flags(tri, position, light_pos, point, tol):
    p0 = position[:, :, 0]
    same = (tri == tri[:, :, :1]) & (tri >= 0)
    r2 = jnp.max(jnp.where(same, jnp.sum((position - p0[:, :, None]) ** 2, axis=-1), 0.0), axis=-1)
    d2 = jnp.sum((p0[:, :, None, :] - light_pos) ** 2, axis=-1)
    d2min = jnp.min(jnp.where(point, d2, jnp.inf), axis=-1)
    return (tri[:, :, 0] >= 0) & (r2 > tol * d2min)


@jax.jit
def _texture_flags(material_id, uv, duv_dx, duv_dy, offsets, tri_id, tables, tol):
    """Every pixel's flag (the baseline looked up every pixel, textured or not)."""
    h, w, s = material_id.shape
    tex_of = tables.texture_id
    has_tex = (tri_id >= 0) & (tex_of[jnp.clip(material_id, 0, tex_of.shape[0] - 1)] >= 0)
    k = jnp.argmax(has_tex, axis=-1).astype(jnp.int32).reshape(-1)
    flat = lambda a: a.reshape(h * w, s, -1)[jnp.arange(h * w), k]  # noqa: E731
    m = jnp.where(jnp.any(has_tex, axis=-1).reshape(-1), flat(material_id)[:, 0], -1)
    return texture_flags_of(tables, m, flat(uv), flat(duv_dx), flat(duv_dy), offsets, k, tol).reshape(h, w)


def classify(g, *, materials, textures=None, lights=None, specular=True, texture=True, **thresholds) -> dict:
    """The baseline's plan as a dict of arrays (cluster, rep, count, shade, num_clusters, position,
    normal); same arguments as ``jaxrtg.aa.classify`` (``validate`` aside)."""
    th = resolve_thresholds(**thresholds)
    h, w, s = np.shape(g.tri_id)
    shin, spec, textured = material_flags(materials)
    if not specular:
        spec = np.zeros_like(spec)
    texflag = jnp.zeros((h, w), bool)
    if texture and textures is not None and textures.mips and th["texture_tol"] != math.inf:
        texflag = _texture_flags(g.material_id, g.uv, g.duv_dx, g.duv_dy, g.sample_offsets, g.tri_id, textures,
                                 jnp.float32(th["texture_tol"]))
    lightflag = jnp.zeros((h, w), bool)
    point = None if lights is None else ~np.asarray(lights.directional, bool)
    if point is not None and point.any() and th["light_tol"] != math.inf:
        lightflag = _light_flags(g.tri_id, g.position, jnp.asarray(lights.positions, jnp.float32), jnp.asarray(point),
                                 jnp.float32(th["light_tol"]))
    ntol = th["normal_tol_deg"]
    cos_tol = -2.0 if ntol > 180.0 else math.cos(math.radians(ntol))
    return _kernel(g.tri_id, g.material_id, g.depth, g.position, g.normal, g.sample_offsets, jnp.asarray(shin),
                   jnp.asarray(spec), jnp.asarray(textured), texflag, lightflag, jnp.float32(th["depth_tol"]),
                   jnp.float32(cos_tol), jnp.float32(th["specular_tol"]))
