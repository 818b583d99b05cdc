"""``update``: the cut of new views / tau / refitted tree, incrementally from the previous cut.

Why it is exact: a parent sphere contains its children's spheres and a parent cone its
children's cones, so "culled or small" is inherited downward (a child of a culled node is
culled; a child of a small node is small: r_c <= r_p - |c_c - c_p| and d_c >= d_p - |c_c - c_p|
give r_c <= d_c sin when r_p <= d_p sin). Hence a node whose parent refines has all ancestors
refining, and each previous cut item (emitted or culled marker) n can be settled locally:

- parent refines: n stays (EMIT or CULL, its new code) or, if n now refines, it seeds a
  breadth-first expansion (the same passes as :func:`~jaxrtg.lod.cut`);
- parent does not refine: walk up while the next parent does not refine either, to the topmost
  such ancestor a; of all previous items under a, the one on a's leftmost path
  (``first[n] == first[a]``) emits a, the others vanish.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from jax import lax

from jaxrtg.errors import CapacityError, InputError
from jaxrtg.lod.criterion import CULL, EMIT, REFINE, check_tau, node_codes, sin_half_angle, \
    tree_arrays
from jaxrtg.lod.cuts import Cut, _assemble, _check_views, _pow2, cut, make_config
from jaxrtg.lod.engine import Config, bfs, place, with_super_root

__all__ = ["update"]

ITEM_CHUNK = 1 << 15


def _settle(tr, va, s, views, nodes, count, status, active, cfg: Config, bufs, group):
    """Settle the previous items ``nodes[:count]`` (all of one ``status``), chunk by chunk,
    appending kept/collapsed emitted, culled and to-expand pairs to ``bufs``."""
    K = cfg.num_views
    cp = min(ITEM_CHUNK, nodes.shape[0])
    i32 = jnp.int32

    def codes(n, v):
        return node_codes(tr, va, s, jnp.maximum(n, 0), v, cull_backfaces=cfg.cull_backfaces)

    def body(c):
        off, bufs = c
        i = off + jnp.arange(cp, dtype=i32)
        ok = i < count
        safe = jnp.minimum(i, nodes.shape[0] - 1)
        v = jnp.where(ok, views[safe], 0)
        n = jnp.where(ok, nodes[safe], 0)
        act = active[v]
        p = tr["parent"][n]
        code_n = codes(n, v)
        code_p = jnp.where(p >= 0, codes(p, v), REFINE)
        stay = (p < 0) | (code_p == REFINE) | ~act

        def up(c):
            a, moving = c
            pa = tr["parent"][a]
            step = moving & (pa >= 0)
            step &= codes(pa, v) != REFINE
            return jnp.where(step, pa, a), step

        a, _ = lax.while_loop(lambda c: jnp.any(c[1]), up, (p, ok & ~stay))
        rep = ~stay & (tr["first"][n] == tr["first"][jnp.maximum(a, 0)])
        code_a = codes(a, v)
        out_n = jnp.where(stay, n, a)
        out_c = jnp.where(act, jnp.where(stay, code_n, code_a), status)
        live = ok & (stay | rep)
        key = group * K + v
        new = []
        rows = jnp.stack([key, out_n], -1)
        for (buf, cnt), want in zip(bufs, (EMIT, CULL, REFINE)):
            m = live & (out_c == want)
            rank = jnp.cumsum(m.astype(i32)) - m
            dest = jnp.where(m, cnt + rank, buf.shape[0])
            buf = buf.at[dest].set(rows, mode="drop", unique_indices=True)
            new.append((buf, cnt + jnp.sum(m, dtype=i32)))
        return off + cp, tuple(new)

    return lax.while_loop(lambda c: c[0] < count, body, (jnp.int32(0), bufs))[1]


@partial(jax.jit, static_argnames=("cfg",))
def _update_jit(tr, va, s, prev, active, cfg: Config):
    K = cfg.num_views
    i32 = jnp.int32
    e_cap, c_cap = prev["view"].shape[0], prev["culled_view"].shape[0]
    x_cap = cfg.frontier_capacity + cfg.chunk

    def buf(n):
        return (jnp.zeros((n, 2), i32), i32(0))

    bufs = (buf(e_cap), buf(c_cap), buf(x_cap))
    bufs = _settle(tr, va, s, prev["view"], prev["node"], prev["count_e"], EMIT, active, cfg,
                   bufs, 0)
    bufs = _settle(tr, va, s, prev["culled_view"], prev["culled_node"], prev["count_c"], CULL,
                   active, cfg, bufs, 1)
    (eb, ne), (cb, nc), (xb, nx) = bufs
    # the items to expand, view-sorted, become the first frontier
    fv, fn, _, _ = place([(xb, 0, nx, 2)], K, x_cap)
    st = bfs(with_super_root(tr), va, s, jnp.stack([fv, fn], -1), nx, cfg)
    over = st.over | (nx > cfg.frontier_capacity)
    ev, en2, eo, ec = place([(eb, 0, ne, 2)] + st.sources(cfg, culled=False),
                            K, cfg.emit_capacity + cfg.frontier_capacity)
    cv, cn2, co, cc = place([(cb, 0, nc, 2)] + st.sources(cfg, culled=True),
                            K, cfg.cull_capacity)
    over |= (eo[-1] > cfg.emit_capacity + cfg.frontier_capacity) | (co[-1] > cfg.cull_capacity)
    stats = dict(tests=st.tests + 2 * (prev["count_e"] + prev["count_c"]),
                 evaluations=st.evals + 2 * (prev["count_e"] + prev["count_c"]),
                 passes=st.passes, max_frontier=st.max_frontier, pending=jnp.int32(0),
                 expanded=nx, collapsed=(prev["count_e"] + prev["count_c"]) - ne - nc - nx)
    return dict(view=ev, node=en2, offsets=eo, count=ec, culled_view=cv, culled_node=cn2,
                culled_offsets=co, culled_count=cc, overflow=over, stats=stats)


def update(tree, previous: Cut, views, tau: float | None = None, *, views_subset=None,
           capacity: int | None = None, cull_backfaces: bool | None = None,
           strict: bool = True, retry: bool = True) -> Cut:
    """The cut for new ``views`` / ``tau`` / refitted ``tree``, from the previous frame's cut.

    Exactly equal (per view, as sets) to ``cut(tree, views, tau)``. With ``views_subset``
    (indices), only those views are updated and the others keep their previous cut (amortized
    updates, see :func:`~jaxrtg.lod.round_robin`).

    Args:
        tree: the tree of ``previous`` or a :func:`~jaxrtg.lod.refit` of it (same topology).
        previous: a :class:`~jaxrtg.lod.Cut` from :func:`cut` or :func:`update` (same views
            count).
        views: the new :class:`~jaxrtg.lod.Views`.
        tau: new threshold; default ``previous.tau``.
        capacity: buffer capacity; default the previous one (grown on overflow).
        strict, retry: as in :func:`~jaxrtg.lod.cut`; on overflow with ``strict=False`` the result
            is a fresh coarser ``cut(..., strict=False)``, flagged ``overflow=True``.

    Example:
        >>> c = jaxrtg.lod.cut(tree, views, 1.0)                     # doctest: +SKIP
        >>> c = jaxrtg.lod.update(tree, c, moved_views)              # doctest: +SKIP
    """
    views = _check_views(views)
    t = previous.tau if tau is None else check_tau(tau)
    cbf = previous.cull_backfaces if cull_backfaces is None else bool(cull_backfaces)
    K = views.num_views
    if len(previous.count) != K:
        raise InputError(f"previous cut has {len(previous.count)} views, views has {K}")
    if not previous.buffers:
        raise InputError("previous cut has no buffers (sharded cuts cannot be updated; "
                         "recompute them with cut)")
    if previous.buffers["num_nodes"] != tree.num_nodes:
        raise InputError(f"tree has {tree.num_nodes} nodes, the previous cut's tree had "
                         f"{previous.buffers['num_nodes']}: update needs the same topology")
    active = np.ones(K, bool)
    if views_subset is not None:
        idx = np.asarray(views_subset).reshape(-1)
        if idx.size and (idx.min() < -K or idx.max() >= K):
            raise InputError(f"views_subset indices must be in [0, {K})")
        active[:] = False
        active[idx] = True
        if views.num_views != K:
            raise InputError("views_subset needs views for all K views")
    tr = tree_arrays(tree)
    dtype = tr["sphere"].dtype
    s = jnp.asarray(sin_half_angle(t, views.pixel_angle), dtype)
    pcfg: Config = previous.buffers["cfg"]
    cap = pcfg.emit_capacity if capacity is None else int(capacity)
    retries = 0
    while True:
        cfg = make_config(tree, K, max(cap, K), cbf)
        # seeds to expand fit the frontier buffer: it holds as many pairs as the previous cut
        cfg = cfg._replace(frontier_capacity=max(cfg.frontier_capacity, pcfg.frontier_capacity))
        fits = (len(previous) <= cfg.emit_capacity + cfg.frontier_capacity
                and len(previous.culled) <= cfg.cull_capacity)
        if fits:
            if cfg.emit_capacity + cfg.frontier_capacity != previous.buffers["view"].shape[0] \
                    or cfg.cull_capacity != previous.buffers["culled_view"].shape[0]:
                prev = _resized(previous, cfg)
            else:
                prev = previous.buffers
            args = {k: prev[k] for k in ("view", "node", "culled_view", "culled_node")}
            args["count_e"] = jnp.int32(len(previous))
            args["count_c"] = jnp.int32(len(previous.culled))
            out = _update_jit(tr, views.arrays(dtype), s, args, jnp.asarray(active), cfg)
            if not bool(out["overflow"]):
                res = _assemble([out], cfg, [0], t, cbf, retries)
                res.buffers["num_nodes"] = tree.num_nodes
                return res
        if not strict:
            return cut(tree, views, t, capacity=cap, cull_backfaces=cbf, strict=False)
        if not retry:
            raise CapacityError(f"update needs more than capacity={cap} pairs per buffer")
        cap = _pow2(cap * 4)
        retries += 1


def _resized(previous: Cut, cfg: Config) -> dict:
    """Previous buffers padded / cut to the shapes of ``cfg`` (-1 past the end)."""
    def fit(x, n):
        x = x[:n]
        return jnp.concatenate([x, jnp.full(n - x.shape[0], -1, jnp.int32)])

    e = cfg.emit_capacity + cfg.frontier_capacity
    return {"view": fit(previous.view, e), "node": fit(previous.node, e),
            "culled_view": fit(previous.culled.view, cfg.cull_capacity),
            "culled_node": fit(previous.culled.node, cfg.cull_capacity)}
