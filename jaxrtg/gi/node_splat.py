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


def _node_discs(nodes, vpls, view, node):
    """Per (VPL, node) pair: the VPL's frame (p, n, t, b) and the node's disc (centre, unit
    normal, radius), each (..., 3) or (...), from the row tables of :func:`node_tables`."""
    nd = nodes[node]
    vr = vpls[jnp.maximum(view, 0)]
    return (vr[..., 0:3], vr[..., 3:6], vr[..., 6:9], vr[..., 9:12], nd[..., 0:3], nd[..., 3:6],
            nd[..., 6])


def _vdot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _pass1_pairs(nodes, vpls, view, node, resolution: int):
    """Pass 1's arithmetic, one (VPL, node) pair per element, on vectors held as three
    arrays: XLA:CPU fuses scalar gathers ``table[i, k]`` into the loop that uses them, where
    a gather of whole rows (or a stack of columns) runs as separate, ~10x slower loops. The
    same operations in the same order as :func:`~jaxrtg.gi.paraboloid.project`,
    :func:`~jaxrtg.gi.paraboloid.unproject` and :func:`disc_hits` (bit-identical results).
    Returns the texel centre (cx, cy), the hit depth (+inf on a miss), whether it hit, and
    whether the node needs a footprint (projected radius > one texel)."""
    v = jnp.maximum(view, 0)
    p, n, t, b = ([vpls[v, 3 * k + j] for j in range(3)] for k in range(4))
    c = [nodes[node, j] for j in range(3)]
    dn = [nodes[node, 3 + j] for j in range(3)]
    r = nodes[node, 6]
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
    ux, uy = 2.0 * cx / resolution - 1.0, 1.0 - 2.0 * cy / resolution
    u2 = ux * ux + uy * uy
    uz = (1.0 - u2) / (1.0 + u2)
    su = 1.0 + uz
    ray = [(ux * su) * t[j] + (uy * su) * b[j] + uz * n[j] for j in range(3)]
    denom = _vdot(ray, dn)
    hit = _vdot([c[j] - p[j] for j in range(3)], dn) / jnp.where(denom == 0, 1e-30, denom)
    off = [p[j] + hit * ray[j] - c[j] for j in range(3)]
    inside = (u2 <= 1.0) & (hit > 0) & (_vdot(off, off) <= r * r)
    return cx, cy, jnp.where(inside, hit, jnp.inf), inside, big


def _texel_index(cx, cy, view, ok, resolution: int):
    """Flat (map, row, column) index of texel centres (cx, cy) (...) of maps ``view`` (...),
    where ``ok``; -1 elsewhere and off the map."""
    on = ok & (cx >= 0) & (cx < resolution) & (cy >= 0) & (cy < resolution)
    xi = jnp.clip(cx, 0, resolution - 1).astype(jnp.int32)
    yi = jnp.clip(cy, 0, resolution - 1).astype(jnp.int32)
    return jnp.where(on, (view * resolution + yi) * resolution + xi, -1)


@functools.partial(jax.jit, static_argnames=("num", "resolution"))
def splat_centres(nodes, vpls, view, node, num: int, resolution: int):
    """Pass 1 over the pairs (P,): each node within a texel min-ed into the texel of its
    projected centre (flat maps (num R R,)), texels written per map (num,), which pairs need
    a footprint (P,) bool and how many."""
    ok = view >= 0
    # a node within a texel: one splat, the texel of its projected centre, written only where
    # that texel's centre ray hits the node's disc, at the hit's distance (a node that spills
    # over its texel's centre would shadow what lies behind it)
    cx, cy, depth, hit, big = _pass1_pairs(nodes, vpls, view, node, resolution)
    big = ok & big
    idx = _texel_index(cx, cy, view, ok & ~big & hit, resolution)
    size = num * resolution * resolution
    zbuf = scatter_min(jnp.full((size,), jnp.inf, jnp.float32), jnp.where(idx < 0, size, idx),
                       depth)
    per_map = jax.ops.segment_sum((idx >= 0).astype(jnp.int32), jnp.where(ok, view, num),
                                  num + 1, indices_are_sorted=True)[:num]
    return zbuf, per_map, big, jnp.sum(big)


@functools.partial(jax.jit, static_argnames=("resolution", "capacity"), donate_argnums=(4, 5))
def splat_footprints(nodes, vpls, view, node, zbuf, per_map, big, resolution: int,
                      capacity: int):
    """Pass 2: the footprint pairs compacted into ``capacity`` rows, the (2K+1)^2 texel
    centres around each node's, min-ed into ``zbuf`` (donated) where their rays hit the
    node's disc. Returns raw maps (num, R, R), texels written per map (num,) (``per_map``
    donated), overflow."""
    rows, num = view.shape[0], per_map.shape[0]
    sel = jnp.nonzero(big, size=capacity, fill_value=rows)[0]
    live = sel < rows
    sel = jnp.minimum(sel, rows - 1)
    v = view[sel]
    disc = _node_discs(nodes, vpls, v, node[sel])
    xy, *_ = project(disc[4], *disc[:4], resolution)
    far = (jnp.floor(xy) + 0.5)[:, None, :] + jnp.asarray(_STAMP, xy.dtype)[None]
    fhit, fdepth = disc_hits(far, *(a[:, None] for a in disc), resolution)
    idx = _texel_index(far[..., 0], far[..., 1], v[:, None], live[:, None] & fhit, resolution)
    size = zbuf.shape[0]
    zbuf = scatter_min(zbuf, jnp.where(idx < 0, size, idx).reshape(-1), fdepth.reshape(-1))
    per_map = per_map + jax.ops.segment_sum(jnp.sum(idx >= 0, axis=1, dtype=jnp.int32),
                                            jnp.where(live, v, num), num + 1,
                                            indices_are_sorted=True)[:num]
    r = resolution
    return zbuf.reshape(num, r, r), per_map, jnp.sum(big) > capacity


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
