"""Imperfect shadow maps (ISMs): one small paraboloid depth map per VPL, splatted from points.

Two point sets (see docs/gi.md):

- ``points="cut"`` (ManyLoDs): the VPLs' level-of-detail cuts through the surfel tree
  (``lod.Views`` of kind ``"hemisphere"`` at the VPLs, resolution R, one ``lod.cut`` for all
  VPLs), one splat per cut node at its **representative surfel** (the middle surfel of the
  node's Morton range: a point on the surface, where the bounding-sphere centre of a node that
  spans a corner floats in front of both walls and shadows what it should not). A node within
  a texel writes the one texel of its projected centre, where that texel's centre ray hits
  the node's disc (its representative point, its mean normal, its radius), at the hit's
  distance: one disc test per (VPL, node) pair. A node whose projected radius
  ``asin(r / d) / pixel_angle`` exceeds one texel splats a **footprint**: every texel whose
  ray hits the node's disc (its representative point, its mean normal, its radius; at most
  :data:`MAX_FOOTPRINT` texels from the projected centre), at the hit's distance. Footprints
  are compacted into a list of ``footprint_capacity`` nodes: the JAX-MD
  contract, as in ``lod.cut`` (overflow is flagged, the host retries with a larger capacity;
  ``strict=False`` returns the maps without the footprints that did not fit, flagged
  ``overflow=True``; ``retry=False`` raises :class:`~jaxrtg.CapacityError`).
- ``points="uniform"`` (the original ISM): a fixed random subset of ``budget`` surfels per VPL
  (default: the cut's mean points per map, the same total budget), each splatted as one texel.

Depth is the distance from the VPL (``rtg.raster.splat_points``: the nearest wins). Pull-push
(:func:`pull_push`) then fills the holes. The splat kernels are
:mod:`jaxrtg.gi.node_splat`'s; this module is the host side (cuts, capacities, retries, stats).
"""

from __future__ import annotations

import dataclasses
import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg import lod
from jaxrtg.errors import CapacityError, InputError
from jaxrtg.gi.node_splat import (MAX_FOOTPRINT, block_layout, bucket, node_tables, num_blocks,
                                  representatives, splat_centres, splat_footprints, splat_uniform)
from jaxrtg.gi.rsm import VPLs

__all__ = ["ISM", "ism", "pull_push", "MAX_FOOTPRINT", "POINT_SETS", "TAU", "hemisphere_views"]

#: the default cut threshold: ``lod.Views`` of kind "hemisphere" measure nodes in the rim's
#: pixel angle (2 / R), half the map centre's (4 / R), so tau = 2 emits nodes of at most one
#: centre texel; against tau = 1 it splats ~2.7x fewer nodes with the same agreement with exact
#: visibility (docs/gi.md)
TAU = 2.0
POINT_SETS = ("cut", "uniform")

@dataclasses.dataclass(frozen=True)
class ISM:
    """Imperfect shadow maps of N VPLs.

    Attributes:
        depth: (N, R, R) float32 distance from each VPL (scene units) after pull-push (when
            asked), +inf where still empty.
        raw: (N, R, R) float32 the splats alone (before pull-push).
        points: ``"cut"`` or ``"uniform"``.
        cut: the ``lod.Cut`` used (``points="cut"``), else None; hand it to ``lod.update`` next
            frame (it is consumed there).
        stats: host values: ``points_per_map`` (N,) int64 texels written per map (splats and
            footprint texels that landed on the map), ``splats`` (points splatted),
            ``footprints`` (nodes splatted as discs), ``footprint_capacity``, ``overflow``,
            ``retries``, ``budget`` (uniform points per map), ``empty_before`` /
            ``empty_after`` (fraction of the texels on the hemisphere's disc that are empty
            before / after pull-push), ``ms`` (cut,
            splat, pull_push milliseconds).
    """

    depth: jax.Array
    raw: jax.Array
    points: str
    cut: object
    stats: dict

    @property
    def resolution(self) -> int:
        return int(self.depth.shape[-1])


def hemisphere_views(vpls: VPLs, resolution: int) -> lod.Views:
    """The ``lod.Views`` of ``vpls``: hemispheres about their normals, R x R maps
    (R = ``resolution``)."""
    return lod.Views(np.asarray(vpls.position, np.float64), np.asarray(vpls.normal, np.float64),
                     int(resolution), kind="hemisphere")


@jax.jit
def pull_push(depth):
    """Fill the empty (+inf) texels of depth maps (N, R, R), R a power of two.

    Pull: each coarser level (R/2, ..., 1) holds the mean of its valid children (a texel is
    valid when any child is). Push: from the coarsest level down, every empty texel takes its
    parent's value. Texels that held a splat keep it; a map stays empty only where it is
    wholly empty.
    """
    levels = [depth]
    while levels[-1].shape[-1] > 1:
        d = levels[-1]
        n, r = d.shape[0], d.shape[-1] // 2
        blocks = d.reshape(n, r, 2, r, 2)
        valid = jnp.isfinite(blocks)
        total = jnp.sum(jnp.where(valid, blocks, 0.0), axis=(2, 4))
        count = jnp.sum(valid, axis=(2, 4))
        levels.append(jnp.where(count > 0, total / jnp.maximum(count, 1), jnp.inf))
    filled = levels[-1]
    for d in levels[-2::-1]:
        up = jnp.repeat(jnp.repeat(filled, 2, axis=1), 2, axis=2)
        filled = jnp.where(jnp.isfinite(d), d, up)
    return filled


_fill = pull_push  # (``ism``'s keyword ``pull_push`` shadows the function's name there)


def guess_capacity(tree, views, tau) -> int:
    """A cut capacity for many views from a probe cut of 16 of them (1.5x their mean pairs
    per view, rounded up to a power of two), so the first cut of a frame seldom retries (each
    retry recompiles and reruns a cut whose buffers are sized for all views)."""
    k = views.num_views
    if k <= 64:
        return None
    probe = lod.cut(tree, views.take(np.linspace(0, k - 1, 16).astype(int)), tau)
    need = 1.5 * max(probe.stats["required_capacity"], len(probe)) / 16 * k
    # a power of two: capacities are static shapes, so frames of similar cuts share one compile
    return 1 << int(math.ceil(math.log2(max(need, 1.0))))


def _disc(resolution: int) -> np.ndarray:
    """(R, R) bool: texels whose centre lies on the paraboloid's unit disc (the others see
    nothing: empty-texel fractions count the disc only)."""
    c = (np.arange(resolution) + 0.5) / resolution * 2 - 1
    return c[None, :] ** 2 + c[:, None] ** 2 <= 1


def _check(vpls, resolution, points, tau, budget):
    if not isinstance(vpls, VPLs):
        raise InputError(f"ism needs jaxrtg.gi.VPLs, got {type(vpls).__name__}")
    if isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer)) \
            or resolution < 2 or resolution & (resolution - 1):
        raise InputError(f"ISM resolution must be a power of two >= 2 (pull-push halves it), "
                         f"got {resolution!r}")
    if points not in POINT_SETS:
        raise InputError(f"points must be one of {POINT_SETS}, got {points!r}")
    if not (isinstance(tau, (int, float, np.floating)) and math.isfinite(tau) and tau > 0):
        raise InputError(f"tau must be a finite number > 0, got {tau!r}")
    if budget is not None and (isinstance(budget, bool) or not isinstance(budget, (int, np.integer))
                               or budget < 1):
        raise InputError(f"budget must be None or an integer >= 1, got {budget!r}")


def _ms(t0: float) -> float:
    return round((time.perf_counter() - t0) * 1e3, 3)


def ism(tree, vpls: VPLs, resolution: int, *, points: str = "cut", tau: float = TAU,
        budget: int | None = None, pull_push: bool = True, seed: int = 0, cut=None,
        capacity: int | None = None, footprint_capacity: int | None = None,
        strict: bool = True, retry: bool = True) -> ISM:
    """Imperfect shadow maps of ``vpls`` from the surfel ``tree`` (see the module docstring).

    Args:
        tree: ``jaxrtg.lod.Tree`` over the scene's surfels (:func:`~jaxrtg.gi.surfel_tree`).
        vpls: :class:`~jaxrtg.gi.VPLs` (N).
        resolution: R, texels per side, a power of two (16, 32, 64 in the tests).
        points: ``"cut"`` or ``"uniform"``.
        tau: the cut threshold (nodes of at most tau pixels are emitted; default :data:`TAU`).
        budget: uniform points per map; default the cut's mean (the cut is then computed to
            size it).
        pull_push: fill holes (:func:`pull_push`).
        seed: the uniform subsets' random seed.
        cut: a ``lod.Cut`` of these VPLs' :func:`hemisphere_views` (e.g. from ``lod.update``),
            instead of a fresh ``lod.cut``.
        capacity: the cut's capacity (``lod.cut``).
        footprint_capacity, strict, retry: the footprint list's capacity contract (default:
            the footprint count of the splat's first pass, so it never overflows; a retry
            sizes it from the overflowed count, at least 2x).

    Returns:
        :class:`ISM`.
    """
    _check(vpls, resolution, points, tau, budget)
    num = len(vpls)
    ms = {}
    stats = dict(overflow=False, retries=0, footprints=0, footprint_capacity=0, budget=None)
    the_cut = cut
    if points == "cut" or budget is None:
        t0 = time.perf_counter()
        if the_cut is None:
            views = hemisphere_views(vpls, resolution)
            cap = capacity or guess_capacity(tree, views, tau)
            the_cut = lod.cut(tree, views, tau, capacity=cap)
        if the_cut.overflow:
            stats["overflow"] = True
        ms["cut"] = _ms(t0)
    t0 = time.perf_counter()
    if points == "cut":
        pairs = len(the_cut)
        if the_cut.state is not None:
            # the capacity-sized buffer the pairs are a prefix of: a static shape, no copy
            node_buf = the_cut.state.lists.node
        else:  # (a multi-device cut's exact-length arrays, padded to a bucket on the host)
            node_buf = np.zeros(bucket(pairs), np.int32)
            node_buf[:pairs] = np.asarray(the_cut.node)
        view, node = block_layout(node_buf, the_cut.offsets, the_cut.count,
                                  blocks=num_blocks(pairs, num))
        nodes, vtab = node_tables(tree.center, tree.radius, tree.normal,
                              jnp.asarray(representatives(tree)), jnp.asarray(tree.left < 0),
                              vpls.position, vpls.normal)
        pair = (nodes, vtab, view, node)
        count = None
        cap = footprint_capacity
        while True:
            # pass 1 counts the footprint nodes; by default the list holds them all (a retry
            # reruns pass 1: pass 2 consumes its buffers)
            zbuf, per_map, big, n_big = splat_centres(*pair, num=num, resolution=int(resolution))
            count = int(n_big) if count is None else count
            cap = cap or bucket(count)
            raw, per_map, over = splat_footprints(*pair, zbuf, per_map, big,
                                                   resolution=int(resolution),
                                                   capacity=int(cap))
            over = bool(over)
            if not over or not strict:
                break
            if not retry:
                raise CapacityError(f"ISM footprints need {count} > footprint_capacity={cap}; "
                                    "pass a larger footprint_capacity or retry=True")
            cap = bucket(max(2 * cap, count))
            stats["retries"] += 1
        stats.update(splats=pairs, footprints=count, footprint_capacity=cap,
                     overflow=stats["overflow"] or over)
    else:
        b = int(budget) if budget is not None else max(1, round(len(the_cut) / num))
        leaves = jnp.asarray(np.flatnonzero(tree.left < 0), jnp.int32)
        raw, per_map = splat_uniform(tree.center[leaves], vpls.position, vpls.normal,
                                      jax.random.key(int(seed)), budget=b,
                                      resolution=int(resolution))
        stats.update(splats=num * b, budget=b)
        if cut is None:
            the_cut = None
    raw = jax.block_until_ready(raw)
    ms["splat"] = _ms(t0)
    t0 = time.perf_counter()
    depth = jax.block_until_ready(_fill(raw)) if pull_push else raw
    ms["pull_push"] = _ms(t0) if pull_push else 0.0
    disc = jnp.asarray(_disc(int(resolution)))
    frac = lambda a: jnp.sum(jnp.isinf(a) & disc) / (disc.sum() * num)  # noqa: E731
    empty = jax.device_get([frac(raw), frac(depth), per_map])
    stats.update(empty_before=float(empty[0]), empty_after=float(empty[1]),
                 points_per_map=np.asarray(empty[2], np.int64), ms=ms)
    return ISM(depth, raw, points, the_cut, stats)
