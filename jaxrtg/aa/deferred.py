"""Deferred shading of G-buffer samples and the box-filter resolve.

Two entry points shade through one per-point function (:func:`shade_points`), so that SSAA and
the adaptive scheduler compute the same thing where they shade the same sample with the same
footprint (bit for bit when XLA compiles both alike; to a few ulp in any case):

- :func:`shade_every_sample`: every sample with its own footprint (SSAA, single sample);
- :func:`shade_list`: the compacted representatives of a :class:`ShadeList`, each shaded at its
  cluster's mean position and normal and filtering its texture over the samples it stands for
  (re-centred and widened, see :func:`jaxrtg.aa.widen_footprint`).

Shading is two-sided: a normal that faces away from the eye is flipped. Background samples
(``tri_id < 0``) get the ``background`` colour.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.aa.clustering import ClusterPlan
from jaxrtg.aa.shadelist import ShadeList
from jaxrtg.aa.shading import shade
from jaxrtg.aa.tables import SceneTables
from jaxrtg.aa.texture import represented_footprint, widen_footprint
from jaxrtg.scene.lights import LightArrays


def light_arrays(lights) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(positions (L,3) float32, colors (L,3) float32, directional (L,) bool) of a LightArrays."""
    return (jnp.asarray(lights.positions, jnp.float32), jnp.asarray(lights.colors, jnp.float32),
            jnp.asarray(lights.directional, bool))


def shade_points(tables: SceneTables, lights, eye, material_id, position, normal, uv, duv_dx, duv_dy,
                 centroid, spread, sample_width, *, model: str) -> jax.Array:
    """Radiance (N, 3) of N points, each filtering its texture over a widened footprint.

    Args:
        tables: scene tables (materials, mips, filter mode).
        lights: (positions, colors, directional) arrays, see :func:`light_arrays`.
        eye: (3,) camera position.
        material_id: (N,) int32, -1 for background.
        position, normal: (N, 3).
        uv, duv_dx, duv_dy: (N, 2) texture coordinates and per-pixel derivatives.
        centroid, spread: (N, 2) mean offset and spread (pixels) of the samples each point stands
            for, relative to the point (zeros for a point that stands for itself).
        sample_width: footprint of one sample in pixels, ``1 / sqrt(spp)``.
        model: ``"blinn_phong"`` or ``"ggx"``.
    """
    uv, dx, dy = widen_footprint(uv, duv_dx, duv_dy, centroid=centroid, spread=spread,
                                 sample_width=sample_width)
    surf = tables.lookup(material_id, uv, dx, dy)
    n = normal / jnp.maximum(jnp.linalg.norm(normal, axis=-1, keepdims=True), 1e-30)
    facing = jnp.sum(n * (eye - position), axis=-1, keepdims=True)
    n = jnp.where(facing < 0, -n, n)
    pos, col, dirl = lights
    out = shade(position, n, eye, surf.albedo, surf.specular, surf.shininess,
                LightArrays(pos, col, dirl), model=model, emission=surf.emission)
    return jnp.where(surf.valid[:, None], out, 0.0)


#: Points shaded per batch: larger batches are split into chunks of this many points under
#: ``lax.map`` so that the per-light temporaries stay bounded (a 1280x720x64 G-buffer has 59 M samples).
CHUNK = 1 << 20


def _chunked(fn, *arrays):
    """``fn(*arrays)`` on the leading axis in chunks of :data:`CHUNK` (one call when it fits)."""
    n = arrays[0].shape[0]
    if n <= CHUNK:
        return fn(*arrays)
    k = -(-n // CHUNK)
    pad = k * CHUNK - n
    split = [jnp.pad(a, [(0, pad)] + [(0, 0)] * (a.ndim - 1)).reshape(k, CHUNK, *a.shape[1:]) for a in arrays]
    out = jax.lax.map(lambda xs: fn(*xs), split)
    return out.reshape(k * CHUNK, *out.shape[2:])[:n]


def _flat(g, name, c):
    a = jnp.asarray(getattr(g, name))
    return a.reshape((-1, c) if c else (-1,))


def _material(g):
    tri = _flat(g, "tri_id", 0)
    return jnp.where(tri >= 0, _flat(g, "material_id", 0), -1).astype(jnp.int32)


@functools.partial(jax.jit, static_argnames=("model",))
def shade_every_sample(g, tables: SceneTables, lights, eye, *, model: str) -> jax.Array:
    """(H, W, S, 3) radiance of every sample, each over its own 1/S-pixel footprint."""
    h, w, s = g.tri_id.shape
    sw = float(1.0 / np.sqrt(s))

    def one(mat, p, n, uv, dx, dy):
        zeros = jnp.zeros(uv.shape, jnp.float32)
        return shade_points(tables, lights, eye, mat, p, n, uv, dx, dy, zeros, zeros, sw, model=model)

    out = _chunked(one, _material(g), _flat(g, "position", 3), _flat(g, "normal", 3), _flat(g, "uv", 2),
                   _flat(g, "duv_dx", 2), _flat(g, "duv_dy", 2))
    return out.reshape(h, w, s, 3)


@functools.partial(jax.jit, static_argnames=("model",))
def shade_list(g, plan: ClusterPlan, lst: ShadeList, tables: SceneTables, lights, eye, *,
               model: str) -> jax.Array:
    """(C, 3) radiance of the list's representatives (0 in unused slots).

    Each slot is shaded at the mean position and with the summed (then normalised) normal of
    its cluster's samples, with the material and uv of its representative, its texture filtered
    over the footprint the cluster covers. Sums run over the pixel's samples in sample order, so
    a one-sample cluster holds exactly its G-buffer sample.
    """
    h, w, s = g.tri_id.shape
    idx = lst.sample
    pixel = idx // s
    members = plan.cluster.reshape(h * w, s)[pixel] == lst.cluster[:, None]  # (C, S)
    offsets = jnp.broadcast_to(jnp.asarray(g.sample_offsets, jnp.float32), (idx.shape[0], s, 2))
    centroid, spread = represented_footprint(offsets, members, idx % s)
    take = lambda name, c: _flat(g, name, c)[idx]  # noqa: E731
    sw = float(1.0 / np.sqrt(s))

    def one(mat, p, n, uv, dx, dy, c, sp):
        return shade_points(tables, lights, eye, mat, p, n, uv, dx, dy, c, sp, sw, model=model)

    psum, nsum = (_member_sum(jnp.asarray(getattr(g, name)).reshape(h * w, s, 3)[pixel], members)
                  for name in ("position", "normal"))
    k = jnp.maximum(jnp.sum(members, axis=1, dtype=jnp.int32), 1).astype(psum.dtype)[:, None]
    out = _chunked(one, _material(g)[idx], psum / k, nsum, take("uv", 2), take("duv_dx", 2), take("duv_dy", 2),
                   centroid, spread)
    return jnp.where(lst.valid[:, None], out, 0.0)


def _member_sum(rows, members):
    """(C, 3) sum over each row's members, in sample order: rows (C, S, 3), members (C, S)."""
    acc = jnp.where(members[:, :1], rows[:, 0], 0.0)
    for k in range(1, rows.shape[1]):
        acc = acc + jnp.where(members[:, k:k + 1], rows[:, k], 0.0)
    return acc


@jax.jit
def resolve(plan: ClusterPlan, lst: ShadeList, colors, *, background=jnp.zeros(3, jnp.float32)) -> jax.Array:
    """Scatter the list's colours back to every sample of each cluster and box-filter: (H, W, 3).

    Clusters that did not fit an overflowed list take the colour of their pixel's first cluster
    (a coarser but valid image); background clusters take ``background``.
    """
    cap = colors.shape[0]
    slot = lst.slot
    fits = (slot >= 0) & (slot < cap)
    first = slot[..., :1]
    fallback = (first >= 0) & (first < cap)
    use = jnp.where(fits, slot, jnp.where(plan.shade & fallback, first, -1))
    cluster_rgb = jnp.where((use >= 0)[..., None], colors[jnp.maximum(use, 0)], background)
    sample_rgb = jnp.take_along_axis(cluster_rgb, plan.cluster[..., None], axis=2)
    return _box_filter(sample_rgb)


@jax.jit
def resolve_samples(colors, tri_id, *, background=jnp.zeros(3, jnp.float32)) -> jax.Array:
    """Box filter of per-sample colours (H, W, S, 3) -> (H, W, 3); background samples take ``background``."""
    return _box_filter(jnp.where((tri_id >= 0)[..., None], colors, background))


def _box_filter(samples) -> jax.Array:
    """(H, W, S, C) -> (H, W, C) mean over the samples, summed in sample order.

    An explicit left-to-right sum (XLA does not reassociate float additions) makes the result
    independent of how the producer is fused, so equal samples give bit-equal pixels whichever
    path made them.
    """
    acc = samples[:, :, 0]
    for k in range(1, samples.shape[2]):
        acc = acc + samples[:, :, k]
    return acc / samples.shape[2]
