"""The jit core of the cut: breadth-first passes over a flat (view, node) work list.

The frontier holds (view, node) pairs that refine, sorted by view. Each pass reads it in
fixed-size chunks and tests the children of every pair (``levels`` > 1: several levels at once,
speculatively); every tested slot has one destination (emitted, culled marker or next frontier),
so one prefix sum over the chunk and one scatter append all three. Work per pass follows the live
pairs, not the buffer capacity.

Output order: emitted pairs are appended pass by pass, each pass sorted by view (compaction
keeps order); a final placement puts them view-major using per-(pass, view) counts found by
binary search on the (pass * K + view) keys.

Capacity: three fixed regions (emitted, culled, frontier). If a chunk would overflow any of
them, the whole pass is abandoned and the result is the cut so far plus the pending frontier,
a valid coarser cut, with ``overflow`` set.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from jaxrtg.lod.criterion import CULL, EMIT, REFINE, node_codes

__all__ = ["Config", "bfs", "place", "with_super_root"]

PLACE_CHUNK = 1 << 16


class Config(NamedTuple):
    """Static shape parameters of one compiled cut (hashable)."""

    num_views: int
    emit_capacity: int
    cull_capacity: int
    frontier_capacity: int
    chunk: int
    levels: int
    max_passes: int
    cull_backfaces: bool


def _children(tr, p):
    """(chunk, 2) children of inner nodes ``p`` in pre-order (left = p + 1); the virtual root N
    has the root as its only child."""
    n_real = tr["sphere"].shape[0]
    left = jnp.where(p == n_real, 0, p + 1)
    return jnp.stack([left, tr["right"][p]], -1)


def _expand(tr, va, s, v, p, valid, cfg: Config):
    """Test the descendants of each chunk entry's node ``p``, ``cfg.levels`` levels deep.

    A frontier entry (v, p) is a pair that refines: its children still need tests (the roots
    enter as children of a virtual node, see :func:`with_super_root`). Returns the tested
    slots' nodes (chunk, S) with emit / cull masks, the bottom level's refining slots
    (chunk, 2**levels) (the next frontier) and the count of tests (reached slots).
    """
    nodes = _children(tr, p)
    alive = valid[:, None] & (nodes >= 0)
    all_nodes, emit, cull = [], [], []
    tests = jnp.int32(0)
    for j in range(cfg.levels):
        nodes = jnp.maximum(nodes, 0)
        vv = jnp.broadcast_to(v[:, None], nodes.shape)
        code = node_codes(tr, va, s, nodes, vv, cull_backfaces=cfg.cull_backfaces)
        all_nodes.append(nodes)
        emit.append(alive & (code == EMIT))
        cull.append(alive & (code == CULL))
        tests += jnp.sum(alive, dtype=jnp.int32)
        refine = alive & (code == REFINE)
        if j + 1 < cfg.levels:
            nodes = _children(tr, jnp.where(refine, nodes, 0)).reshape(nodes.shape[0], -1)
            alive = jnp.repeat(refine, 2, axis=1)
    cat = partial(jnp.concatenate, axis=1)
    # refining slots of the bottom level go to the next frontier (upper ones were expanded here)
    bottom = cat([jnp.zeros_like(e) for e in emit[:-1]] + [refine])
    return cat(all_nodes), cat(emit), cat(cull), bottom, tests


def with_super_root(tr: dict) -> dict:
    """Tree arrays with a virtual node N whose only child is the root, so that the roots enter
    the frontier as (view, N)."""
    out = dict(tr)
    out["right"] = jnp.concatenate([tr["right"], jnp.full(1, -1, tr["right"].dtype)])
    return out


class State(NamedTuple):
    """Loop state.

    Two buffers ``y0``, ``y1`` of (E + Cc + W + chunk, 2) int32 rows, each with three regions:
    emitted pairs (rows [0, E), (pass * K + view, node)), culled markers (rows [E, E + Cc)) and
    the frontier (rows from E + Cc, (view, node) of refining pairs). Pass p writes all three
    into ``y[p % 2]`` with ONE scatter (each tested slot has exactly one destination) and reads
    its frontier from ``y[1 - p % 2]``; one loop iteration runs two passes, so no buffer is
    swapped or read and written in one step (either makes XLA copy it). ``ne``/``nc``: (2,)
    counts per buffer; capacities bound their sums. On overflow the pending frontier is the
    source of the abandoned pass.
    """

    y0: jax.Array
    y1: jax.Array
    F: jax.Array
    ne: jax.Array
    nc: jax.Array
    passes: jax.Array
    tests: jax.Array
    evals: jax.Array
    over: jax.Array
    max_frontier: jax.Array

    def pending(self, cfg: "Config"):
        """(rows (W + chunk, 2) (view, node), count): refining pairs whose children were not
        tested (count 0 unless overflowed)."""
        src = lax.cond(self.passes % 2 == 0, lambda: self.y1, lambda: self.y0)
        start = cfg.emit_capacity + cfg.cull_capacity
        return src[start:], jnp.where(self.over, self.F, 0)

    def sources(self, cfg: "Config", culled: bool):
        """Emitted (or culled) regions of both buffers as :func:`place` sources."""
        base = cfg.emit_capacity if culled else 0
        cnt = self.nc if culled else self.ne
        return [(self.y0, base, cnt[0], cfg.max_passes), (self.y1, base, cnt[1], cfg.max_passes)]


def buffer_rows(cfg: Config) -> int:
    return cfg.emit_capacity + cfg.cull_capacity + cfg.frontier_capacity + cfg.chunk


def bfs(tr, va, s, init, init_count, cfg: Config, ws=None) -> State:
    """Run passes until the frontier is empty or a buffer would overflow (traced; call in jit).

    ``tr`` from :func:`with_super_root`; ``init``: (n, 2) rows (view, node) of refining pairs,
    n <= W + chunk, sorted by view, ``init_count`` of them. ``ws``: optional (y0, y1) workspace
    of :func:`buffer_rows` rows each (contents ignored; pass donated buffers to avoid fresh
    allocations, whose page faults cost more than the work on small frames).
    """
    C, K = cfg.chunk, cfg.num_views
    W, E, Cc = cfg.frontier_capacity, cfg.emit_capacity, cfg.cull_capacity
    FR = E + Cc
    i32 = jnp.int32
    z = i32(0)
    if ws is None:
        ws = (jnp.zeros((buffer_rows(cfg), 2), i32), jnp.zeros((buffer_rows(cfg), 2), i32))
    y0, y1 = ws
    y1 = lax.dynamic_update_slice(y1, init.astype(i32), (i32(FR), i32(0)))
    z2 = jnp.zeros(2, i32)
    st = State(y0, y1, init_count.astype(i32), z2, z2, z, z, z,
               jnp.bool_(False), init_count.astype(i32))

    def one_pass(st: State, src, dst, q):
        pass_key = st.passes * K
        ne_all, nc_all = jnp.sum(st.ne), jnp.sum(st.nc)

        def chunk_step(c):
            off, dst, nf, ne, nc, tests, evals, over = c
            vn = lax.dynamic_slice(src, (FR + off, i32(0)), (C, 2))
            v, p = vn[:, 0], vn[:, 1]
            valid = off + jnp.arange(C, dtype=i32) < st.F
            nodes, emit, cull, refine, t = _expand(tr, va, s, v, jnp.where(valid, p, 0), valid,
                                                   cfg)
            # one destination per tested slot: emitted, culled or next frontier
            em, cu = emit.reshape(-1).astype(i32), cull.reshape(-1).astype(i32)
            rf = refine.reshape(-1).astype(i32)
            both = em + (cu << 16)  # emitted and culled ranks in 16-bit halves of one sum
            packed = jnp.cumsum(both)
            n_e, n_c = packed[-1] & 0xFFFF, packed[-1] >> 16
            excl = packed - both
            rrank = jnp.cumsum(rf)
            n_f = rrank[-1]
            de = ne + (excl & 0xFFFF)
            dc = E + nc + (excl >> 16)
            df = FR + nf + rrank - 1
            dest = jnp.where((em > 0) & (de < E), de,
                             jnp.where((cu > 0) & (dc < FR), dc,
                                       jnp.where((rf > 0) & (df < FR + W), df, dst.shape[0])))
            nodes = nodes.reshape(-1)
            vb = jnp.broadcast_to(v[:, None], emit.shape).reshape(-1)
            first = jnp.where(rf > 0, vb, pass_key + vb)
            dst = dst.at[dest].set(jnp.stack([first, nodes], -1), mode="drop",
                                   unique_indices=True)
            bad = (ne_all - st.ne[q] + ne + n_e > E) | (nc_all - st.nc[q] + nc + n_c > Cc) \
                | (nf + n_f > W)
            return (off + C, dst, nf + n_f, ne + n_e, nc + n_c, tests + t,
                    evals + jnp.sum(valid, dtype=i32) * nodes.shape[0] // C, over | bad)

        c0 = (z, dst, z, st.ne[q], st.nc[q], st.tests, st.evals, st.over)
        go = (st.F > 0) & ~st.over & (st.passes < cfg.max_passes)
        c = lax.while_loop(lambda c: go & (c[0] < st.F) & ~c[-1], chunk_step, c0)
        _, dst, nf, ne, nc, tests, evals, over = c
        # overflow: abandon this pass (counts back to its start); the pending frontier stays in
        # the source buffer
        ok = go & ~over
        st = st._replace(F=jnp.where(ok, nf, st.F), ne=st.ne.at[q].set(jnp.where(ok, ne, st.ne[q])),
                         nc=st.nc.at[q].set(jnp.where(ok, nc, st.nc[q])),
                         passes=st.passes + ok.astype(i32),
                         tests=jnp.where(ok, tests, st.tests), evals=evals, over=over,
                         max_frontier=jnp.maximum(st.max_frontier, jnp.where(ok, nf, 0)))
        return st, dst

    def two_passes(st: State) -> State:
        st, y0 = one_pass(st, st.y1, st.y0, 0)
        st = st._replace(y0=y0)
        st, y1 = one_pass(st, st.y0, st.y1, 1)
        return st._replace(y1=y1)

    return lax.while_loop(lambda st: (st.F > 0) & ~st.over & (st.passes < cfg.max_passes),
                          two_passes, st)


def _lower_bound(rows, base, count, queries):
    """For each query q, the first i in [0, count) with rows[base + i, 0] >= q (keys sorted)."""
    lo = jnp.zeros(queries.shape, jnp.int32)
    hi = jnp.full(queries.shape, count, jnp.int32)
    steps = max(int(rows.shape[0]).bit_length(), 1)

    def body(_, c):
        lo, hi = c
        mid = (lo + hi) // 2
        key = rows[jnp.minimum(base + mid, rows.shape[0] - 1), 0]
        less = (key < queries) & (lo < hi)
        return jnp.where(less, mid + 1, lo), jnp.where(less | (lo >= hi), hi, mid)

    return lax.fori_loop(0, steps, body, (lo, hi))[0]


def place(sources, num_views: int, out_capacity: int):
    """Merge view-sorted sources into one view-major list.

    ``sources``: list of (rows (n, 2) int32, base, count, num_groups): rows[base:base+count] are
    (group * num_views + view, node) pairs sorted by key. Groups of all sources are ordered
    source by source.

    Returns (view (out_capacity,), node (out_capacity,), offsets (K+1,), counts (K,)), -1 past
    the end.
    """
    counts, starts = source_counts(sources, num_views)
    per_view = jnp.sum(counts, 0)
    offsets = jnp.concatenate([jnp.zeros(1, jnp.int32), jnp.cumsum(per_view).astype(jnp.int32)])
    out = jnp.full((out_capacity, 2), -1, jnp.int32)
    out = place_into(out, sources, counts, starts, offsets[:-1], num_views)
    return out[:, 0], out[:, 1], offsets, per_view


def source_counts(sources, num_views: int):
    """((G, K) pairs per group and view, [per-source key run starts]) of :func:`place` sources."""
    K = num_views
    starts, counts = [], []
    for rows, base, count, groups in sources:
        st = _lower_bound(rows, base, count, jnp.arange(groups * K + 1, dtype=jnp.int32))
        starts.append(st)
        counts.append((st[1:] - st[:-1]).reshape(groups, K))
    return jnp.concatenate(counts, 0), starts


def place_into(out, sources, counts, starts, base, num_views: int):
    """Scatter the sources' pairs into ``out`` rows (view, node): the pairs of view v go from
    row ``base[v]``, group after group (``counts`` from :func:`source_counts`)."""
    K = num_views
    before = jnp.cumsum(counts, 0) - counts  # (G, K) earlier groups of the same view
    g0 = 0
    for (rows, rbase, count, groups), st in zip(sources, starts):
        # only the live prefix, chunk by chunk: cost follows the count, not the capacity
        cp = min(PLACE_CHUNK, rows.shape[0])

        def body(c, rows=rows, rbase=rbase, count=count, st=st, g0=g0):
            off, out = c
            i = off + jnp.arange(cp, dtype=jnp.int32)
            ok = i < count
            kn = rows[jnp.minimum(rbase + i, rows.shape[0] - 1)]
            k = jnp.where(ok, kn[:, 0], 0)
            g, v = k // K, k % K
            dest = base[v] + before[g0 + g, v] + (i - st[k])
            dest = jnp.where(ok, dest, out.shape[0])
            out = out.at[dest].set(jnp.stack([v, kn[:, 1]], -1), mode="drop",
                                   unique_indices=True)
            return off + cp, out

        _, out = lax.while_loop(lambda c, count=count: c[0] < count, body, (jnp.int32(0), out))
        g0 += groups
    return out
