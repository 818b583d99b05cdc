"""``cut``: many-view level-of-detail cuts, the host side (capacity, retry, devices)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.buffers import Pool
from jaxrtg.compile_room import CompileRoom
from jaxrtg.errors import CapacityError, InputError
from jaxrtg.lod.criterion import check_tau, sin_half_angle, tree_arrays
from jaxrtg.lod.engine import MIN_CHUNK, Config, bfs, place, roots, workspace
from jaxrtg.lod.expansion import expansion_arrays
from jaxrtg.lod.views import Views

__all__ = ["Cut", "Pairs", "cut"]

CHUNK = 1 << 15
MULTIPLIER = 1.5


@dataclass(frozen=True)
class Pairs:
    """(view, node) pairs sorted by view: ``view``, ``node`` (P,) int32, ``offsets`` (K+1,),
    ``count`` (K,); the pairs of view k are ``node[offsets[k]:offsets[k+1]]``."""

    view: jax.Array
    node: jax.Array
    offsets: jax.Array
    count: jax.Array

    def __len__(self) -> int:
        return int(self.view.shape[0])


@dataclass(frozen=True)
class Cut:
    """One level-of-detail cut per view, as a flat list of (view, node) pairs sorted by view.

    Fields: ``view``, ``node`` (P,) int32 emitted pairs (within a view in traversal order);
    ``offsets`` (K+1,) and ``count`` (K,) per view; ``culled``: :class:`Pairs` of culled nodes,
    kept as markers for incremental updates; ``overflow``: True when a buffer was too small and
    this is a valid coarser cut (the cut so far plus the pending frontier, emitted as is);
    ``stats``: tests (the (view, node) tests a breadth-first traversal needs), passes,
    max_live (the most emitted plus frontier pairs after any pass), capacity, retries,
    required_capacity (the smallest capacity that holds this cut, when not overflowed; per
    device for a multi-device cut). ``tau``, ``cull_backfaces``: the parameters it was computed
    with.
    """

    view: jax.Array
    node: jax.Array
    offsets: jax.Array
    count: jax.Array
    culled: Pairs
    overflow: bool
    stats: dict
    tau: float
    cull_backfaces: bool
    buffers: dict = field(repr=False, default_factory=dict)

    def __len__(self) -> int:
        return int(self.node.shape[0])


def _pow2(n: int) -> int:
    return 1 << max(int(math.ceil(math.log2(max(int(n), 1)))), 0)


def cull_capacity(capacity: int, num_views: int) -> int:
    """Culled markers held for a capacity: a quarter of it (markers sit high in the tree, a few
    percent of the emitted pairs in the benchmarks), at least one per view."""
    return int(max(capacity // 4, num_views))


def make_config(tree, num_views: int, capacity: int, cull_backfaces: bool,
                chunk: int | None = None) -> Config:
    # passes from a bound on the depth (splits keep at least a quarter of a range per side), so
    # trees of one size share one compiled cut
    m = max(tree.num_surfels, 1)
    depth_bound = int(math.ceil(math.log(m) / math.log(4 / 3))) + 2 if m > 1 else 1
    chunk = max(MIN_CHUNK, _pow2(chunk or min(CHUNK, _pow2(max(capacity, 2)))))
    capacity = capacity + capacity % 2
    return Config(num_views=int(num_views), emit_capacity=int(capacity),
                  cull_capacity=cull_capacity(capacity, num_views),
                  frontier_capacity=int(capacity), chunk=int(chunk),
                  max_passes=int(max(depth_bound, tree.depth)) + 1,
                  cull_backfaces=bool(cull_backfaces))


def _finish(st, cfg: Config, ex: dict, outs):
    """Place emitted, pending (on overflow) and culled pairs view-major, into ``outs`` (see
    :func:`recycled_outputs`)."""
    K = cfg.num_views
    # a pending (view, row) pair stands for the row's node itself (the virtual root's: the root)
    pend = st.pending(cfg, ex["inner_node"])
    pend_count = pend[0][2] + pend[1][2]
    sources = st.sources(cfg, culled=False) + pend
    ev, en, eo, ec = place(sources, K, (outs["view"], outs["node"]))
    cv, cn, co, cc = place(st.sources(cfg, culled=True), K,
                           (outs["culled_view"], outs["culled_node"]))
    stats = dict(tests=st.tests, passes=st.passes, max_live=st.max_live,
                 pending=pend_count)
    return dict(view=ev, node=en, offsets=eo, count=ec, culled_view=cv, culled_node=cn,
                culled_offsets=co, culled_count=cc, overflow=st.over, stats=stats)


_WORKSPACES: dict = {}


def take_workspace(cfg: Config, device=None):
    """A (y0, y1) pass workspace for ``cfg`` (on ``device``), reused across calls (it is donated
    to the jit and handed back), so frames do not pay for fresh buffers."""
    ws = _WORKSPACES.pop((cfg, device), None)
    if ws is None:
        ws = jax.device_put(workspace(cfg), device)
    return ws


def give_workspace(cfg: Config, ws, device=None) -> None:
    if len(_WORKSPACES) > 8:  # keep memory bounded: a few configurations at most
        _WORKSPACES.clear()
    _WORKSPACES[(cfg, device)] = ws


#: Output buffers of dropped cut results, donated to later cuts (fresh CPU buffers above
#: 32 MiB page-fault on every call; see :mod:`jaxrtg.buffers`). A multi-device cut leaves one
#: entry per device.
_POOL = Pool(depth=4)


def recycled_outputs(pool: Pool, specs: dict, device=None):
    """(key, {name: buffer}) for a jit's capacity-sized outputs ``specs`` ({name: (rows,
    dtype)}): a dropped result's buffers from ``pool``, else fresh ones (-1, or 0 for floats).

    Rows past a result's counts are never read (a cut's arrays are prefixes, updates read items
    below the counts), so recycled buffers need no reset. Pass them to the jit as this dict,
    keyed like its outputs: jit aliases each donated buffer to the first output of its shape in
    pytree order, and buffers donated in another order (a view buffer to the node output) cost
    XLA a copy in and a copy out of every buffer. Hand the result to :func:`keep_outputs`."""
    key = (tuple((k, int(n), np.dtype(dt).name) for k, (n, dt) in specs.items()), device)
    old = pool.take(key)
    if old is None:
        old = tuple(jnp.full(n, -1 if np.dtype(dt).kind in "iu" else 0, dt, device=device)
                    for n, dt in specs.values())
    return key, dict(zip(specs, old))


def keep_outputs(pool: Pool, key, out: dict) -> None:
    """Remember the outputs of a :func:`recycled_outputs` call for reuse."""
    pool.keep(key, tuple(out[name] for name, _, _ in key[0]))


def _cut_outputs(cfg: Config, device=None):
    i32 = jnp.int32
    E, C = cfg.emit_capacity, cfg.cull_capacity
    return recycled_outputs(_POOL, {"view": (E, i32), "node": (E, i32), "culled_view": (C, i32),
                                    "culled_node": (C, i32)}, device)


@partial(jax.jit, static_argnames=("cfg",), donate_argnames=("ws", "outs"))
def _cut_jit(ex, va, s, num_real, cfg: Config, ws, outs):
    st = bfs(ex, va, s, roots(cfg.num_views, ex), num_real, cfg, ws)
    return _finish(st, cfg, ex, outs), (st.y0, st.y1)


#: The cut's and the update's executables, dropped when compiled code crowds the process (see
#: :mod:`jaxrtg.compile_room`; an update executable holds ~1900 memory mappings).
ROOM = CompileRoom(_cut_jit)


def _replicated(tree, ex: dict, device) -> dict:
    """The expansion arrays on ``device`` (copied once per tree and device)."""
    cache = tree.__dict__.setdefault("_device_copies", {})
    key = (id(ex), device)
    if key not in cache:
        cache[key] = jax.device_put(ex, device)
    return cache[key]


def _per_device(tree, ex, views: Views, dtype, s, cfg: Config, devices, k_local: int):
    """One cut per device over its contiguous block of ``k_local`` views (the last block padded
    with copies of the last view, which the roots leave out), the tree replicated. JAX dispatch
    is asynchronous: the devices run concurrently (on CPU host devices, one core each). Every
    input is placed first: a transfer to a device that is already computing waits for it."""
    K = views.num_views
    # the view arrays once, sliced per device on the host (per-device Views cost two eager
    # conversions and transfers each)
    va_all = {k: np.asarray(v) for k, v in views.arrays(dtype).items()}
    inputs = []
    for d, dev in enumerate(devices):
        idx = np.minimum(np.arange(d * k_local, (d + 1) * k_local), K - 1)
        real = np.int32(np.clip(K - d * k_local, 0, k_local))
        va = {k: v[idx] for k, v in va_all.items()}
        inputs.append((_replicated(tree, ex, dev),
                       jax.device_put((va, np.asarray(s), real), dev), take_workspace(cfg, dev),
                       _cut_outputs(cfg, dev)))
    outs = []
    for dev, (ex_d, (va, s_d, real), ws, (key, bufs)) in zip(devices, inputs):
        out, ws = _cut_jit(ex_d, va, s_d, real, cfg, ws, bufs)
        give_workspace(cfg, ws, dev)
        keep_outputs(_POOL, key, out)
        outs.append(out)
    return outs


def _pairs(lists) -> list:
    """:class:`Pairs` of (view, node, offsets, counts, total) buffers: their prefixes. On CPU
    without a copy: NumPy views of the buffers, placed zero-copy (the cut's arrays are prefixes
    of capacity-sized buffers, and copying them cost more than placing them), all in one call
    (a placement costs ~0.1 ms)."""
    bufs = [b for v, n, _, _, _ in lists for b in (v, n)]
    if all(_on_cpu(b) for b in bufs):
        views = [np.asarray(b)[:t] for v, n, _, _, t in lists for b, t in ((v, t), (n, t))]
        placed = jax.device_put(views, next(iter(bufs[0].devices())))
    else:
        placed = [b[:t] for v, n, _, _, t in lists for b in (v, n)]
    return [Pairs(placed[2 * i], placed[2 * i + 1], off, cnt)
            for i, (_, _, off, cnt, _) in enumerate(lists)]


def _host_stats(stats: dict, cfg: Config, retries: int) -> dict:
    st = {k: int(v) for k, v in stats.items()}
    st.update(capacity=cfg.emit_capacity, retries=retries, chunk=cfg.chunk)
    return st


def _check_views(views) -> Views:
    if not isinstance(views, Views):
        raise InputError(f"views must be jaxrtg.lod.Views, got {type(views).__name__}")
    return views


def default_capacity(tree, num_views: int) -> int:
    """A first guess: 1024 pairs per view, at most one pair per (view, node)."""
    return _pow2(max(num_views, min(num_views * tree.num_nodes, num_views * 1024)))


def cut(tree, views: Views, tau: float = 1.0, *, capacity: int | None = None,
        cull_backfaces: bool = False, strict: bool = True, retry: bool = True,
        devices=None, chunk: int | None = None) -> Cut:
    """Compute every view's level-of-detail cut through ``tree``.

    Args:
        tree: :class:`~jaxrtg.lod.Tree`.
        views: :class:`~jaxrtg.lod.Views`.
        tau: threshold (> 0): nodes of at most tau pixels are emitted.
        capacity: pairs per buffer (emitted, culled, frontier); default a guess, grown on overflow.
        cull_backfaces: also cull nodes whose normal cone faces away from the view.
        strict: on overflow, retry (``retry=True``) or raise :class:`CapacityError`
            (``retry=False``); ``strict=False`` returns the valid coarser cut with
            ``overflow=True``.
        devices: a list of devices to shard the views axis over (tree replicated); results are
            identical to one device.
        chunk: frontier pairs per chunk of a pass (tuning; rounded to a power of 2 >= 512).

    Returns:
        :class:`Cut`.

    Example:
        >>> c = jaxrtg.lod.cut(tree, views, tau=1.0)          # doctest: +SKIP
        >>> c.node[c.offsets[0]:c.offsets[1]]                 # view 0's cut  # doctest: +SKIP
    """
    views = _check_views(views)
    t = check_tau(tau)
    K = views.num_views
    tr = tree_arrays(tree)
    dtype = tr["sphere"].dtype
    s = jnp.asarray(sin_half_angle(t, views.pixel_angle), dtype)
    cap = default_capacity(tree, K) if capacity is None else int(capacity)
    if cap < 1:
        raise InputError(f"capacity must be >= 1, got {capacity}")
    ex = expansion_arrays(tree, tr, bool(cull_backfaces))
    ndev = 1 if devices is None else len(devices)
    k_local = -(-K // ndev)
    retries = 0
    while True:
        cfg = make_config(tree, k_local, max(cap, k_local), cull_backfaces, chunk)
        if devices is None:
            key, bufs = _cut_outputs(cfg)
            out, ws = _cut_jit(ex, views.arrays(dtype), s, jnp.int32(K), cfg,
                               take_workspace(cfg), bufs)
            del bufs
            give_workspace(cfg, ws)
            keep_outputs(_POOL, key, out)
            res = _assemble([out], cfg, [0], t, cull_backfaces, retries)
            over = res.overflow
        else:
            parts = _per_device(tree, ex, views, dtype, s, cfg, devices, k_local)
            # the small per-device results in one batched transfer (each int() or asarray of a
            # device scalar is a transfer of its own)
            small = jax.device_get([{k: p[k] for k in _SMALL} for p in parts])
            parts = [{**p, **h} for p, h in zip(parts, small)]
            over = any(bool(p["overflow"]) for p in parts)
            res = _assemble(parts, cfg, list(np.arange(ndev) * k_local), t, cull_backfaces,
                            retries, num_views=K, device=devices[0])
        ROOM.after_call()
        if not over or not strict:
            if res.buffers:
                # (the poses let the first update weigh its margins for the views' motion)
                res.buffers.update(num_nodes=tree.num_nodes,
                                   pose=np.concatenate([views.positions, views.directions], 1))
            return res
        if not retry:
            raise CapacityError(f"cut needs more than capacity={cfg.emit_capacity} pairs per "
                                "buffer; pass a larger capacity or retry=True")
        cap = _pow2(cap * 4)
        retries += 1


#: per-device results fetched to the host before a multi-device assembly
_SMALL = ("overflow", "stats", "count", "culled_count")


def _assemble(parts, cfg: Config, view_base, tau, cull_backfaces, retries, num_views=None,
              device=None) -> Cut:
    """Cut from one or several per-device results (views offset by ``view_base``)."""
    if len(parts) == 1 and num_views is None:
        out = parts[0]
        # the small results in one transfer (an int() or bool() of a device value is one each)
        small = jax.device_get({k: out[k] for k in _SMALL + ("offsets", "culled_offsets")})
        ne, nc = int(small["offsets"][-1]), int(small["culled_offsets"][-1])
        em, cu = _pairs([(out["view"], out["node"], out["offsets"], out["count"], ne),
                         (out["culled_view"], out["culled_node"], out["culled_offsets"],
                          out["culled_count"], nc)])
        stats = _host_stats(small["stats"], cfg, retries)
        over = bool(small["overflow"])
        parts = [{**out, **small}]
        buffers = {k: out[k] for k in ("view", "node", "culled_view", "culled_node",
                                       "margin", "culled_margin") if k in out}
        buffers["cfg"] = cfg
    else:
        K = num_views
        em = _concat(parts, "view", "offsets", "count", view_base, K, device)
        cu = _concat(parts, "culled_view", "culled_offsets", "culled_count", view_base, K, device)
        stats = {k: int(sum(int(p["stats"][k]) for p in parts)) for k in parts[0]["stats"]}
        stats["passes"] = max(int(p["stats"]["passes"]) for p in parts)
        stats["max_live"] = max(int(p["stats"]["max_live"]) for p in parts)
        stats.update(capacity=cfg.emit_capacity, retries=retries, chunk=cfg.chunk,
                     devices=len(parts))
        over = any(bool(p["overflow"]) for p in parts)
        buffers = {}
    if not over:
        # the largest buffer any device needed (capacity is per device); culled markers get a
        # quarter of it
        def need(p):
            culled = int(np.asarray(p["culled_count"]).sum())
            return int(max(np.asarray(p["count"]).sum(), int(p["stats"]["max_live"]),
                           cfg.num_views, 4 * culled if culled > cfg.num_views else 0))
        stats["required_capacity"] = max(need(p) for p in parts)
    return Cut(em.view, em.node, em.offsets, em.count, cu, over, stats, tau, bool(cull_backfaces),
               buffers)


def _concat(parts, vkey, okey, ckey, view_base, K, device) -> Pairs:
    """Per-device pairs concatenated view-major on ``device`` (device d holds views from
    view_base[d]); each part's valid prefix is cut on its own device first."""
    nkey = vkey.replace("view", "node")
    cnts = [np.asarray(p[ckey]) for p in parts]
    totals = [int(c.sum()) for c in cnts]
    cnt = np.concatenate(cnts)[:K].astype(np.int32)
    off = np.concatenate([[0], np.cumsum(cnt)]).astype(np.int32)
    if _on_cpu(device) and all(_on_cpu(p[vkey]) for p in parts):
        # host devices share memory: concatenate NumPy views of the buffers and place the
        # result once (eager slices, adds and cross-device copies cost ~1 ms per call)
        v, nd = np.empty(sum(totals), np.int32), np.empty(sum(totals), np.int32)
        at = 0
        for p, b, n in zip(parts, view_base, totals):
            np.add(np.asarray(p[vkey])[:n], np.int32(b), out=v[at:at + n])
            nd[at:at + n] = np.asarray(p[nkey])[:n]
            at += n
        return Pairs(*jax.device_put((v, nd, off, cnt), device))
    vs, ns = [], []
    for p, base, total in zip(parts, view_base, totals):
        vs.append(jax.device_put(p[vkey][:total] + np.int32(base), device))
        ns.append(jax.device_put(p[nkey][:total], device))
    return Pairs(jnp.concatenate(vs), jnp.concatenate(ns), jax.device_put(off, device),
                 jax.device_put(cnt, device))


def _on_cpu(x) -> bool:
    """Whether ``x`` (a device or a fully addressable array) lives in host memory."""
    if isinstance(x, jax.Array):
        return x.is_fully_addressable and all(d.platform == "cpu" for d in x.devices())
    return x is not None and x.platform == "cpu"
