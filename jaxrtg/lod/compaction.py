"""Compaction primitives of the cut and the update: flag words, chunked loops, placement.

Everything here is traced code (call it inside ``jax.jit``); arrays are int32 unless stated.

- Flag words: :func:`pack_bits` packs a boolean mask 32 to a uint32 word, :func:`bit_counts`
  gives the words' inclusive prefix counts, and :func:`select_bits` finds the rows of set bits
  number q0, q0 + 1, ... from them: a compaction with no prefix sum over the elements.
- Chunked reads: :func:`chunk_of` reads a chunk of items as a contiguous slice;
  :func:`chunked` runs a loop body over a count of items in full chunks, then smaller ones
  (:func:`chunked_lists`: over two lists in one loop).
- Placement: :func:`place` merges view-sorted sources of (key, node) rows into one view-major
  list (:func:`source_counts` counts each source's key runs, :func:`place_into` scatters them).

The prefix counts that rank a chunk's elements live beside this module, in
:mod:`jaxrtg.lod.ranks`.
"""

from __future__ import annotations

from functools import partial

import jax.numpy as jnp
from jax import lax

__all__ = ["PLACE_CHUNK", "bit_counts", "chunk_of", "chunked", "chunked_lists", "pack_bits", "place",
           "place_into", "read_rows", "scatter_pairs", "select_bits", "source_counts"]

#: Rows a placement reads per chunk (then sixteenths of it for the rest).
PLACE_CHUNK = 1 << 16


def pack_bits(mask):
    """(n,) bool, n a multiple of 32 -> (n / 32,) uint32 words, bit b of word w = mask[32 w + b]
    (a reduction over a minor axis of 32, which vectorizes)."""
    bits = mask.reshape(-1, 32).astype(jnp.uint32) << jnp.arange(32, dtype=jnp.uint32)
    return jnp.sum(bits, axis=1, dtype=jnp.uint32)


def bit_counts(words):
    """Inclusive prefix counts (int32) of the set bits of uint32 ``words`` (the ``inc`` of
    :func:`select_bits`)."""
    return jnp.cumsum(lax.population_count(words).astype(jnp.int32), dtype=jnp.int32)


def select_bits(words, inc, q0, n: int):
    """Rows (n,) of the set bits number q0, q0 + 1, ..., q0 + n - 1 (0-based, over all words in
    order; beyond the last: clamped garbage), given ``inc``, the inclusive prefix counts of the
    words' bits. A bit's word is the number of words whose count ends at or before it (a
    histogram of the counts ending in the range, summed up); the bit within the word is found
    by halving (5 steps of popcounts)."""
    i32 = jnp.int32
    q = q0 + jnp.arange(n, dtype=i32)
    hist = jnp.zeros(n, i32).at[jnp.where(inc >= q0, inc - q0, n)].add(1, mode="drop")
    w = jnp.minimum(jnp.sum(inc < q0, dtype=i32) + jnp.cumsum(hist, dtype=i32),
                    words.shape[0] - 1)
    x = words[w]
    k = q - (inc[w] - lax.population_count(x).astype(i32))
    pos = jnp.zeros(n, i32)
    for width in (16, 8, 4, 2, 1):
        low = lax.population_count(x & jnp.uint32((1 << width) - 1)).astype(i32)
        up = k >= low
        k = jnp.where(up, k - low, k)
        pos = jnp.where(up, pos + width, pos)
        x = jnp.where(up, x >> width, x)
    return 32 * w + pos


def chunk_of(x, off, size: int):
    """``x[min(off + t, len(x) - 1)]`` for t < ``size``: a chunk of items, read as a contiguous
    slice (reading by computed indices would be a gather, slower on CPU); only a
    chunk past the end of ``x`` (the last of a full buffer) is shifted into place by a gather."""
    cp, n = size, x.shape[0]
    t = jnp.arange(cp, dtype=jnp.int32)
    if n < cp:
        return x[jnp.minimum(off + t, n - 1)]
    start = jnp.minimum(off, n - cp)
    w = lax.dynamic_slice(x, (start,), (cp,))
    return lax.cond(off == start, lambda: w, lambda: w[jnp.minimum(t + (off - start), cp - 1)])


def chunked(body, cp: int, count, carry, tail: int = 16):
    """``carry`` through ``body(carry, cp=size)`` (carry[0]: the offset, advanced by the body)
    over ``count`` items: full chunks of ``cp``, then the rest in chunks of ``cp / tail`` (a
    chunk costs its size: a short source, e.g. an update's few new items, would cost a full
    chunk; smaller chunks cost more iterations). ``tail=1``: chunks of ``cp`` only, one loop
    (the body traced once: a smaller program, for sources that are usually short)."""
    small = max(cp // tail, 1)
    if small < cp:  # (tail=1: one loop, the body traced once)
        carry = lax.while_loop(lambda c: c[0] + cp <= count, partial(body, cp=cp), carry)
    return lax.while_loop(lambda c: c[0] < count, partial(body, cp=small), carry)


def chunked_lists(body, cp: int, counts, carry, tail: int = 16):
    """``carry`` through ``body(carry, g, off, cp=size)`` over the items of two lists of
    ``counts`` = (n0, n1) items: list 0's (``g`` = 0, traced int32), then list 1's (``g`` = 1),
    each in full chunks of ``cp`` and then chunks of ``cp / tail`` as :func:`chunked` (``off``:
    the chunk's first item in its list; ``tail=1``: chunks of ``cp`` only). One loop for both lists, so the body is traced once
    per chunk size, not once per list and size (a compiled program's size, and its compile
    time, follow its traced bodies)."""
    i32 = jnp.int32
    n0, n1 = jnp.asarray(counts[0], i32), jnp.asarray(counts[1], i32)
    small = max(cp // tail, 1)
    # list 1 from offset a (a multiple of cp, so that no chunk of either size straddles a)
    a = (n0 + (cp - 1)) // cp * cp
    total = a + n1

    def place(off):
        g = (off >= a).astype(i32)
        return g, off - g * a, jnp.where(g == 1, n1, n0)

    def step(c, size):
        off, user = c
        g, loc, _ = place(off)
        user = body(user, g, loc, cp=size)
        nxt = off + size
        return jnp.where((g == 0) & (nxt >= n0), a, nxt), user  # (list 0 done: jump to a)

    def full(c):
        _, loc, cnt = place(c[0])
        return loc + cp <= cnt

    def phases(c):
        c = lax.while_loop(full, partial(step, size=cp), c)
        return lax.while_loop(lambda c: (c[0] < total) & ~full(c), partial(step, size=small), c)

    if small == cp:  # (tail=1: one loop, the body traced once)
        return lax.while_loop(lambda c: c[0] < total, partial(step, size=cp), (i32(0), carry))[1]
    return lax.while_loop(lambda c: c[0] < total, phases, (i32(0), carry))[1]


def read_rows(rows, start, n: int):
    """(keys, nodes) (n,) of rows [start, start + n) of (m, 2) ``rows``."""
    kn = lax.dynamic_slice(rows, (start, jnp.int32(0)), (n, 2))
    return kn[:, 0], kn[:, 1]


def _lower_bound(rows, base, count, queries):
    """For each query q, the first i in [0, count) with key[base + i] >= q (keys sorted)."""
    lo = jnp.zeros(queries.shape, jnp.int32)
    hi = jnp.full(queries.shape, count, jnp.int32)
    n = rows.shape[0]
    # a range of ``count`` halves to empty in bit_length(count) steps: an empty source (the
    # pending frontier unless overflowed) costs none, a short one (culled markers) few
    steps = 32 - lax.clz(jnp.asarray(count, jnp.int32))

    def body(_, c):
        lo, hi = c
        mid = (lo + hi) // 2
        i = jnp.minimum(base + mid, n - 1)
        key = rows[i, 0]
        less = (key < queries) & (lo < hi)
        return jnp.where(less, mid + 1, lo), jnp.where(less | (lo >= hi), hi, mid)

    return lax.fori_loop(0, steps, body, (lo, hi))[0]


def _histogram_starts(rows, base, count, n_keys: int, chunk: int = PLACE_CHUNK, tail: int = 16):
    """The first row of each key 0..n_keys (as :func:`_lower_bound`) of ``rows[base:base+count]``
    (sorted keys), from a histogram of the keys (cost ~ count + n_keys)."""
    def body(c, cp):
        off, hist = c
        start = jnp.minimum(base + off, rows.shape[0] - cp)
        key, _ = read_rows(rows, start, cp)
        i = start - base + jnp.arange(cp, dtype=jnp.int32)
        ok = (i >= off) & (i < count)
        return off + cp, hist.at[jnp.where(ok, key, n_keys)].add(1, mode="drop")

    hist = chunked(body, min(chunk, rows.shape[0]), count,
                   (jnp.int32(0), jnp.zeros(n_keys, jnp.int32)), tail)[1]
    return jnp.concatenate([jnp.zeros(1, jnp.int32), jnp.cumsum(hist, dtype=jnp.int32)])


def source_counts(sources, num_views: int, *, short: bool = True, chunk: int = PLACE_CHUNK,
                  tail: int = 16):
    """((G, K) pairs per group and view, [per-source key run starts]) of :func:`place` sources.

    Run starts come from a binary search per key; with ``short`` (sources that may be shorter
    than their key range: an update's few expansions over every pass and view) a source shorter
    than its key range is counted by a histogram instead (a second code path to compile), read
    in chunks as :func:`chunked` (``chunk``, ``tail``)."""
    K = num_views
    starts, counts = [], []
    for rows, base, count, groups, *_ in sources:
        n_keys = groups * K
        queries = jnp.arange(n_keys + 1, dtype=jnp.int32)

        def search(r, b, c, queries=queries):
            return _lower_bound(r, b, c, queries)

        if short:
            st = lax.cond(count < n_keys, partial(_histogram_starts, n_keys=n_keys, chunk=chunk,
                                                  tail=tail), search, rows, base, count)
        else:
            st = search(rows, base, count)
        starts.append(st)
        counts.append((st[1:] - st[:-1]).reshape(groups, K))
    return jnp.concatenate(counts, 0), starts


def place(sources, num_views: int, out, *, short: bool = True):
    """Merge view-sorted sources into one view-major list.

    ``sources``: list of (rows (n, 2) int32, base, count, num_groups[, node_map]):
    rows[base:base+count] are (group * num_views + view, node) pairs sorted by key (with a
    ``node_map``: the node is ``node_map[rows[i, 1]]``). Groups of all sources are ordered
    source by source. ``out``: (view, node) int32 buffers of the output capacity (two 1-D
    outputs written directly: splitting one (n, 2) buffer copied both halves).

    Returns (view, node (capacity,): ``out`` written below the total, its rows past the total
    unchanged; offsets (K+1,), counts (K,)). ``short``: as in :func:`source_counts`.
    """
    counts, starts = source_counts(sources, num_views, short=short)
    per_view = jnp.sum(counts, 0)
    offsets = jnp.concatenate([jnp.zeros(1, jnp.int32), jnp.cumsum(per_view).astype(jnp.int32)])
    view, node = place_into(out, sources, counts, starts, offsets[:-1], num_views)
    return view, node, offsets, per_view


def scatter_pairs(out, dest, view, node):
    """Write (view, node) at rows ``dest`` (out of range: dropped) of ``out``: an (n, 2) array or
    a tuple of (n,) arrays (view, node[, margin]; margins of new pairs are 0: unknown)."""
    if isinstance(out, tuple):
        vals = (view, node) + tuple(jnp.zeros(dest.shape, o.dtype) for o in out[2:])
        return tuple(o.at[dest].set(x, mode="drop", unique_indices=True)
                     for o, x in zip(out, vals))
    return out.at[dest].set(jnp.stack([view, node], -1), mode="drop", unique_indices=True)


def place_into(out, sources, counts, starts, base, num_views: int, *, chunk: int = PLACE_CHUNK,
               tail: int = 16):
    """Scatter the sources' pairs into ``out`` (see :func:`scatter_pairs`): the pairs of view v
    go from row ``base[v]`` (K,), group after group (``counts`` from :func:`source_counts`);
    each source read in chunks as :func:`chunked` (``chunk``, ``tail``)."""
    K = num_views
    before = jnp.cumsum(counts, 0) - counts  # (G, K) earlier groups of the same view
    n_out = (out[0] if isinstance(out, tuple) else out).shape[0]
    g0 = 0
    for (rows, rbase, count, groups, *node_map), st in zip(sources, starts):
        # a run of key k = g K + v is contiguous in the source and in the output: row i goes to
        # i + delta[k] (one small-table gather per pair)
        delta = (base[None, :] + before[g0:g0 + groups]).reshape(-1) - st[:-1]

        # only the live prefix, chunk by chunk: cost follows the count, not the capacity
        def body(c, cp, rows=rows, rbase=rbase, count=count, delta=delta, node_map=node_map):
            off, out = c
            # contiguous read; near the buffer's end the start is clamped (rows before ``off``
            # were placed by the previous chunk and are masked)
            start = jnp.minimum(rbase + off, rows.shape[0] - cp)
            key, node = read_rows(rows, start, cp)
            i = start - rbase + jnp.arange(cp, dtype=jnp.int32)
            ok = (i >= off) & (i < count)
            k = jnp.where(ok, key, 0)
            dest = jnp.where(ok, i + delta[k], n_out)
            node = node_map[0][node] if node_map else node
            return off + cp, scatter_pairs(out, dest, lax.rem(k, jnp.int32(K)), node)

        _, out = chunked(body, min(chunk, rows.shape[0]), count, (jnp.int32(0), out), tail)
        g0 += groups
    return out
