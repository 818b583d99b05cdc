"""The scatter-min rasterizer: triangles -> per-sample triangle id, depth, barycentrics.

Pipeline (one jitted function per :class:`~jaxrtg.raster.plan.RasterPlan`):

1. setup every triangle: homogeneous edge functions, clipped pixel box, size class
   (:func:`~jaxrtg.raster.plan.classify`): small triangles are drawn per pixel of their box,
   large ones per BLOCK x BLOCK block of it;
2. an exclusive prefix sum of the per-triangle counts (box pixels, or blocks) gives each
   triangle a contiguous range of slots; a scatter-max + cumulative max turns that into the
   owner triangle of every slot (no search);
3. one pass, chunk by chunk: test the S samples of each pixel (edge functions, top-left rule,
   near/far) and scatter-min a row of S 64-bit keys (float32 depth bits << 32 | triangle id)
   into an (H, W, S) key buffer, one index per pixel, or one (BLOCK, BLOCK, S) window per
   block: the nearest fragment wins, exact depth ties go to the smaller id (deterministic).
   The key buffer is the only 64-bit array; it is traced under ``jax.enable_x64`` whatever the
   global setting. Float64 depths (``jax_enable_x64`` and float64 vertices) do not fit a key:
   they take two passes, depth first (scatter-min of depths), then the same chunks recomputed
   to scatter-min the id among samples whose depth equals the z-buffer's;
4. barycentrics of the winning triangle, recomputed per sample.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.raster.plan import BLOCK, RasterPlan, classify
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


def _slots(counts, capacity: int):
    """Owner triangle of every slot when triangle t owns counts[t] consecutive slots, each
    triangle's first slot, the total and an overflow flag."""
    ends = jnp.cumsum(counts)
    starts = ends - counts
    total = ends[-1]
    owner = jnp.zeros((capacity,), jnp.int32).at[jnp.where(counts > 0, starts, capacity)].max(
        jnp.arange(counts.shape[0], dtype=jnp.int32), mode="drop")
    owner = jax.lax.cummax(owner)  # slot j belongs to the last triangle starting at or before j
    return owner, starts, total, total > capacity


def _coverage(cls, tri, rows, x, y, valid, camera, offsets):
    """Sample tests of triangles ``tri`` (C,) (their packed rows ``cls["ftab"][tri]``) at
    pixels x, y (C, P): depth (C, P, S), +inf where the sample is not covered (or ``valid``
    (C, P) is False)."""
    dtype = cls["coef"].dtype
    px = x.astype(dtype)[..., None] + offsets[:, 0]  # (C, P, S)
    py = y.astype(dtype)[..., None] + offsets[:, 1]
    r = rows[:, None, None, :]  # (C, 1, 1, 13): coef (9), noise (3), |det|
    dn = ray_norm(px, py, camera, dtype)
    inside = valid[..., None]
    e_sum = jnp.zeros_like(px)
    for i in range(3):
        a, b, c = r[..., 3 * i], r[..., 3 * i + 1], r[..., 3 * i + 2]
        e = a * px + b * py + c
        inside = inside & edge_inside(e, r[..., 9 + i] * dn, top_left(a, b))
        e_sum = e_sum + e
    depth = r[..., 12] / e_sum
    inside = inside & (depth >= camera.near.astype(dtype)) & (depth <= camera.far.astype(dtype))
    return jnp.where(inside, depth, jnp.inf)


def _pixel_fragments(plan: RasterPlan, cls, slots, chunk, camera, offsets):
    """Chunk ``chunk`` of the (small triangle, pixel) pairs: flat pixel indices y * W' + x (C,)
    into the (H', W', S) buffers (out of bounds where nothing is covered), depth rows (C, S)
    (+inf where not covered), triangle ids."""
    owner, starts, total, _ = slots
    j = chunk * plan.chunk + jnp.arange(plan.chunk, dtype=jnp.int32)
    tri = jax.lax.dynamic_slice(owner, (chunk * plan.chunk,), (plan.chunk,))
    ib = cls["itab"][tri]  # (C, 5): x0, x1, y0, y1, nbx
    local = j - starts[tri]
    bw = ib[:, 1] - ib[:, 0] + 1
    x = ib[:, 0] + local % bw
    y = ib[:, 2] + local // bw
    depth = _coverage(cls, tri, cls["ftab"][tri], x[:, None], y[:, None], (j < total)[:, None],
                      camera, offsets)[:, 0]
    # Out of bounds (not -1: negative indices wrap around before "drop" applies). One flat index
    # per pair: a scatter with (y, x) index pairs first concatenates them (a copy per chunk).
    h, w, _ = _buffer_shape(plan)
    flat = jnp.where(jnp.any(depth < jnp.inf, axis=1), y * w + x, h * w)
    return flat, depth, tri


def _block_fragments(plan: RasterPlan, cls, slots, chunk, camera, offsets):
    """Chunk ``chunk`` of the (large triangle, BLOCK x BLOCK block) pairs: block origins (C,),
    depth windows (C, BLOCK, BLOCK, S) (+inf where not covered), triangle ids (C,)."""
    owner, starts, total, _ = slots
    c = plan.block_chunk
    j = chunk * c + jnp.arange(c, dtype=jnp.int32)
    tri = jax.lax.dynamic_slice(owner, (chunk * c,), (c,))
    ib = cls["itab"][tri]  # (C, 5): x0, x1, y0, y1, nbx
    local = j - starts[tri]
    bx = ib[:, 0] + (local % ib[:, 4]) * BLOCK
    by = ib[:, 2] + (local // ib[:, 4]) * BLOCK
    # Keep every window inside the image: a block overhanging the right or bottom edge moves
    # back; it then re-tests pixels of its neighbour block of the same triangle, which the
    # min-scatters absorb (same depth, same id).
    bx = jnp.maximum(jnp.minimum(bx, plan.width - BLOCK), 0)
    by = jnp.maximum(jnp.minimum(by, plan.height - BLOCK), 0)
    gx = np.tile(np.arange(BLOCK, dtype=np.int32), BLOCK)
    gy = np.repeat(np.arange(BLOCK, dtype=np.int32), BLOCK)
    x = bx[:, None] + gx  # (C, BLOCK * BLOCK)
    y = by[:, None] + gy
    valid = ((j < total)[:, None] & (x >= ib[:, 0:1]) & (x <= ib[:, 1:2]) & (y >= ib[:, 2:3]) & (y <= ib[:, 3:4]))
    depth = _coverage(cls, tri, cls["ftab"][tri], x, y, valid, camera, offsets)
    return by, bx, depth.reshape(c, BLOCK, BLOCK, -1), tri


_WINDOWS = jax.lax.ScatterDimensionNumbers(update_window_dims=(1, 2, 3), inserted_window_dims=(),
                                           scatter_dims_to_operand_dims=(0, 1))


def _pixel_min(buf, flat, rows):
    """buf (H', W', S) with rows (C, S) scatter-min'ed at flat pixel indices (C,) (out of bounds:
    dropped); the reshapes are free (row-major)."""
    h, w, s = buf.shape
    return buf.reshape(h * w, s).at[flat].min(rows, mode="drop").reshape(h, w, s)


def _window_min(buf, by, bx, values):
    """buf[by:by+B, bx:bx+B] = min(buf[...], values) for every block (one index per block)."""
    return jax.lax.scatter_min(buf, jnp.stack([by, bx], axis=1), values, _WINDOWS,
                               mode=jax.lax.GatherScatterMode.FILL_OR_DROP)


def _windows(buf, by, bx):
    """(C, B, B, S) windows of buf at the block origins."""
    take = lambda y, x: jax.lax.dynamic_slice(buf, (y, x, jnp.zeros((), y.dtype)),  # noqa: E731
                                              (BLOCK, BLOCK, buf.shape[2]))
    return jax.vmap(take)(by, bx)


def _fragments(plan: RasterPlan, cls, camera, offsets):
    """(pixel-pair chunk fn, block-pair chunk fn, overflow) of the plan's two pair lists."""
    pix_slots = _slots(cls["area"], plan.pairs)
    blk_slots = _slots(cls["nblocks"], plan.blocks)
    pixels = functools.partial(_pixel_fragments, plan, cls, pix_slots, camera=camera, offsets=offsets)
    blocks = functools.partial(_block_fragments, plan, cls, blk_slots, camera=camera, offsets=offsets)
    return pixels, blocks, pix_slots[3] | blk_slots[3]


def _buffer_shape(plan: RasterPlan):
    """Images smaller than a block are padded so that a window fits; others are not padded."""
    return max(plan.height, BLOCK), max(plan.width, BLOCK), plan.spp


def depth_pass(plan: RasterPlan, cls, camera, offsets):
    """Pass 1: the z-buffer (H', W', S) (+inf where empty) by scatter-min over both pair lists,
    and the overflow flag. ``cls`` is :func:`~jaxrtg.raster.plan.classify`'s output."""
    pixels, blocks, overflow = _fragments(plan, cls, camera, offsets)

    def depth_pixels(c, zbuf):
        flat, depth, _ = pixels(c)
        return _pixel_min(zbuf, flat, depth)

    def depth_blocks(c, zbuf):
        by, bx, depth, _ = blocks(c)
        return _window_min(zbuf, by, bx, depth)

    zbuf = jnp.full(_buffer_shape(plan), jnp.inf, cls["coef"].dtype)
    zbuf = jax.lax.fori_loop(0, plan.pairs // plan.chunk, depth_pixels, zbuf)
    return jax.lax.fori_loop(0, plan.blocks // plan.block_chunk, depth_blocks, zbuf), overflow


def id_pass(plan: RasterPlan, cls, camera, offsets, zbuf):
    """Pass 2, the same chunks recomputed: per sample the smallest triangle id among the fragments
    whose depth equals the z-buffer's, (H', W', S) int32 (_NO_TRI where empty)."""
    pixels, blocks, _ = _fragments(plan, cls, camera, offsets)

    def ids_pixels(c, ibuf):
        flat, depth, tri = pixels(c)
        h, w, s = zbuf.shape
        win = (zbuf.reshape(h * w, s).at[flat].get(mode="fill", fill_value=-jnp.inf) == depth) & (depth < jnp.inf)
        return _pixel_min(ibuf, flat, jnp.where(win, tri[:, None], _NO_TRI))

    def ids_blocks(c, ibuf):
        by, bx, depth, tri = blocks(c)
        win = (_windows(zbuf, by, bx) == depth) & (depth < jnp.inf)
        return _window_min(ibuf, by, bx, jnp.where(win, tri[:, None, None, None], _NO_TRI))

    ibuf = jax.lax.fori_loop(0, plan.pairs // plan.chunk, ids_pixels, jnp.full(zbuf.shape, _NO_TRI, jnp.int32))
    return jax.lax.fori_loop(0, plan.blocks // plan.block_chunk, ids_blocks, ibuf)


#: Key of a sample nothing covers: depth +inf and no triangle sort after every fragment.
_NO_KEY = np.uint64(0xFFFF_FFFF_FFFF_FFFF)


def _keys(depth, tri):
    """uint64 keys (depth bits << 32 | triangle id) of float32 depths >= 0 (+inf: not covered,
    _NO_KEY): their unsigned order is (depth, id) order, so one scatter-min finds the nearest
    fragment and breaks exact ties by the smaller id. Call inside ``jax.enable_x64``."""
    bits = jax.lax.bitcast_convert_type(depth, jnp.uint32).astype(jnp.uint64)
    key = (bits << np.uint64(32)) | tri.astype(jnp.uint32).astype(jnp.uint64)
    return jnp.where(depth < jnp.inf, key, _NO_KEY)


def key_pass(plan: RasterPlan, cls, camera, offsets):
    """Depth and id in one pass (float32 only): scatter-min of 64-bit (depth, id) keys over both
    pair lists. Returns the z-buffer (H', W', S) (+inf where empty), the id buffer (H', W', S)
    (_NO_TRI where empty) and the overflow flag; equal to :func:`depth_pass` + :func:`id_pass`."""
    pixels, blocks, overflow = _fragments(plan, cls, camera, offsets)
    with jax.enable_x64(True):
        def keys_pixels(c, kbuf):
            flat, depth, tri = pixels(c.astype(jnp.int32))
            return _pixel_min(kbuf, flat, _keys(depth, tri[:, None]))

        def keys_blocks(c, kbuf):
            by, bx, depth, tri = blocks(c.astype(jnp.int32))
            return _window_min(kbuf, by, bx, _keys(depth, tri[:, None, None, None]))

        kbuf = jnp.full(_buffer_shape(plan), _NO_KEY, jnp.uint64)
        kbuf = jax.lax.fori_loop(0, plan.pairs // plan.chunk, keys_pixels, kbuf)
        kbuf = jax.lax.fori_loop(0, plan.blocks // plan.block_chunk, keys_blocks, kbuf)
        empty = kbuf == _NO_KEY
        zbuf = jnp.where(empty, jnp.inf, jax.lax.bitcast_convert_type(
            (kbuf >> np.uint64(32)).astype(jnp.uint32), jnp.float32))
        ibuf = jnp.where(empty, _NO_TRI, (kbuf & np.uint64(0xFFFF_FFFF)).astype(jnp.uint32).astype(jnp.int32))
    return zbuf, ibuf, overflow


def _raster_one(plan: RasterPlan, vertices, faces, camera, offsets, cull_backfaces):
    """Rasterize for one camera: setup, the key pass (float32; depth pass + id pass in float64),
    barycentrics. Returns (GBuffer, overflow)."""
    h, w = plan.height, plan.width
    cls = classify(vertices, faces, camera, cull_backfaces)
    offsets = jnp.asarray(offsets, cls["coef"].dtype)
    if cls["coef"].dtype == jnp.float32:  # one pass; float64 depths do not fit a 64-bit key
        zbuf, ibuf, overflow = key_pass(plan, cls, camera, offsets)
    else:
        zbuf, overflow = depth_pass(plan, cls, camera, offsets)
        ibuf = id_pass(plan, cls, camera, offsets, zbuf)
    if zbuf.shape[:2] != (h, w):
        ibuf, zbuf = ibuf[:h, :w], zbuf[:h, :w]
    tri_id = jnp.where(ibuf == _NO_TRI, -1, ibuf)
    bary = barycentrics(cls["coef"], tri_id, offsets)
    return GBuffer(tri_id=tri_id, depth=zbuf, bary=bary, sample_offsets=offsets.astype(jnp.float32)), overflow


def sample_positions(width: int, height: int, offsets):
    """(H, W, S) continuous pixel coordinates (px, py) of every sample; offsets (S, 2)."""
    s = offsets.shape[0]
    x = jnp.arange(width, dtype=offsets.dtype)[None, :, None] + offsets[:, 0]
    y = jnp.arange(height, dtype=offsets.dtype)[:, None, None] + offsets[:, 1]
    return jnp.broadcast_to(x, (height, width, s)), jnp.broadcast_to(y, (height, width, s))


def edge_values(coef, tri_id, px, py):
    """Edge functions [E_0, E_1, E_2] of triangle ``tri_id`` at (px, py), zeros where tri_id < 0,
    and the gathered coefficients c[i][k] (A, B, C of edge i), each shaped like tri_id.

    One scalar gather per coefficient fuses with the arithmetic; gathering (..., 3, 3) blocks
    would materialise 36 bytes per sample first (3x slower at 1280x720x16).
    """
    t = jnp.maximum(tri_id, 0)
    flat = coef.reshape(coef.shape[0], 9).T  # (9, F)
    c = [[flat[3 * i + k][t] for k in range(3)] for i in range(3)]
    hit = tri_id >= 0
    e = [jnp.where(hit, a * px + b * py + cc, 0.0) for a, b, cc in c]
    return e, c


def barycentrics(coef, tri_id, offsets):
    """(H, W, S, 3) perspective-correct barycentrics b_i = E_i / sum E of the hit triangles."""
    h, w, _ = tri_id.shape
    px, py = sample_positions(w, h, offsets.astype(coef.dtype))
    e, _ = edge_values(coef, tri_id, px, py)
    total = e[0] + e[1] + e[2]
    inv = jnp.where(total != 0, 1.0 / jnp.where(total != 0, total, 1.0), 0.0)
    return jnp.stack([ei * inv for ei in e], axis=-1)


@functools.partial(jax.jit, static_argnames=("plan", "batched"), donate_argnames=("out",), keep_unused=True)
def _raster_jit(plan: RasterPlan, vertices, faces, camera, offsets, cull_backfaces, batched: bool, out=None):
    """The kernel for ``plan``; ``out`` (a :class:`GBuffer` of the result's shapes, or None) is
    donated: XLA writes the result into its memory. keep_unused: its values are never read, and
    jit would otherwise prune the argument, and the donation with it."""
    del out
    fn = functools.partial(_raster_one, plan, vertices, faces, offsets=offsets, cull_backfaces=cull_backfaces)
    if batched:
        g, overflow = jax.vmap(fn)(camera)
        return dataclasses.replace(g, sample_offsets=g.sample_offsets[0]), jnp.any(overflow)
    return fn(camera)


def rasterize_planned(plan: RasterPlan, vertices, faces, camera, offsets, *, cull_backfaces=False):
    """Traceable rasterization through ``camera`` with fixed shapes from ``plan``; returns
    (GBuffer, overflow).

    ``offsets`` is the (plan.spp, 2) sample pattern (:func:`~jaxrtg.raster.sample_offsets`).
    ``vertices`` (plan.num_vertices, 3) and ``faces`` (plan.num_faces, 3) must already be padded
    (:func:`~jaxrtg.raster.plan.pad_mesh`); when the triangles need more (triangle, pixel)
    pairs or (triangle, block) pairs than ``plan.pairs`` / ``plan.blocks``, the excess is not
    drawn and ``overflow`` is True: grow the plan
    (``plan.grown()``) and call again. Works inside ``jax.jit`` and ``jax.vmap`` (over cameras
    or vertices). ``cull_backfaces`` may be a traced bool.
    """
    return _raster_one(plan, vertices, faces, camera, offsets, cull_backfaces)
