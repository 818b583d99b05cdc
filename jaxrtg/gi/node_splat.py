"""Splatting points into paraboloid depth maps, for the ISMs and the micro-buffers.

A cut node is a disc: its representative surfel's position (:func:`representatives`), its unit
mean normal, its bounding radius (leaves' inflated by :data:`LEAF_INFLATION`). Each (VPL, node)
pair of a cut is splatted in two passes over row tables built once per call
(:func:`node_tables`): :func:`splat_centres` min-s every node within a texel into the texel of
its projected centre (where that texel's ray hits the disc) and flags the larger ones, whose
footprints (every texel within :data:`MAX_FOOTPRINT` of the centre whose ray hits the disc)
:func:`splat_footprints` adds from a compacted list. :func:`splat_uniform` splats a random
surfel subset per map (the original ISM). :func:`disc_hits` is the ray-disc test the
micro-buffers share. The host side (cuts, capacities, retries, statistics) is
:func:`jaxrtg.gi.ism.ism`'s.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.gi.paraboloid import dot, frame, pixel_angle, project, unproject
from jaxrtg.raster import splat_points
from jaxrtg.raster.splat import scatter_min

MAX_FOOTPRINT = 2
#: leaves' disc radius over their sphere's (sqrt(a / pi)): discs of a surfel's own area leave
#: about 1/e of a surface uncovered (Poisson overlap), of twice its area e^-2
LEAF_INFLATION = math.sqrt(2.0)
_STAMP = np.stack(np.meshgrid(np.arange(-MAX_FOOTPRINT, MAX_FOOTPRINT + 1),
                              np.arange(-MAX_FOOTPRINT, MAX_FOOTPRINT + 1)), -1).reshape(-1, 2)



def representatives(tree) -> np.ndarray:
    """(N,) int32: for every node of ``tree``, the leaf node of its middle surfel in Morton
    order (``order[first + count // 2]``), whose centre is that surfel's position (host
    topology, the same for every ``lod.refit`` of the tree)."""
    leaf_of = np.empty(tree.num_surfels, np.int32)
    leaves = np.flatnonzero(tree.left < 0)
    leaf_of[np.asarray(tree.order)[np.asarray(tree.first)[leaves]]] = leaves
    mid = np.asarray(tree.order)[np.asarray(tree.first) + np.asarray(tree.count) // 2]
    return leaf_of[mid]


def bucket(n: int) -> int:
    """n rounded up to {1, 1.25, 1.5, 1.75} x 2^k (at most 25 % padding), so similar sizes
    share one compiled splat."""
    n = max(int(n), 1024)
    k = 1 << (n.bit_length() - 1)
    for f in (1.0, 1.25, 1.5, 1.75, 2.0):
        if n <= int(f * k):
            return int(f * k)
    return 2 * k


def disc_hits(texel, p, n, t, b, centre, disc_normal, radius, resolution: int):
    """Which texel-centre rays (K, S) of VPLs (p, n, t, b) (K, 1, 3) hit discs (centre,
    disc_normal (K, 1, 3) unit, radius (K, 1)), and the hit distances (+inf on a miss)."""
    ray, on_map = unproject(texel, n, t, b, resolution)
    denom = dot(ray, disc_normal)
    hit = dot(centre - p, disc_normal) / jnp.where(denom == 0, 1e-30, denom)
    off = p + hit[..., None] * ray - centre
    inside = on_map & (hit > 0) & (dot(off, off) <= radius * radius)
    return inside, jnp.where(inside, hit, jnp.inf)


@jax.jit
def node_tables(center, radius, normal, rep, leaf, vpl_p, vpl_n):
    """The splat's two row tables, so each (VPL, node) pair reads two rows instead of eight
    scattered values: per node (Nn, 8) its disc (representative point, unit mean normal,
    radius, 0); per VPL (N, 12) its frame (p, n, t, b)."""
    r = jnp.where(leaf, LEAF_INFLATION, 1.0) * radius
    dn = normal / jnp.maximum(jnp.sqrt(dot(normal, normal)), 1e-30)[:, None]
    nodes = jnp.concatenate([center[rep], dn, r[:, None], jnp.zeros_like(r)[:, None]], axis=1)
    t, b = frame(vpl_n)
    return nodes, jnp.concatenate([vpl_p, vpl_n, t, b], axis=1)


def _vdot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _pass1(p, n, t, b, c, dn, r, resolution: int):
    """Pass 1's arithmetic, one (VPL, node) pair per element: the VPL frame (p, n, t, b) and
    the node's disc (centre c, unit normal dn, radius r), vectors as lists of three arrays
    that broadcast against each other. The same operations in the same order as
    :func:`~jaxrtg.gi.paraboloid.project`, :func:`~jaxrtg.gi.paraboloid.unproject` and
    :func:`disc_hits` (bit-identical results). Returns the texel centre (cx, cy), the hit
    depth (+inf on a miss), whether it hit, and whether the node needs a footprint (projected
    radius > one texel)."""
    half = 0.5 * resolution
    w = [c[j] - p[j] for j in range(3)]
    d = jnp.sqrt(_vdot(w, w))
    inv = 1.0 / jnp.maximum(d, 1e-30)
    lx, ly, lz = _vdot(w, t) * inv, _vdot(w, b) * inv, _vdot(w, n) * inv
    s = 1.0 / (1.0 + jnp.maximum(lz, 0.0))
    mx, my = lx * s, ly * s
    px, py = (mx + 1.0) * half, (1.0 - my) * half
    # projected radius asin(r / d) > one texel's angle pa <=> r / d > sin(pa) (pa < pi/2):
    # sin by its Taylor series to pa^9 (pa <= 4 / R; error < 6e-8 for R >= 4), no arcsin
    pa = pixel_angle(mx * mx + my * my, resolution)
    p2 = pa * pa
    sin_pa = pa * (1.0 - p2 / 6.0 * (1.0 - p2 / 20.0 * (1.0 - p2 / 42.0 * (1.0 - p2 / 72.0))))
    big = (pa < 0.5 * math.pi) & (r / jnp.maximum(d, 1e-30) > sin_pa)
    cx, cy = jnp.floor(px) + 0.5, jnp.floor(py) + 0.5
    hit, inside = _ray_disc(cx, cy, p, n, t, b, c, dn, r, resolution)
    return cx, cy, hit, inside, big


def _ray_disc(cx, cy, p, n, t, b, c, dn, r, resolution: int):
    """The ray through texel centre (cx, cy) of VPL (p, n, t, b) against disc (c, dn, r),
    component by component (:func:`disc_hits`'s operations): hit distance (+inf on a miss)
    and whether it hit."""
    ux, uy = 2.0 * cx / resolution - 1.0, 1.0 - 2.0 * cy / resolution
    u2 = ux * ux + uy * uy
    uz = (1.0 - u2) / (1.0 + u2)
    su = 1.0 + uz
    ray = [(ux * su) * t[j] + (uy * su) * b[j] + uz * n[j] for j in range(3)]
    denom = _vdot(ray, dn)
    hit = _vdot([c[j] - p[j] for j in range(3)], dn) / jnp.where(denom == 0, 1e-30, denom)
    off = [p[j] + hit * ray[j] - c[j] for j in range(3)]
    inside = (u2 <= 1.0) & (hit > 0) & (_vdot(off, off) <= r * r)
    return jnp.where(inside, hit, jnp.inf), inside


def _texel_index(cx, cy, view, ok, resolution: int):
    """Flat (map, row, column) index of texel centres (cx, cy) (...) of maps ``view`` (...),
    where ``ok``; -1 elsewhere and off the map."""
    on = ok & (cx >= 0) & (cx < resolution) & (cy >= 0) & (cy < resolution)
    xi = jnp.clip(cx, 0, resolution - 1).astype(jnp.int32)
    yi = jnp.clip(cy, 0, resolution - 1).astype(jnp.int32)
    return jnp.where(on, (view * resolution + yi) * resolution + xi, -1)


#: pairs per block of :func:`block_layout` (every block holds pairs of one VPL)
BLOCK = 128


def num_blocks(pairs: int, views: int) -> int:
    """A static block count that holds ``pairs`` pairs of ``views`` views (each view's last
    block partly empty): :func:`bucket` of pairs / BLOCK + views."""
    return bucket(-(-int(pairs) // BLOCK) + int(views))


@functools.partial(jax.jit, static_argnames=("blocks",))
def block_layout(node_buf, offsets, count, blocks: int):
    """The cut's pairs in ``blocks`` blocks of :data:`BLOCK` pairs of one view each, so a
    VPL's frame is read once per block and broadcast over its pairs instead of gathered per
    pair. ``node_buf`` (E,): the nodes of the pairs sorted by view (a buffer the cut's pairs are
    a prefix of; rows past them are not read), ``offsets`` (K+1,), ``count`` (K,) per view.
    Returns the view of each block (blocks,) int32 (-1: unused) and the node of each slot
    (blocks, BLOCK) int32 (-1: empty). Within a view the pairs keep their order."""
    k = count.shape[0]
    per = (count + BLOCK - 1) // BLOCK
    start = jnp.cumsum(per) - per
    bid = jnp.arange(blocks, dtype=jnp.int32)
    # each view marks its first block; views without pairs share the next one's start (the
    # max keeps the view that has blocks there)
    marks = jnp.zeros(blocks, jnp.int32).at[start].max(jnp.arange(k, dtype=jnp.int32),
                                                        mode="drop")
    view = jax.lax.cummax(marks)
    used = bid < jnp.sum(per)
    lane = (bid - start[view])[:, None] * BLOCK + jnp.arange(BLOCK, dtype=jnp.int32)[None]
    full = used[:, None] & (lane < count[view][:, None])
    node = node_buf[jnp.where(full, offsets[view][:, None] + lane, 0)]
    return jnp.where(used, view, -1), jnp.where(full, node, -1)


def _block_inputs(nodes, vpls, view, node):
    """The pass-1 inputs of blocks: the VPL frame per block (blocks, 1) (one row gather per
    block, broadcast over its pairs) and each slot's disc (blocks, BLOCK) (scalar gathers)."""
    vr = vpls[jnp.maximum(view, 0)]
    p, n, t, b = ([vr[:, 3 * k + j, None] for j in range(3)] for k in range(4))
    nd = jnp.maximum(node, 0)
    return (p, n, t, b, [nodes[nd, j] for j in range(3)], [nodes[nd, 3 + j] for j in range(3)],
            nodes[nd, 6])


@functools.partial(jax.jit, static_argnames=("num", "resolution"))
def splat_centres(nodes, vpls, view, node, num: int, resolution: int):
    """Pass 1 over the blocks of :func:`block_layout` (view (B,), node (B, BLOCK)): each node
    within a texel min-ed into the texel of its projected centre (flat maps (num R R,)),
    texels written per map (num,), which slots need a footprint (B, BLOCK) bool and how many."""
    ok = node >= 0
    # a node within a texel: one splat, the texel of its projected centre, written only where
    # that texel's centre ray hits the node's disc, at the hit's distance (a node that spills
    # over its texel's centre would shadow what lies behind it)
    cx, cy, depth, hit, big = _pass1(*_block_inputs(nodes, vpls, view, node), resolution)
    big = ok & big
    idx = _texel_index(cx, cy, view[:, None], ok & ~big & hit, resolution)
    size = num * resolution * resolution
    zbuf = scatter_min(jnp.full((size,), jnp.inf, jnp.float32),
                       jnp.where(idx < 0, size, idx).reshape(-1), depth.reshape(-1))
    written = jnp.sum((idx >= 0).astype(jnp.int32), axis=1)
    per_map = jax.ops.segment_sum(written, jnp.where(view >= 0, view, num), num + 1,
                                  indices_are_sorted=True)[:num]
    return zbuf, per_map, big, jnp.sum(big)


@functools.partial(jax.jit, static_argnames=("resolution", "capacity"), donate_argnums=(4, 5))
def splat_footprints(nodes, vpls, view, node, zbuf, per_map, big, resolution: int,
                      capacity: int):
    """Pass 2: the footprint slots (``big``, (B, BLOCK)) compacted into ``capacity`` rows in
    slot order, the (2K+1)^2 texel centres around each node's, min-ed into ``zbuf``
    (donated) where their rays hit the node's disc. Returns raw maps (num, R, R), texels
    written per map (num,) (``per_map`` donated), overflow."""
    rows, num = big.size, per_map.shape[0]
    sel = jnp.nonzero(big.reshape(-1), size=capacity, fill_value=rows)[0]
    live = sel < rows
    sel = jnp.minimum(sel, rows - 1)
    v = jnp.maximum(view[sel // BLOCK], 0)
    nd = jnp.maximum(node.reshape(-1)[sel], 0)
    p, n, t, b = ([vpls[v, 3 * k + j, None] for j in range(3)] for k in range(4))
    c = [nodes[nd, j, None] for j in range(3)]
    dn = [nodes[nd, 3 + j, None] for j in range(3)]
    r = nodes[nd, 6, None]
    # the projected centre (project's operations), then the stamp's texel centres around it
    w = [c[j] - p[j] for j in range(3)]
    d = jnp.sqrt(_vdot(w, w))
    inv = 1.0 / jnp.maximum(d, 1e-30)
    lx, ly, lz = _vdot(w, t) * inv, _vdot(w, b) * inv, _vdot(w, n) * inv
    s = 1.0 / (1.0 + jnp.maximum(lz, 0.0))
    half = 0.5 * resolution
    px, py = (lx * s + 1.0) * half, (1.0 - ly * s) * half
    stamp = jnp.asarray(_STAMP, px.dtype)
    fx = (jnp.floor(px) + 0.5) + stamp[None, :, 0]
    fy = (jnp.floor(py) + 0.5) + stamp[None, :, 1]
    fdepth, _ = _ray_disc(fx, fy, p, n, t, b, c, dn, r, resolution)
    # misses carry +inf (a min with +inf writes nothing), so the texel index needs no hit test
    idx = _texel_index(fx, fy, v[:, None], live[:, None], resolution)
    size = zbuf.shape[0]
    zbuf = scatter_min(zbuf, jnp.where(idx < 0, size, idx).reshape(-1), fdepth.reshape(-1))
    written = (idx >= 0) & (fdepth < jnp.inf)
    per_map = per_map + jax.ops.segment_sum(jnp.sum(written, axis=1, dtype=jnp.int32),
                                            jnp.where(live, v, num), num + 1,
                                            indices_are_sorted=True)[:num]
    rr = resolution
    return zbuf.reshape(num, rr, rr), per_map, jnp.sum(big) > capacity


@functools.partial(jax.jit, static_argnames=("budget", "resolution"))
def splat_uniform(points, vpl_p, vpl_n, key, budget: int, resolution: int):
    num = vpl_p.shape[0]
    idx = jax.random.randint(key, (num, budget), 0, points.shape[0])
    t, b = frame(vpl_n)
    xy, d, lz, _ = project(points[idx], vpl_p[:, None], vpl_n[:, None], t[:, None], b[:, None],
                           resolution)
    maps = jnp.where(lz > 0, jnp.arange(num)[:, None], -1).reshape(-1)
    pts = xy.reshape(-1, 2)
    on = (maps >= 0) & jnp.all((pts >= 0) & (pts < resolution), axis=-1)
    raw = splat_points(pts, d.reshape(-1), jnp.where(on, maps, -1), num, resolution)
    return raw, jnp.sum(on.reshape(num, budget), axis=1)
