"""The scatter-min rasterizer: triangles -> per-sample triangle id, depth, barycentrics.

Pipeline (one jitted function per :class:`~jaxrtg.raster.plan.RasterPlan`):

1. setup + classify every triangle (:func:`~jaxrtg.raster.plan.classify`);
2. per bucket, compact its triangles to a fixed capacity and test every sample of a
   kx x ky pixel block per triangle; triangles larger than every bucket are split into
   (triangle, 32 x 32 screen tile) pairs, compacted the same way;
3. pass 1: scatter-min of fragment depth into a (H*W*S,) z-buffer;
4. pass 2: among fragments whose depth equals the z-buffer, scatter-min of the triangle id
   (smallest id wins exact depth ties: deterministic, no 64-bit keys);
5. barycentrics of the winning triangle, recomputed per sample.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.errors import CapacityError
from jaxrtg.raster.plan import BUCKETS, TILE, RasterPlan, classify, compute_dtype, pad_mesh, plan_raster
from jaxrtg.raster.patterns import sample_offsets
from jaxrtg.raster.setup import top_left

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


def _fragments(plan: RasterPlan, kx: int, ky: int, cls, tri, bx, by, valid, camera, offsets):
    """Fragments of blocks of kx x ky pixels with origins (bx, by), clipped to each triangle's box.

    Returns flat (sample index or N for none, depth, triangle id) of C * kx * ky * S fragments.
    """
    w, s = plan.width, plan.spp
    n = plan.width * plan.height * s
    dtype = cls["coef"].dtype
    ox, oy = offsets[:, 0], offsets[:, 1]
    gx = np.tile(np.arange(kx, dtype=np.int32), ky)
    gy = np.repeat(np.arange(ky, dtype=np.int32), kx)
    x = bx[:, None] + gx  # (C, kx*ky)
    y = by[:, None] + gy
    take = lambda a: jnp.take(a, tri, axis=0, mode="clip")  # noqa: E731
    inb = (valid[:, None] & (x >= take(cls["x0"])[:, None]) & (x <= take(cls["x1"])[:, None])
           & (y >= take(cls["y0"])[:, None]) & (y <= take(cls["y1"])[:, None]))
    px = x.astype(dtype)[..., None] + ox  # (C, P, S)
    py = y.astype(dtype)[..., None] + oy
    coef = take(cls["coef"])  # (C, 3, 3)
    tl = top_left(coef)  # (C, 3)
    inside = inb[..., None]
    total = jnp.zeros_like(px)
    for i in range(3):
        a, b, c = (coef[:, i, k][:, None, None] for k in range(3))
        e = a * px + b * py + c
        inside = inside & ((e > 0) | ((e == 0) & tl[:, i][:, None, None]))
        total = total + e
    depth = take(cls["absdet"])[:, None, None] / total
    near, far = camera.near.astype(dtype), camera.far.astype(dtype)
    inside = inside & (depth >= near) & (depth <= far)
    pix = (y * w + x)[..., None] * s + jnp.arange(s, dtype=jnp.int32)
    idx = jnp.where(inside, pix, n)
    tri_b = jnp.broadcast_to(tri[:, None, None], idx.shape)
    return idx.reshape(-1), depth.reshape(-1), tri_b.reshape(-1)


def _compact(mask, capacity: int, fill: int):
    """Indices of the True entries, padded with ``fill`` to ``capacity``; plus their count."""
    (idx,) = jnp.nonzero(mask, size=capacity, fill_value=fill)
    return idx.astype(jnp.int32), jnp.sum(mask)


def _raster_one(plan: RasterPlan, vertices, faces, camera, offsets):
    """Rasterize for one camera. Returns (GBuffer, overflow bool)."""
    nf = plan.num_faces
    n = plan.width * plan.height * plan.spp
    cls = classify(vertices, faces, camera, plan.cull_backfaces)
    dtype = cls["coef"].dtype
    offsets = jnp.asarray(offsets, dtype)
    frags = []
    overflow = jnp.zeros((), bool)
    for b, (kx, ky) in enumerate(BUCKETS):
        cap = plan.capacities[b]
        if cap == 0:
            overflow = overflow | jnp.any(cls["bucket"] == b)
            continue
        tri, count = _compact(cls["bucket"] == b, cap, nf)
        overflow = overflow | (count > cap)
        valid = tri < nf
        bx, by = jnp.take(cls["x0"], tri, mode="clip"), jnp.take(cls["y0"], tri, mode="clip")
        frags.append(_fragments(plan, kx, ky, cls, tri, bx, by, valid, camera, offsets))
    large = cls["bucket"] == len(BUCKETS)
    if plan.tile_triangles == 0 or plan.tile_pairs == 0:
        overflow = overflow | jnp.any(large)
    else:
        lt, count = _compact(large, plan.tile_triangles, nf)
        overflow = overflow | (count > plan.tile_triangles)
        g = lambda k: jnp.take(cls[k], lt, mode="clip")  # noqa: E731
        ntiles = jnp.where(lt < nf, g("ntiles"), 0)
        ends = jnp.cumsum(ntiles)
        total = ends[-1]
        overflow = overflow | (total > plan.tile_pairs)
        j = jnp.arange(plan.tile_pairs, dtype=jnp.int32)
        owner = jnp.minimum(jnp.searchsorted(ends, j, side="right"), plan.tile_triangles - 1)
        local = j - (ends - ntiles)[owner]
        tx0, ty0 = g("x0")[owner] // TILE, g("y0")[owner] // TILE
        ntx = g("x1")[owner] // TILE - tx0 + 1
        bx = (tx0 + local % ntx) * TILE
        by = (ty0 + local // ntx) * TILE
        tri = lt[owner]
        valid = (j < total) & (tri < nf)
        frags.append(_fragments(plan, TILE, TILE, cls, tri, bx, by, valid, camera, offsets))
    zbuf = jnp.full((n,), jnp.inf, dtype)
    for idx, depth, _ in frags:
        zbuf = zbuf.at[idx].min(depth, mode="drop")
    ibuf = jnp.full((n,), _NO_TRI, jnp.int32)
    for idx, depth, tri in frags:
        win = zbuf.at[idx].get(mode="fill", fill_value=-jnp.inf) == depth
        ibuf = ibuf.at[jnp.where(win, idx, n)].min(tri, mode="drop")
    tri_id = jnp.where(ibuf == _NO_TRI, -1, ibuf).reshape(plan.height, plan.width, plan.spp)
    bary = barycentrics(cls["coef"], tri_id, offsets)
    depth = zbuf.reshape(plan.height, plan.width, plan.spp)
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
def _raster_jit(plan: RasterPlan, vertices, faces, camera, offsets, batched: bool):
    fn = functools.partial(_raster_one, plan, vertices, faces, offsets=offsets)
    if batched:
        g, overflow = jax.vmap(fn)(camera)
        return dataclasses.replace(g, sample_offsets=g.sample_offsets[0]), jnp.any(overflow)
    return fn(camera)


def rasterize_planned(plan: RasterPlan, vertices, faces, camera, offsets):
    """Traceable rasterization with fixed shapes from ``plan``; returns (GBuffer, overflow).

    ``offsets`` is the (plan.spp, 2) sample pattern (:func:`~jaxrtg.raster.sample_offsets`).
    ``vertices`` (plan.num_vertices, 3) and ``faces`` (plan.num_faces, 3) must already be padded
    (:func:`~jaxrtg.raster.plan.pad_mesh`); triangles that do not fit the plan's capacities are
    dropped and ``overflow`` is True: grow the plan (``plan.grown()``) and call again. Works
    inside ``jax.jit`` and ``jax.vmap`` (over cameras or vertices).
    """
    return _raster_one(plan, vertices, faces, camera, offsets)


def rasterize(vertices, faces, camera, *, spp: int = 1, pattern: str = "grid",
              cull_backfaces: bool = False, min_capacity: int = 0) -> GBuffer:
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
        min_capacity: lower bound for every bucket capacity (see
            :func:`~jaxrtg.raster.plan_raster`): lets many small inputs share one compile.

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
                       min_capacity=min_capacity)
    v = np.asarray(vertices)
    vp, fp = pad_mesh(v, np.asarray(faces, np.int32), plan.num_vertices, plan.num_faces)
    dtype = compute_dtype(v)
    batched = np.ndim(camera.eye) == 2
    vj, fj = jnp.asarray(vp, dtype), jnp.asarray(fp)
    offsets = jnp.asarray(sample_offsets(plan.spp, pattern), dtype)
    for _ in range(4):
        g, overflow = _raster_jit(plan, vj, fj, camera, offsets, batched=batched)
        if not bool(overflow):
            return g
        plan = plan.grown()  # only reachable if classification differs between calls
    raise CapacityError(f"rasterizer buckets overflowed after 4 retries (plan {plan})")
