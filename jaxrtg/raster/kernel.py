"""The scatter-min rasterizer: triangles -> per-sample triangle id, depth, barycentrics.

Pipeline (one jitted function per :class:`~jaxrtg.raster.plan.RasterPlan`):

1. setup every triangle: homogeneous edge functions, clipped pixel box
   (:func:`~jaxrtg.raster.plan.classify`);
2. an exclusive prefix sum of the box areas gives each triangle a contiguous range of
   (triangle, pixel) pair slots; a scatter-max + cumulative max turns that into the owner
   triangle of every slot (no search);
3. pass 1, chunk by chunk: test the S samples of each pair (edge functions, top-left rule,
   near/far) and scatter-min the pair's row of S depths into a (H*W, S) z-buffer (one index
   per pair: rows scatter S times cheaper than single samples);
4. pass 2, same chunks recomputed: among samples whose depth equals the z-buffer,
   scatter-min the triangle id (smallest id wins exact ties: deterministic, no 64-bit keys);
5. barycentrics of the winning triangle, recomputed per sample.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.errors import CapacityError
from jaxrtg.raster.patterns import sample_offsets
from jaxrtg.raster.plan import RasterPlan, classify, compute_dtype, pad_mesh, plan_raster
from jaxrtg.raster.setup import edge_inside, ray_norm, top_left

_NO_TRI = np.iinfo(np.int32).max


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class GBuffer:
    """Per-sample visibility.

    Attributes:
        tri_id: (H, W, S) int32 index into ``faces``, -1 for background.
        depth: (H, W, S) float32 view depth along ``camera.forward``; +inf for background.
        bary: (H, W, S, 3) float32 perspective-correct barycentrics of the hit triangle's
            vertices ``faces[tri_id]``; zeros for background.
        sample_offsets: (S, 2) float32 offsets in [0, 1)^2: sample s of pixel (x, y) lies at
            (x + ox, y + oy).

    A stacked camera adds a leading (B,) axis to every field but ``sample_offsets``.
    """

    tri_id: jax.Array
    depth: jax.Array
    bary: jax.Array
    sample_offsets: jax.Array

    @property
    def spp(self) -> int:
        return int(self.tri_id.shape[-1])


def _pair_slots(plan: RasterPlan, cls):
    """Owner triangle and first slot of every (triangle, pixel) pair slot; overflow flag."""
    area = cls["area"]
    ends = jnp.cumsum(area)
    starts = ends - area
    total = ends[-1]
    owner = jnp.zeros((plan.pairs,), jnp.int32).at[jnp.where(area > 0, starts, plan.pairs)].max(
        jnp.arange(area.shape[0], dtype=jnp.int32), mode="drop")
    owner = jax.lax.cummax(owner)  # slot j belongs to the last triangle starting at or before j
    return owner, starts, total, total > plan.pairs


def _chunk_fragments(plan: RasterPlan, cls, owner, starts, total, chunk, camera, offsets):
    """Fragments of chunk ``chunk``, one row of S samples per (triangle, pixel) pair.

    Returns (pixel index (C,), H*W where no sample is covered; depth (C, S), +inf where not
    covered; triangle id (C,)). Scattering whole rows (one index per pixel, not per sample)
    makes the scatter S times cheaper.
    """
    w, npix = plan.width, plan.width * plan.height
    dtype = cls["coef"].dtype
    j = chunk * plan.chunk + jnp.arange(plan.chunk, dtype=jnp.int32)
    tri = jax.lax.dynamic_slice(owner, (chunk * plan.chunk,), (plan.chunk,))
    g = lambda k: cls[k][tri]  # noqa: E731
    local = j - starts[tri]
    x0, y0 = g("x0"), g("y0")
    bw = g("x1") - x0 + 1
    x = x0 + local % bw
    y = y0 + local // bw
    px = x.astype(dtype)[:, None] + offsets[:, 0]  # (C, S)
    py = y.astype(dtype)[:, None] + offsets[:, 1]
    coef = g("coef")  # (C, 3, 3)
    tl = top_left(coef)  # (C, 3)
    noise = g("noise")  # (C, 3)
    dn = ray_norm(px, py, camera, dtype)
    inside = (j < total)[:, None]
    e_sum = jnp.zeros_like(px)
    for i in range(3):
        e = coef[:, i, 0:1] * px + coef[:, i, 1:2] * py + coef[:, i, 2:3]
        inside = inside & edge_inside(e, noise[:, i : i + 1] * dn, tl[:, i : i + 1])
        e_sum = e_sum + e
    depth = g("absdet")[:, None] / e_sum
    inside = inside & (depth >= camera.near.astype(dtype)) & (depth <= camera.far.astype(dtype))
    pix = jnp.where(jnp.any(inside, axis=1), y * w + x, npix)
    return pix, jnp.where(inside, depth, jnp.inf), tri


def _raster_one(plan: RasterPlan, vertices, faces, camera, offsets, cull_backfaces):
    """Rasterize for one camera. Returns (GBuffer, overflow bool)."""
    npix, s = plan.width * plan.height, plan.spp
    cls = classify(vertices, faces, camera, cull_backfaces)
    dtype = cls["coef"].dtype
    offsets = jnp.asarray(offsets, dtype)
    owner, starts, total, overflow = _pair_slots(plan, cls)
    frags = functools.partial(_chunk_fragments, plan, cls, owner, starts, total, camera=camera, offsets=offsets)
    chunks = plan.pairs // plan.chunk

    def depth_pass(c, zbuf):
        pix, depth, _ = frags(c)
        return zbuf.at[pix].min(depth, mode="drop")

    def id_pass(c, ibuf):
        pix, depth, tri = frags(c)
        win = (zbuf.at[pix].get(mode="fill", fill_value=-jnp.inf) == depth) & (depth < jnp.inf)
        return ibuf.at[pix].min(jnp.where(win, tri[:, None], _NO_TRI), mode="drop")

    zbuf = jax.lax.fori_loop(0, chunks, depth_pass, jnp.full((npix, s), jnp.inf, dtype))
    ibuf = jax.lax.fori_loop(0, chunks, id_pass, jnp.full((npix, s), _NO_TRI, jnp.int32))
    tri_id = jnp.where(ibuf == _NO_TRI, -1, ibuf).reshape(plan.height, plan.width, s)
    bary = barycentrics(cls["coef"], tri_id, offsets)
    depth = zbuf.reshape(plan.height, plan.width, s)
    return GBuffer(tri_id=tri_id, depth=depth, bary=bary, sample_offsets=offsets.astype(jnp.float32)), overflow


def sample_positions(width: int, height: int, offsets):
    """(H, W, S) continuous pixel coordinates (px, py) of every sample; offsets (S, 2)."""
    s = offsets.shape[0]
    x = jnp.arange(width, dtype=offsets.dtype)[None, :, None] + offsets[:, 0]
    y = jnp.arange(height, dtype=offsets.dtype)[:, None, None] + offsets[:, 1]
    return jnp.broadcast_to(x, (height, width, s)), jnp.broadcast_to(y, (height, width, s))


def edge_values(coef, tri_id, px, py):
    """Edge functions (..., 3) of triangle ``tri_id`` at (px, py); zeros where tri_id < 0."""
    c = jnp.take(coef, jnp.maximum(tri_id, 0), axis=0)  # (..., 3, 3)
    e = c[..., 0] * px[..., None] + c[..., 1] * py[..., None] + c[..., 2]
    return jnp.where((tri_id >= 0)[..., None], e, 0.0)


def barycentrics(coef, tri_id, offsets):
    """(H, W, S, 3) perspective-correct barycentrics b_i = E_i / sum E of the hit triangles."""
    h, w, _ = tri_id.shape
    px, py = sample_positions(w, h, offsets.astype(coef.dtype))
    e = edge_values(coef, tri_id, px, py)
    total = jnp.sum(e, axis=-1, keepdims=True)
    return jnp.where(total != 0, e / jnp.where(total != 0, total, 1.0), 0.0)


@functools.partial(jax.jit, static_argnames=("plan", "batched"))
def _raster_jit(plan: RasterPlan, vertices, faces, camera, offsets, cull_backfaces, batched: bool):
    fn = functools.partial(_raster_one, plan, vertices, faces, offsets=offsets, cull_backfaces=cull_backfaces)
    if batched:
        g, overflow = jax.vmap(fn)(camera)
        return dataclasses.replace(g, sample_offsets=g.sample_offsets[0]), jnp.any(overflow)
    return fn(camera)


def rasterize_planned(plan: RasterPlan, vertices, faces, camera, offsets, *, cull_backfaces=False):
    """Traceable rasterization with fixed shapes from ``plan``; returns (GBuffer, overflow).

    ``offsets`` is the (plan.spp, 2) sample pattern (:func:`~jaxrtg.raster.sample_offsets`).
    ``vertices`` (plan.num_vertices, 3) and ``faces`` (plan.num_faces, 3) must already be padded
    (:func:`~jaxrtg.raster.plan.pad_mesh`); when the triangles need more (triangle, pixel)
    pairs than ``plan.pairs``, the excess is not drawn and ``overflow`` is True: grow the plan
    (``plan.grown()``) and call again. Works inside ``jax.jit`` and ``jax.vmap`` (over cameras
    or vertices). ``cull_backfaces`` may be a traced bool.
    """
    return _raster_one(plan, vertices, faces, camera, offsets, cull_backfaces)


def rasterize(vertices, faces, camera, *, spp: int = 1, pattern: str = "grid",
              cull_backfaces: bool = False, min_capacity: int = 0, min_faces: int = 64) -> GBuffer:
    """Rasterize triangles into per-sample ids, depths and barycentrics.

    Args:
        vertices: (V, 3) world positions (float64 input is computed in float32 unless
            ``jax_enable_x64`` is on).
        faces: (F, 3) integer vertex indices; counter-clockwise on screen is front facing.
        camera: a :class:`~jaxrtg.scene.Camera`, or cameras stacked with
            :func:`~jaxrtg.scene.stack_cameras` (adds a leading (B,) axis to the output).
        spp: samples per pixel (a perfect square for ``"grid"`` and ``"rotated"``).
        pattern: ``"grid"``, ``"rotated"`` or ``"halton"`` (see :mod:`jaxrtg.raster.patterns`).
        cull_backfaces: ignore triangles that are clockwise on screen.
        min_capacity, min_faces: lower bounds for the pair-list capacity and for the padded
            mesh size (see :func:`~jaxrtg.raster.plan_raster`): many small inputs then share
            one compiled kernel.

    Returns:
        :class:`GBuffer`. A sample is covered when it lies strictly inside a triangle or on an
        edge that the top-left rule gives to it, and its depth is in [near, far] (the part of a
        triangle in front of ``near`` is clipped away exactly, per sample). The nearest triangle
        wins; exact depth ties go to the smaller triangle index.

    Raises:
        InputError: bad shapes, NaN/inf vertices, out-of-range faces, unsupported spp/pattern.

    Example:
        >>> import numpy as np
        >>> from jaxrtg.scene import Camera
        >>> cam = Camera.look_at([0, 0, 3], [0, 0, 0], [0, 1, 0], 60.0, 32, 24)
        >>> g = rasterize(np.array([[-1., -1, 0], [1, -1, 0], [0, 1, 0]]), [[0, 1, 2]], cam, spp=4)
        >>> g.tri_id.shape, int(g.tri_id[12, 16, 0])
        ((24, 32, 4), 0)
    """
    plan = plan_raster(vertices, faces, camera, spp=spp, pattern=pattern, cull_backfaces=cull_backfaces,
                       min_capacity=min_capacity, min_faces=min_faces)
    v = np.asarray(vertices)
    vp, fp = pad_mesh(v, np.asarray(faces, np.int32), plan.num_vertices, plan.num_faces)
    dtype = compute_dtype(v)
    batched = np.ndim(camera.eye) == 2
    vj, fj = jnp.asarray(vp, dtype), jnp.asarray(fp)
    offsets = jnp.asarray(sample_offsets(plan.spp, pattern), dtype)
    for _ in range(4):
        g, overflow = _raster_jit(plan, vj, fj, camera, offsets, jnp.asarray(bool(cull_backfaces)),
                                  batched=batched)
        if not bool(overflow):
            return g
        plan = plan.grown()  # only reachable if the plan's count differs from the kernel's
    raise CapacityError(f"rasterizer pair list overflowed after 4 retries (plan {plan})")
