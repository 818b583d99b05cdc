"""Micro-rendering (Ritschel et al. 2009) of surfel-tree cuts: one tiny radiance buffer per
receiver, and the irradiance it sees.

Each receiver x with unit normal n gets a hemisphere view about n (a paraboloid map of R x R
texels, :mod:`jaxrtg.gi.paraboloid`, the geometry of part 1's ISMs); all receivers' ManyLoDs cuts
come from one ``lod.cut`` call (``lod.Views`` of kind "hemisphere", the ISMs' views). Every cut
node is splatted into its receiver's buffer with z-buffering (the nearest wins,
``raster.splat_points`` with the winner's id), carrying the node's area-weighted mean radiance
(:func:`~jaxrtg.gi.radiance.node_radiance`):

- a node within a texel (projected radius <= 1 texel) writes the texel of its projected
  centre (its representative surfel, as the ISMs) where that texel's centre ray hits the
  node's disc, at the hit's distance (part 1's rule: writing the texel unconditionally dilates
  every silhouette by up to a texel, which doubled the irradiance from the tall block's bright
  top at the ceiling);
- a larger node (leaves near the receiver) writes every texel of the map whose centre ray hits
  its disc (part 1's footprint test, :func:`~jaxrtg.gi.node_splat.disc_hits`, on all R^2 texels instead of the
  ISMs' 5 x 5 stamp: next to an edge a wall's leaves cover half the hemisphere), so a disc seen
  edge-on covers few texels and a near one many;
- with directional node radiance ((N, 6, C + 1), :func:`~jaxrtg.gi.radiance.directional_node_radiance`)
  an inner node is a disc facing the receiver whose area is the node's projected area towards
  it (the ambient-cube area sums) and shows the radiance its surfels send that way; leaves
  keep their own disc (docs/gi.md, part 2);
- nodes that face away from the receiver (``n_node · (x - c) < -1e-3 |x - c|``) occlude with
  radiance 0 (a back face sends no light to x); nodes in x's own plane (``|n_node · (x - c)|
  <= 1e-3 |x - c|``, which would sit on the map's rim) are left out.

Texels no node reached (holes between splats) take the mean of their covered 8-neighbours when
at least 5 are covered, three passes (holes up to ~5 x 5 texels fill from their corners in; the
straight edge of an open region, such as the Cornell box's missing front wall, has 3 covered
neighbours and stays black). Irradiance is then

    E(x) = sum_texels L_texel · w_texel,     w_texel = integral over the texel of cos(theta) d omega

with the paraboloid's ``d omega = 4 / (1 + |m|^2)^2 dm`` and ``cos theta = (1 - |m|^2) / (1 +
|m|^2)``, integrated on a 16 x 16 grid of sub-texel points clipped to the unit disc and scaled so
the weights sum to exactly pi (:func:`texel_weights`): a buffer of uniform radiance B gives
E = pi B.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg import lod
from jaxrtg.errors import InputError
from jaxrtg.gi.ism import guess_capacity
from jaxrtg.gi.node_splat import bucket, disc_hits, representatives
from jaxrtg.gi.paraboloid import dot, frame, pixel_angle, project
from jaxrtg.gi.radiance import AXES, radiance_towards
from jaxrtg.raster import splat_points

__all__ = ["texel_weights", "receiver_views", "micro_irradiance", "CHUNK"]

#: receivers per splat call (memory: their cut pairs and R x R x 3 buffers)
CHUNK = 1024
_SUB = 16
#: leaves' disc radius over sqrt(area / pi) in micro-buffers: discs of 4x a surfel's area
#: cover a wall (Poisson overlap leaves e^-4 ~ 2 % of it open, stratified surfels less), where
#: the ISMs' sqrt(2) left holes next to every edge (a receiver closer to a wall than the
#: surfel spacing sees that wall's few nearest leaves over half its hemisphere)
LEAF_INFLATION = 2.0
_MIN_NEIGHBOURS = 5
_FILL_PASSES = 3


def texel_weights(resolution: int) -> np.ndarray:
    """(R, R) float64 cosine-weighted solid angle of each paraboloid texel (steradians), the
    part of the texel on the unit disc only, normalized to sum to pi (the unnormalized sum is
    within 0.1 % of pi at R >= 8)."""
    r = int(resolution)
    u = (np.arange(r * _SUB) + 0.5) / (r * _SUB) * 2 - 1
    mx, my = np.meshgrid(u, -u)
    m2 = mx * mx + my * my
    f = np.where(m2 <= 1, 4.0 / (1 + m2) ** 2 * (1 - m2) / (1 + m2), 0.0) * (2.0 / (r * _SUB)) ** 2
    w = f.reshape(r, _SUB, r, _SUB).sum(axis=(1, 3))
    return w * (math.pi / w.sum())


def receiver_views(points, normals, resolution: int) -> lod.Views:
    """Hemisphere ``lod.Views`` (R x R paraboloid maps) at receivers (K, 3) about their unit
    normals (K, 3)."""
    return lod.Views(np.asarray(points, np.float64), np.asarray(normals, np.float64),
                     int(resolution), kind="hemisphere")


def _node_discs(center, radius, normal, rep, leaf, view, node, rec_p, rec_n,
                inflation: float = LEAF_INFLATION):
    """Per (receiver, node) pair: the receiver's frame (p, n, t, b) and the node's disc
    (centre, unit normal, radius; leaves' radius times ``inflation``), each (P, 3) or (P,)."""
    v = jnp.maximum(view, 0)
    c = center[rep[node]]
    r = jnp.where(leaf[node], inflation, 1.0) * radius[node]
    dn = normal[node]
    dn = dn / jnp.maximum(jnp.sqrt(dot(dn, dn)), 1e-30)[:, None]
    p, n = rec_p[v], rec_n[v]
    t, b = frame(n)
    return p, n, t, b, c, dn, r


def _footprint_splats(center, radius, normal, rep, leaf, view, node, rec_p, rec_n, big, texels,
                      resolution: int, capacity: int, inflation: float = LEAF_INFLATION):
    """The footprint nodes (``big`` (P,) bool of the pairs (view, node) (P,)) compacted into
    ``capacity`` rows, each tested against every texel centre ``texels`` (S, 2) of its map and
    kept where the centre ray hits the node's disc (traced inside a jit). Returns texel centres
    (C S, 2), hit distances (C S,), maps (C S,) (-1: nothing written), the pair row of each
    (C S,) and whether the list overflowed."""
    rows = view.shape[0]
    sel = jnp.nonzero(big, size=capacity, fill_value=rows)[0]
    live = sel < rows
    sel = jnp.minimum(sel, rows - 1)
    disc = _node_discs(center, radius, normal, rep, leaf, view[sel], node[sel], rec_p, rec_n,
                       inflation)
    far = jnp.broadcast_to(jnp.asarray(texels, jnp.float32)[None], (capacity,) + texels.shape)
    fhit, fdepth = disc_hits(far, *(a[:, None] for a in disc), resolution)
    stamp_map = jnp.where(live[:, None] & fhit, view[sel][:, None], -1)
    row = jnp.broadcast_to(sel[:, None], stamp_map.shape)
    return (far.reshape(-1, 2), fdepth.reshape(-1), stamp_map.reshape(-1), row.reshape(-1),
            jnp.sum(big) > capacity)


@functools.partial(jax.jit, static_argnames=("num", "resolution", "capacity"))
def _micro(center, radius, normal, rep, leaf, node_l, view, node, rec_p, rec_n, weights,
           num: int, resolution: int, capacity: int):
    r = resolution
    ok = view >= 0
    p, n, t, b, c, dn, rad = _node_discs(center, radius, normal, rep, leaf, view, node, rec_p,
                                         rec_n, LEAF_INFLATION)
    xy, d, lz, m2 = project(c, p, n, t, b, r)
    if node_l.ndim == 3:
        # an inner node as a disc facing the receiver whose area is the node's projected area
        # towards it (the ambient-cube area sums): a node straddling a bright top and a side
        # covers the solid angle its surfels do, not that of its tilted mean-normal disc
        inner = ~leaf[node]
        w = (p - c) / jnp.maximum(d, 1e-30)[:, None]
        area = jnp.einsum("pk,pk->p", jnp.maximum(w @ jnp.asarray(AXES).T, 0.0),
                          node_l[node, :, -1])
        dn = jnp.where(inner[:, None], w, dn)
        rad = jnp.where(inner, jnp.sqrt(area / math.pi), rad)
    side = dot(dn, p - c)
    front = side > 1e-3 * d
    seen = ok & (front | (side < -1e-3 * d))     # in the receiver's plane: left out
    rp = jnp.arcsin(jnp.minimum(rad / jnp.maximum(d, 1e-30), 1.0)) / pixel_angle(m2, r)
    big = seen & (rp > 1.0)
    cell = jnp.floor(xy) + 0.5
    hit, hit_d = disc_hits(cell, p, n, t, b, c, dn, rad, r)
    small = seen & ~big & hit
    yy, xx = np.mgrid[0:r, 0:r]
    every = np.stack([xx, yy], -1).reshape(-1, 2) + 0.5
    fxy, fd, fmap, frow, over = _footprint_splats(center, radius, normal, rep, leaf, view, node,
                                                  rec_p, rec_n, big, np.asarray(every, np.float32),
                                                  r, capacity)
    pts = jnp.concatenate([cell, fxy])
    dep = jnp.concatenate([hit_d, fd])
    maps = jnp.concatenate([jnp.where(small, view, -1), fmap])
    row = jnp.concatenate([jnp.arange(view.shape[0]), frow])
    on = (maps >= 0) & jnp.all((pts >= 0) & (pts < r), axis=-1)
    _, ids = splat_points(pts, jnp.where(on, dep, jnp.inf), jnp.where(on, maps, -1), num, r,
                          return_ids=True)
    win = row[jnp.maximum(ids, 0)].reshape(-1)
    if node_l.ndim == 3:  # directional: what the node shows towards the receiver
        wdir = p[win] - c[win]
        wdir = wdir / jnp.maximum(jnp.sqrt(dot(wdir, wdir)), 1e-30)[:, None]
        src = radiance_towards(node_l, node[win], wdir)
    else:
        src = node_l[node[win]]
    # a back face occludes and sends nothing towards the receiver
    src = jnp.where(front[win][:, None], src, 0.0).reshape(num, r, r, -1)
    covered = ids >= 0
    radiance = jnp.where(covered[..., None], src, 0.0)
    # holes: the mean of the covered 8-neighbours where >= 5 of them are covered, repeated
    # (a 3 x 3 hole fills from its corners in); the straight edge of an open region (3 covered
    # neighbours) stays open
    filled = covered
    for _ in range(_FILL_PASSES):
        pc = jnp.pad(filled, ((0, 0), (1, 1), (1, 1)))
        pr = jnp.pad(radiance, ((0, 0), (1, 1), (1, 1), (0, 0)))
        cnt = jnp.zeros(covered.shape, jnp.int32)
        acc = jnp.zeros_like(radiance)
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                if dy or dx:
                    sl = (slice(None), slice(1 + dy, 1 + dy + r), slice(1 + dx, 1 + dx + r))
                    cnt = cnt + pc[sl]
                    acc = acc + pr[sl]
        fill = ~filled & (cnt >= _MIN_NEIGHBOURS)
        radiance = jnp.where(fill[..., None], acc / jnp.maximum(cnt, 1)[..., None], radiance)
        filled = filled | fill
    e = jnp.einsum("kyxc,yx->kc", radiance, weights)
    on_disc = weights > 0
    empty = jnp.stack([jnp.sum(~covered & on_disc, axis=(1, 2)),
                       jnp.sum(~filled & on_disc, axis=(1, 2))], axis=1)
    return e, radiance, jnp.sum(big), over, empty


def micro_irradiance(tree, node_l, points, normals, *, resolution: int = 16, tau: float = 1.0,
                     chunk: int = CHUNK, capacity: int | None = None, keep_buffers: bool = False,
                     cut=None) -> tuple[jax.Array, dict]:
    """Irradiance (K, 3) float32 at receivers from micro-buffers of the surfel tree's cuts.

    Args:
        tree: ``jaxrtg.lod.Tree`` over the scene's surfels.
        node_l: (N, 3) node radiance (:func:`~jaxrtg.gi.radiance.node_radiance`), or (N, 6, 4)
            directional node radiance (:func:`~jaxrtg.gi.radiance.directional_node_radiance`).
        points, normals: (K, 3) receiver positions and unit normals.
        resolution: R of the R x R paraboloid micro-buffers (a power of two >= 2).
        tau: the cut threshold in map pixels (``lod.cut``; lod measures hemisphere views in the
            rim's pixel angle 2 / R).
        chunk: receivers per splat call (bounds memory).
        capacity: the cut's capacity (default from a probe cut of 16 views).
        keep_buffers: also return the (K, R, R, 3) radiance buffers in ``stats["buffers"]``.
        cut: a ``lod.Cut`` of these receivers' :func:`receiver_views` (instead of a fresh one).

    Returns:
        ``(E, stats)``: E (K, 3) W / unit^2; stats ``pairs`` (cut nodes), ``footprints``,
        ``overflow``, ``empty_before`` / ``empty_after`` (fraction of the disc's texels empty
        before / after the hole fill), ``cut`` (the ``lod.Cut``).
    """
    r = int(resolution)
    if r < 2 or r & (r - 1):
        raise InputError(f"micro_resolution must be a power of two >= 2, got {resolution!r}")
    x = np.asarray(points, np.float32)
    nx = np.asarray(normals, np.float32)
    k = x.shape[0]
    the_cut = cut
    if the_cut is None:
        views = receiver_views(x, nx, r)
        the_cut = lod.cut(tree, views, tau, capacity=capacity or guess_capacity(tree, views, tau))
    offsets = np.asarray(the_cut.offsets)
    cview, cnode = np.asarray(the_cut.view), np.asarray(the_cut.node)
    args = (tree.center, tree.radius, tree.normal, jnp.asarray(representatives(tree)),
            jnp.asarray(np.asarray(tree.left) < 0), jnp.asarray(node_l, jnp.float32))
    weights = texel_weights(r)
    w = jnp.asarray(weights, jnp.float32)
    out, bufs = [], []
    stats = dict(pairs=len(the_cut), footprints=0, overflow=bool(the_cut.overflow), cut=the_cut)
    empty = np.zeros(2)
    for k0 in range(0, k, chunk):
        k1 = min(k, k0 + chunk)
        lo, hi = int(offsets[k0]), int(offsets[k1])
        size = bucket(hi - lo)
        view = np.full(size, -1, np.int32)
        node = np.zeros(size, np.int32)
        view[:hi - lo] = cview[lo:hi] - k0
        node[:hi - lo] = cnode[lo:hi]
        num = chunk if k > chunk else k
        pad = np.zeros((num, 3), np.float32)
        pad[:, 2] = 1.0
        rp, rn = pad.copy(), pad.copy()
        rp[:k1 - k0], rn[:k1 - k0] = x[k0:k1], nx[k0:k1]
        cap = size // 4
        while True:
            e, buf, nbig, over, emp = _micro(*args, jnp.asarray(view), jnp.asarray(node),
                                             jnp.asarray(rp), jnp.asarray(rn), w, num=num,
                                             resolution=r, capacity=cap)
            if not bool(over):
                break
            cap = bucket(max(2 * cap, int(nbig)))  # too many footprints: retry, never drop
        stats["footprints"] += int(nbig)
        empty += np.asarray(jax.device_get(emp), np.float64)[:k1 - k0].sum(axis=0)
        out.append(e[:k1 - k0])
        if keep_buffers:
            bufs.append(buf[:k1 - k0])
    disc = float((weights > 0).sum()) * k
    stats.update(empty_before=float(empty[0] / disc), empty_after=float(empty[1] / disc))
    if keep_buffers:
        stats["buffers"] = jnp.concatenate(bufs)
    return jnp.concatenate(out), stats
