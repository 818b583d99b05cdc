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

__all__ = ["Config", "bfs", "place"]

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


def _excl_cumsum(x):
    c = jnp.cumsum(x)
    return c - x, c[-1]


def _expand(tr, va, s, v, n, valid, cfg: Config):
    """Test each chunk pair and its descendants ``cfg.levels`` levels deep.

    Returns per-slot (chunk, S) node ids, masks emit/cull over the tested slots, the frontier
    slots (chunk, 2**levels) with their mask, and the count of tests that the breadth-first
    traversal needs (reached slots).
    """
    nodes, alive = n[:, None], valid[:, None]
    all_nodes, emit, cull = [], [], []
    tests = jnp.int32(0)
    for j in range(cfg.levels):
        vv = jnp.broadcast_to(v[:, None], nodes.shape)
        code = node_codes(tr, va, s, nodes, vv, cull_backfaces=cfg.cull_backfaces)
        all_nodes.append(nodes)
        emit.append(alive & (code == EMIT))
        cull.append(alive & (code == CULL))
        tests += jnp.sum(alive, dtype=jnp.int32)
        refine = alive & (code == REFINE)
        safe = jnp.where(refine, nodes, 0)
        l = tr["left"][safe]
        nodes = jnp.stack([l, tr["right"][safe]], -1).reshape(nodes.shape[0], -1)
        alive = jnp.repeat(refine, 2, axis=1)
    cat = partial(jnp.concatenate, axis=1)
    return cat(all_nodes), cat(emit), cat(cull), nodes, alive, tests


def _append(buf_key, buf_node, count, mask, key, node, limit):
    """Append masked (key, node) pairs at ``count`` in order; writes at or past ``limit`` are
    dropped (they only happen in a pass that overflows and is abandoned)."""
    m = mask.reshape(-1)
    rank, _ = _excl_cumsum(m.astype(jnp.int32))
    dest = count + rank
    dest = jnp.where(m & (dest < limit), dest, buf_key.shape[0])
    buf_key = buf_key.at[dest].set(key.reshape(-1), mode="drop", unique_indices=True)
    buf_node = buf_node.at[dest].set(node.reshape(-1), mode="drop", unique_indices=True)
    return buf_key, buf_node


class State(NamedTuple):
    """Loop state. The frontier alternates between buffers A (``a_v``, ``a_n``) and B: even
    passes read A and write B, odd passes the reverse; one loop iteration runs both, so buffers
    are never swapped (a swap or a read-and-write of one carried buffer makes XLA copy it).
    On overflow the pending frontier is the source of the abandoned pass (A if ``passes`` is
    even)."""

    a_v: jax.Array
    a_n: jax.Array
    b_v: jax.Array
    b_n: jax.Array
    F: jax.Array
    em_key: jax.Array
    em_node: jax.Array
    ne: jax.Array
    cu_key: jax.Array
    cu_node: jax.Array
    nc: jax.Array
    passes: jax.Array
    tests: jax.Array
    evals: jax.Array
    over: jax.Array
    max_frontier: jax.Array

    def pending(self):
        """(views, nodes, count): the unprocessed frontier (count 0 unless overflowed)."""
        even = self.passes % 2 == 0
        v, n = lax.cond(even, lambda: (self.a_v, self.a_n), lambda: (self.b_v, self.b_n))
        return v, n, jnp.where(self.over, self.F, 0)


def bfs(tr, va, s, init_v, init_n, init_count, cfg: Config) -> State:
    """Run passes until the frontier is empty or a buffer would overflow (traced; call in jit).

    ``init_v``/``init_n``: (frontier_capacity + chunk,) int32 initial frontier, sorted by view.
    """
    C, K = cfg.chunk, cfg.num_views
    W = cfg.frontier_capacity
    S = 2**cfg.levels - 1
    i32 = jnp.int32
    z = i32(0)
    st = State(init_v, init_n, jnp.zeros_like(init_v), jnp.zeros_like(init_n),
               init_count.astype(i32),
               jnp.zeros(cfg.emit_capacity, i32), jnp.zeros(cfg.emit_capacity, i32), z,
               jnp.zeros(cfg.cull_capacity, i32), jnp.zeros(cfg.cull_capacity, i32), z,
               z, z, z, jnp.bool_(False), init_count.astype(i32))

    def one_pass(st: State, src_v, src_n, dst_v, dst_n):
        pass_key = st.passes * K

        def chunk_step(c):
            off, dst_v, dst_n, nf, em_key, em_node, ne, cu_key, cu_node, nc, tests, evals, over = c
            v = lax.dynamic_slice(src_v, (off,), (C,))
            n = lax.dynamic_slice(src_n, (off,), (C,))
            valid = off + jnp.arange(C, dtype=i32) < st.F
            nodes, emit, cull, fr_nodes, fr_alive, t = _expand(tr, va, s, v,
                                                               jnp.where(valid, n, 0), valid, cfg)
            key = pass_key + jnp.broadcast_to(v[:, None], (C, S))
            n_e = jnp.sum(emit, dtype=i32)
            n_c = jnp.sum(cull, dtype=i32)
            n_f = jnp.sum(fr_alive, dtype=i32)
            bad = (ne + n_e > cfg.emit_capacity) | (nc + n_c > cfg.cull_capacity) | (nf + n_f > W)
            em_key, em_node = _append(em_key, em_node, ne, emit, key, nodes, cfg.emit_capacity)
            cu_key, cu_node = _append(cu_key, cu_node, nc, cull, key, nodes, cfg.cull_capacity)
            fv = jnp.broadcast_to(v[:, None], fr_nodes.shape)
            dst_v, dst_n = _append(dst_v, dst_n, nf, fr_alive, fv, fr_nodes, W)
            return (off + C, dst_v, dst_n, nf + n_f, em_key, em_node, ne + n_e, cu_key, cu_node,
                    nc + n_c, tests + t, evals + jnp.sum(valid, dtype=i32) * S, over | bad)

        c0 = (z, dst_v, dst_n, z, st.em_key, st.em_node, st.ne, st.cu_key, st.cu_node,
              st.nc, st.tests, st.evals, st.over)
        go = (st.F > 0) & ~st.over & (st.passes < cfg.max_passes)
        c = lax.while_loop(lambda c: go & (c[0] < st.F) & ~c[-1], chunk_step, c0)
        (_, dst_v, dst_n, nf, em_key, em_node, ne, cu_key, cu_node, nc, tests, evals, over) = c
        # overflow: abandon this pass (counts back to its start); the pending frontier stays in
        # the source buffer
        ok = go & ~over
        st = st._replace(F=jnp.where(ok, nf, st.F), em_key=em_key, em_node=em_node,
                         ne=jnp.where(ok, ne, st.ne), cu_key=cu_key, cu_node=cu_node,
                         nc=jnp.where(ok, nc, st.nc), passes=st.passes + ok.astype(i32),
                         tests=jnp.where(ok, tests, st.tests), evals=evals, over=over,
                         max_frontier=jnp.maximum(st.max_frontier, jnp.where(ok, nf, 0)))
        return st, dst_v, dst_n

    def two_passes(st: State) -> State:
        st, b_v, b_n = one_pass(st, st.a_v, st.a_n, st.b_v, st.b_n)
        st = st._replace(b_v=b_v, b_n=b_n)
        st, a_v, a_n = one_pass(st, st.b_v, st.b_n, st.a_v, st.a_n)
        return st._replace(a_v=a_v, a_n=a_n)

    return lax.while_loop(lambda st: (st.F > 0) & ~st.over & (st.passes < cfg.max_passes),
                          two_passes, st)


def _segments(keys, count, num_keys):
    """Start of each key's run in ``keys[:count]`` (sorted), (num_keys + 1,)."""
    big = jnp.iinfo(jnp.int32).max
    masked = jnp.where(jnp.arange(keys.shape[0]) < count, keys, big)
    return jnp.searchsorted(masked, jnp.arange(num_keys + 1, dtype=keys.dtype),
                            method="scan_unrolled").astype(jnp.int32)


def place(sources, num_views: int, out_capacity: int):
    """Merge view-sorted sources into one view-major list.

    ``sources``: list of (keys, nodes, count, num_groups) where ``keys[:count]`` =
    group * num_views + view is sorted. Groups of all sources are ordered source by source.

    Returns (view (out_capacity,), node (out_capacity,), offsets (K+1,), counts (K,)), -1 past
    the end.
    """
    K = num_views
    starts, counts = [], []
    for keys, _, count, groups in sources:
        st = _segments(keys, count, groups * K)
        starts.append(st)
        counts.append((st[1:] - st[:-1]).reshape(groups, K))
    allc = jnp.concatenate(counts, 0)  # (G, K)
    per_view = jnp.sum(allc, 0)
    offsets = jnp.concatenate([jnp.zeros(1, jnp.int32), jnp.cumsum(per_view).astype(jnp.int32)])
    before = jnp.cumsum(allc, 0) - allc  # (G, K) earlier groups of the same view
    out_v = jnp.full(out_capacity, -1, jnp.int32)
    out_n = jnp.full(out_capacity, -1, jnp.int32)
    g0 = 0
    for (keys, nodes, count, groups), st in zip(sources, starts):
        # only the live prefix, chunk by chunk: cost follows the count, not the capacity
        cp = min(PLACE_CHUNK, keys.shape[0])

        def body(c, keys=keys, nodes=nodes, count=count, st=st, g0=g0):
            off, out_v, out_n = c
            i = off + jnp.arange(cp, dtype=jnp.int32)
            ok = i < count
            safe = jnp.minimum(i, keys.shape[0] - 1)
            k = jnp.where(ok, keys[safe], 0)
            g, v = k // K, k % K
            dest = offsets[v] + before[g0 + g, v] + (i - st[k])
            dest = jnp.where(ok, dest, out_capacity)
            out_v = out_v.at[dest].set(v, mode="drop", unique_indices=True)
            out_n = out_n.at[dest].set(nodes[safe], mode="drop", unique_indices=True)
            return off + cp, out_v, out_n

        _, out_v, out_n = lax.while_loop(lambda c, count=count: c[0] < count, body,
                                         (jnp.int32(0), out_v, out_n))
        g0 += groups
    return out_v, out_n, offsets, per_view
