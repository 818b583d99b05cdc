"""The jit core of the cut: breadth-first passes over a flat (view, node) work list.

The frontier holds (view, row) pairs that refine, sorted by view, ``row`` the node's row in the
expansion table (:mod:`jaxrtg.lod.expansion`: both children's data in one row, level order).
Each pass reads the frontier in fixed-size chunks and tests both children of every pair; every
tested slot has one destination (emitted, culled marker or next frontier), so one rank pass
over the chunk's pairs (:func:`~jaxrtg.lod.ranks.pair_destinations`: both children without
interleaving them) and one scatter per child append all three. Work per pass follows the
live pairs, not the buffer capacity.

Output order: emitted pairs are appended pass by pass, each pass sorted by view (compaction
keeps order); a final placement puts them view-major using per-(pass, view) counts found by
binary search on the (pass * K + view) keys.

Capacity: three fixed regions (emitted, culled, frontier). If a chunk would overflow any of
them, the whole pass is abandoned and the result is the cut so far plus the pending frontier,
a valid coarser cut, with ``overflow`` set.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from jaxrtg.lod.compaction import read_rows
from jaxrtg.lod.criterion import CULL, EMIT, codes
from jaxrtg.lod.ranks import computed_once, pair_destinations

__all__ = ["Config", "State", "bfs", "buffer_rows", "roots", "small_chunk", "workspace"]

#: Smallest chunk: its pairs are ranked in groups of 256.
MIN_CHUNK = 512


class Config(NamedTuple):
    """Static shape parameters of one compiled cut (hashable)."""

    num_views: int
    emit_capacity: int
    cull_capacity: int
    frontier_capacity: int
    chunk: int
    max_passes: int
    cull_backfaces: bool


def _expand(tr, va, s, v, j, valid, cfg: Config):
    """Test both children of each chunk entry (view ``v``, expansion row ``j``).

    Returns per child k (tuples of two): its expansion row and node id (chunk,), and its
    destination category (chunk,) int32: 0 emitted, 1 culled, 2 refined (next frontier), 3
    none (absent child or invalid entry), computed once (materialized).
    """
    row = tr.rows[j]
    cones = tr.cone_rows[j] if cfg.cull_backfaces else None
    int_type = jnp.int64 if row.dtype.itemsize == 8 else jnp.int32
    ints = lax.bitcast_convert_type(row[:, -4:], int_type).astype(jnp.int32)
    pose = va["pose"][v]
    planes = va["planes"][v] if va["planes"].shape[-1] else None
    # one (2, chunk) category array, each child's contiguous
    cat = []
    for k in range(2):
        code = codes(row[:, 4 * k:4 * k + 4],
                     None if cones is None else cones[:, 4 * k:4 * k + 4], pose, planes, s)
        alive = valid & (ints[:, 2 + k] >= 0)
        cat.append(jnp.where(alive, jnp.where(code == EMIT, 0, jnp.where(code == CULL, 1, 2)), 3))
    # computed once: XLA fuses (recomputes) the criterion and the gathers into each consumer
    # (the ranks' scans, the destinations, the rows) otherwise, several times the cost
    cat = computed_once(jnp.stack(cat), cat[0])
    return (ints[:, 0], ints[:, 1]), (ints[:, 2], ints[:, 3]), (cat[0], cat[1])


def roots(num_views: int, tr):
    """(K, 2) initial frontier rows (view, virtual root row): the first pass tests the roots."""
    virtual = tr.rows.shape[0] - 1
    return jnp.stack([jnp.arange(num_views, dtype=jnp.int32),
                      jnp.full(num_views, virtual, jnp.int32)], -1)


class State(NamedTuple):
    """Loop state.

    Two buffers ``y0``, ``y1`` of (E + Cc + W + chunk, 2) int32 rows (:func:`workspace`), each
    with three regions: emitted pairs (rows [0, E), (pass * K + view, node)), culled markers
    (rows [E, E + Cc)) and the frontier (rows from E + Cc, (view, expansion row) of refining
    pairs). Pass p writes all three into ``y[p % 2]`` with one scatter per child slot (each
    tested slot has exactly one destination) and reads its frontier from
    ``y[1 - p % 2]``; one loop iteration runs two passes, so no buffer is swapped or read and
    written in one step (either makes XLA copy it). ``ne``/``nc``: (2,) counts per buffer;
    capacities bound their sums. On overflow the pending frontier is the source of the
    abandoned pass. ``max_live``: the most emitted plus frontier pairs after any pass (what the
    emitted buffer must hold).
    """

    y0: jax.Array
    y1: jax.Array
    F: jax.Array
    ne: jax.Array
    nc: jax.Array
    passes: jax.Array
    tests: jax.Array
    over: jax.Array
    max_live: jax.Array

    def pending(self, cfg: "Config", inner_node):
        """The refining pairs whose children were not tested (none unless overflowed), as two
        sources of :func:`~jaxrtg.lod.compaction.place` (the frontier regions of both buffers,
        one of them empty) whose (view, expansion row) rows stand for (view,
        ``inner_node[row]``)."""
        start = cfg.emit_capacity + cfg.cull_capacity
        even = self.passes % 2 == 0  # the next pass would read y1
        n1 = jnp.where(self.over & even, self.F, 0)
        n0 = jnp.where(self.over & ~even, self.F, 0)
        return [(self.y1, start, n1, 1, inner_node), (self.y0, start, n0, 1, inner_node)]

    def sources(self, cfg: "Config", culled: bool):
        """Emitted (or culled) regions of both buffers as sources of
        :func:`~jaxrtg.lod.compaction.place`."""
        base = cfg.emit_capacity if culled else 0
        cnt = self.nc if culled else self.ne
        return [(self.y0, base, cnt[0], cfg.max_passes), (self.y1, base, cnt[1], cfg.max_passes)]


def buffer_rows(cfg: Config) -> int:
    return cfg.emit_capacity + cfg.cull_capacity + cfg.frontier_capacity + cfg.chunk


def workspace(cfg: Config):
    """A fresh (y0, y1) workspace for :func:`bfs`: two (:func:`buffer_rows`, 2) int32 arrays."""
    n = buffer_rows(cfg)
    return tuple(jnp.zeros((n, 2), jnp.int32) for _ in range(2))


def bfs(tr, va, s, init, init_count, cfg: Config, ws=None, *, small_only: bool = False) -> State:
    """Run passes until the frontier is empty or a buffer would overflow (traced; call in jit).

    ``tr``: :class:`~jaxrtg.lod.tree.TreeArrays` (the expansion table); ``init``: (n, 2) rows (view,
    expansion row) of refining pairs, n <= W + chunk, sorted by view, ``init_count`` of them.
    ``ws``: optional :func:`workspace` (contents ignored; pass donated buffers to avoid fresh
    allocations, whose page faults cost more than the work on small frames). ``small_only``:
    every pass in chunks of :func:`small_chunk` (one traced loop body instead of two: for
    frontiers that stay short, an update's few expansions).
    """
    C, K = cfg.chunk, cfg.num_views
    W, E, Cc = cfg.frontier_capacity, cfg.emit_capacity, cfg.cull_capacity
    FR = E + Cc
    i32 = jnp.int32
    z = i32(0)
    virtual = tr.rows.shape[0] - 1
    if ws is None:
        ws = workspace(cfg)
    y0, y1 = ws
    init = init.astype(i32)
    y1 = lax.dynamic_update_slice(y1, init, (i32(FR), i32(0)))
    z2 = jnp.zeros(2, i32)
    st = State(y0, y1, init_count.astype(i32), z2, z2, z, z,
               jnp.bool_(False), init_count.astype(i32))

    def one_pass(st: State, src, dst, q, C):
        pass_key = st.passes * K
        ne_all, nc_all = jnp.sum(st.ne, dtype=i32), jnp.sum(st.nc, dtype=i32)
        n_rows = dst.shape[0]

        def chunk_step(c):
            off, dst, nf, ne, nc, tests, over = c
            v, j = read_rows(src, FR + off, C)
            valid = off + jnp.arange(C, dtype=i32) < st.F
            child_row, child, cat = _expand(tr, va, s, v, jnp.where(valid, j, virtual),
                                            valid, cfg)
            # one destination per tested slot: emitted (category 0), culled (1) or next
            # frontier (2) region, in slot order (pair by pair, child 0 first); 3: none
            d0, d1, total = pair_destinations(cat[0], cat[1], [ne, E + nc, FR + nf, n_rows])
            n_e, n_c, n_f = total[0], total[1], total[2]
            t = n_e + n_c + n_f  # every live slot has one category
            dests, keys, nodes = [], [], []
            for k, d in enumerate((d0, d1)):
                ck = cat[k]
                # (selects, not gathers from small tables: the loop vectorizes)
                limit = jnp.where(ck == 0, E, jnp.where(ck == 1, FR, FR + W))
                dests.append(jnp.where(d < limit, d, n_rows))
                rf = ck == 2
                keys.append(jnp.where(rf, v, pass_key + v))
                nodes.append(jnp.where(rf, child_row[k], child[k]))
            # one scatter per child (concatenating the children first made XLA compute the
            # destinations in one loop that branches per element on the operand)
            for dk, key, node in zip(dests, keys, nodes):
                dst = dst.at[dk].set(jnp.stack([key, node], -1), mode="drop",
                                     unique_indices=True)
            # emitted pairs plus the frontier fit E: the coarser cut of an overflow (the emitted
            # pairs and the pending frontier) fits the emitted output
            bad = (ne_all - st.ne[q] + ne + n_e + nf + n_f > E) \
                | (nc_all - st.nc[q] + nc + n_c > Cc) | (nf + n_f > W)
            return off + C, dst, nf + n_f, ne + n_e, nc + n_c, tests + t, over | bad

        c0 = (z, dst, z, st.ne[q], st.nc[q], st.tests, st.over)
        go = (st.F > 0) & ~st.over & (st.passes < cfg.max_passes)
        c = lax.while_loop(lambda c: go & (c[0] < st.F) & ~c[-1], chunk_step, c0)
        _, dst, nf, ne, nc, tests, over = c
        # overflow: abandon this pass (counts back to its start); the pending frontier stays in
        # the source buffer
        ok = go & ~over
        st = st._replace(F=jnp.where(ok, nf, st.F), ne=st.ne.at[q].set(jnp.where(ok, ne, st.ne[q])),
                         nc=st.nc.at[q].set(jnp.where(ok, nc, st.nc[q])),
                         passes=st.passes + ok.astype(i32),
                         tests=jnp.where(ok, tests, st.tests), over=over,
                         max_live=jnp.maximum(st.max_live,
                                              jnp.where(ok, ne_all - st.ne[q] + ne + nf, 0)))
        return st, dst

    def two_passes(st: State, C) -> State:
        st, y0 = one_pass(st, st.y1, st.y0, 0, C)
        st = st._replace(y0=y0)
        st, y1 = one_pass(st, st.y0, st.y1, 1, C)
        return st._replace(y1=y1)

    def live(st: State):
        return (st.F > 0) & ~st.over & (st.passes < cfg.max_passes)

    # Small frontiers (the top levels, the last ones) in small chunks: a chunk costs its size,
    # live or not. Phases alternate in nested loops (no conditional carrying the buffers, which
    # would copy them); each loop iteration runs two passes, so the phases keep the parity.
    small = small_chunk(cfg)
    if small == C or small_only:
        return lax.while_loop(live, lambda st: two_passes(st, small), st)

    def phases(st: State) -> State:
        st = lax.while_loop(lambda st: live(st) & (st.F < C), lambda st: two_passes(st, small),
                            st)
        return lax.while_loop(lambda st: live(st) & (st.F >= C), lambda st: two_passes(st, C),
                              st)

    return lax.while_loop(live, phases, st)


def small_chunk(cfg: Config) -> int:
    """Chunk size of the passes over frontiers smaller than ``cfg.chunk``."""
    return max(MIN_CHUNK, cfg.chunk // 16)
