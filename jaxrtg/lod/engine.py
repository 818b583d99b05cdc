"""The jit core of the cut: breadth-first passes over a flat (view, node) work list.

Each pass takes the frontier (pairs whose node still needs a test, sorted by view) in fixed-size
chunks; per chunk it expands every pair ``levels`` tree levels deep at once (a dense
(chunk, 2**levels - 1) block of tests, so one compaction serves several levels), and appends the
emitted pairs, the culled markers and the next frontier with prefix sums over the chunk only.
Work per pass follows the live pairs, not the buffer capacity.

Output order: emitted pairs are appended pass by pass, each pass sorted by view (the frontier
stays sorted by view because compaction keeps order); a final placement puts them view-major
using per-(pass, view) counts found by binary search on the (pass * K + view) keys.

Capacity: three fixed buffers (emitted, culled, frontier). If a chunk would overflow any of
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


def _expand(tr, va, s, v, p, valid, cfg: Config):
    """Test the descendants of each chunk entry's node ``p``, ``cfg.levels`` levels deep.

    A frontier entry (v, p) is a pair that refines: its children still need tests (the roots
    enter as children of a virtual node, see :func:`with_super_root`). Returns the tested
    slots' nodes (chunk, S) with emit / cull masks, the bottom level's refining slots
    (chunk, 2**levels) (the next frontier) and the count of tests (reached slots).
    """
    nodes = jnp.stack([tr["left"][p], tr["right"][p]], -1)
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
            safe = jnp.where(refine, nodes, 0)
            nodes = jnp.stack([tr["left"][safe], tr["right"][safe]], -1).reshape(
                nodes.shape[0], -1)
            alive = jnp.repeat(refine, 2, axis=1)
    cat = partial(jnp.concatenate, axis=1)
    return cat(all_nodes), cat(emit), cat(cull), nodes, refine, tests


def with_super_root(tr: dict) -> dict:
    """Tree arrays with a virtual node N whose only child is the root, so that the roots enter
    the frontier as (view, N)."""
    out = dict(tr)
    out["left"] = jnp.concatenate([tr["left"], jnp.zeros(1, tr["left"].dtype)])
    out["right"] = jnp.concatenate([tr["right"], jnp.full(1, -1, tr["right"].dtype)])
    return out


class State(NamedTuple):
    """Loop state.

    ``out`` (emit_capacity + cull_capacity, 2) int32 rows (pass * K + view, node): emitted pairs
    from row 0, culled markers from row emit_capacity. The frontier (view, node) rows of refining
    pairs alternate between buffers ``a`` and ``b`` (frontier_capacity + chunk, 2): even passes
    read ``a`` and write ``b``, odd passes the reverse; one loop iteration runs both, so no
    buffer is swapped or read and written in one step (either makes XLA copy it). On overflow
    the pending frontier is the source of the abandoned pass (``a`` if ``passes`` is even).
    """

    a: jax.Array
    b: jax.Array
    F: jax.Array
    out: jax.Array
    ne: jax.Array
    nc: jax.Array
    passes: jax.Array
    tests: jax.Array
    evals: jax.Array
    over: jax.Array
    max_frontier: jax.Array

    def pending(self):
        """(rows (frontier_capacity + chunk, 2) (view, node), count): refining pairs whose
        children were not tested (count 0 unless overflowed)."""
        even = self.passes % 2 == 0
        buf = lax.cond(even, lambda: self.a, lambda: self.b)
        return buf, jnp.where(self.over, self.F, 0)


def bfs(tr, va, s, init, init_count, cfg: Config) -> State:
    """Run passes until the frontier is empty or a buffer would overflow (traced; call in jit).

    ``tr`` from :func:`with_super_root`; ``init``: (frontier_capacity + chunk, 2) rows
    (view, node) of refining pairs, sorted by view, ``init_count`` of them.
    """
    C, K = cfg.chunk, cfg.num_views
    W, E, Cc = cfg.frontier_capacity, cfg.emit_capacity, cfg.cull_capacity
    i32 = jnp.int32
    z = i32(0)
    st = State(init, jnp.zeros_like(init), init_count.astype(i32), jnp.zeros((E + Cc, 2), i32),
               z, z, z, z, z, jnp.bool_(False), init_count.astype(i32))

    def one_pass(st: State, src, dst):
        pass_key = st.passes * K

        def chunk_step(c):
            off, dst, nf, out, ne, nc, tests, evals, over = c
            vn = lax.dynamic_slice(src, (off, i32(0)), (C, 2))
            v, p = vn[:, 0], vn[:, 1]
            valid = off + jnp.arange(C, dtype=i32) < st.F
            nodes, emit, cull, bottom, refine, t = _expand(tr, va, s, v, jnp.where(valid, p, 0),
                                                           valid, cfg)
            # emitted and culled: one prefix sum (counts packed in 16-bit halves), one scatter
            em, cu = emit.reshape(-1).astype(i32), cull.reshape(-1).astype(i32)
            both = em + (cu << 16)
            packed = jnp.cumsum(both)
            n_e, n_c = packed[-1] & 0xFFFF, packed[-1] >> 16
            excl = packed - both
            de = ne + (excl & 0xFFFF)
            dc = E + nc + (excl >> 16)
            dest = jnp.where((em > 0) & (de < E), de,
                             jnp.where((cu > 0) & (dc < E + Cc), dc, E + Cc))
            key = pass_key + jnp.broadcast_to(v[:, None], nodes.shape)
            out = out.at[dest].set(jnp.stack([key.reshape(-1), nodes.reshape(-1)], -1),
                                   mode="drop", unique_indices=True)
            # the next frontier: the refining bottom slots
            rf = refine.reshape(-1)
            rank = jnp.cumsum(rf.astype(i32))
            n_f = rank[-1]
            drow = nf + rank - 1
            drow = jnp.where(rf & (drow < W), drow, dst.shape[0])
            vb = jnp.broadcast_to(v[:, None], refine.shape).reshape(-1)
            dst = dst.at[drow].set(jnp.stack([vb, bottom.reshape(-1)], -1),
                                   mode="drop", unique_indices=True)
            bad = (ne + n_e > E) | (nc + n_c > Cc) | (nf + n_f > W)
            return (off + C, dst, nf + n_f, out, ne + n_e, nc + n_c, tests + t,
                    evals + jnp.sum(valid, dtype=i32) * nodes.shape[1], over | bad)

        c0 = (z, dst, z, st.out, st.ne, st.nc, st.tests, st.evals, st.over)
        go = (st.F > 0) & ~st.over & (st.passes < cfg.max_passes)
        c = lax.while_loop(lambda c: go & (c[0] < st.F) & ~c[-1], chunk_step, c0)
        _, dst, nf, out, ne, nc, tests, evals, over = c
        # overflow: abandon this pass (counts back to its start); the pending frontier stays in
        # the source buffer
        ok = go & ~over
        st = st._replace(F=jnp.where(ok, nf, st.F), out=out, ne=jnp.where(ok, ne, st.ne),
                         nc=jnp.where(ok, nc, st.nc), passes=st.passes + ok.astype(i32),
                         tests=jnp.where(ok, tests, st.tests), evals=evals, over=over,
                         max_frontier=jnp.maximum(st.max_frontier, jnp.where(ok, nf, 0)))
        return st, dst

    def two_passes(st: State) -> State:
        st, b = one_pass(st, st.a, st.b)
        st = st._replace(b=b)
        st, a = one_pass(st, st.b, st.a)
        return st._replace(a=a)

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
    K = num_views
    starts, counts = [], []
    for rows, base, count, groups in sources:
        st = _lower_bound(rows, base, count, jnp.arange(groups * K + 1, dtype=jnp.int32))
        starts.append(st)
        counts.append((st[1:] - st[:-1]).reshape(groups, K))
    allc = jnp.concatenate(counts, 0)  # (G, K)
    per_view = jnp.sum(allc, 0)
    offsets = jnp.concatenate([jnp.zeros(1, jnp.int32), jnp.cumsum(per_view).astype(jnp.int32)])
    before = jnp.cumsum(allc, 0) - allc  # (G, K) earlier groups of the same view
    out = jnp.full((out_capacity, 2), -1, jnp.int32)
    g0 = 0
    for (rows, base, count, groups), st in zip(sources, starts):
        # only the live prefix, chunk by chunk: cost follows the count, not the capacity
        cp = min(PLACE_CHUNK, rows.shape[0])

        def body(c, rows=rows, base=base, count=count, st=st, g0=g0):
            off, out = c
            i = off + jnp.arange(cp, dtype=jnp.int32)
            ok = i < count
            kn = rows[jnp.minimum(base + i, rows.shape[0] - 1)]
            k = jnp.where(ok, kn[:, 0], 0)
            g, v = k // K, k % K
            dest = offsets[v] + before[g0 + g, v] + (i - st[k])
            dest = jnp.where(ok, dest, out_capacity)
            out = out.at[dest].set(jnp.stack([v, kn[:, 1]], -1), mode="drop",
                                   unique_indices=True)
            return off + cp, out

        _, out = lax.while_loop(lambda c, count=count: c[0] < count, body, (jnp.int32(0), out))
        g0 += groups
    return out[:, 0], out[:, 1], offsets, per_view
