"""compaction.chunk_of reads the same items as indexing by min(off + t, n - 1), on both of its
paths (a slice, or at the end of a full buffer a shifted slice) and for short buffers;
compaction.chunked_lists visits each list's items once, in order, in chunks of its sizes."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrtg.lod.certify import ITEM_CHUNK
from jaxrtg.lod.compaction import chunk_of, chunked_lists

_read = jax.jit(chunk_of, static_argnums=2)


@pytest.mark.parametrize("n", [ITEM_CHUNK // 2, ITEM_CHUNK, ITEM_CHUNK + 777, 3 * ITEM_CHUNK])
def test_chunk_of_equals_clamped_indexing(n):
    x = jnp.arange(n, dtype=jnp.int32) * 3 + 1
    t = np.arange(ITEM_CHUNK)
    for off in sorted({0, 5, ITEM_CHUNK, n - ITEM_CHUNK, n - 1, max(n - 10, 0)}):
        if off < 0 or off >= n:
            continue
        want = np.asarray(x)[np.minimum(off + t, n - 1)]
        np.testing.assert_array_equal(np.asarray(_read(x, jnp.int32(off), ITEM_CHUNK)), want,
                                      err_msg=f"n={n} off={off}")


def _visits(counts, cp, tail):
    """(list, offset, size) of each chunk chunked_lists hands its body, in order."""
    def body(c, g, off, cp):
        k, log = c
        return k + 1, log.at[k].set(jnp.stack([g, off, jnp.int32(cp)]))

    k, log = jax.jit(lambda n0, n1: chunked_lists(body, cp, (n0, n1),
                                                  (jnp.int32(0), jnp.zeros((64, 3), jnp.int32)),
                                                  tail=tail))(*map(jnp.int32, counts))
    return [tuple(r) for r in np.asarray(log)[:int(k)]]


@pytest.mark.parametrize("tail", [1, 4])
@pytest.mark.parametrize("counts", [(0, 0), (0, 5), (5, 0), (8, 8), (13, 17), (16, 3), (1, 1)])
def test_chunked_lists_visits_each_list_in_order(counts, tail):
    cp = 8
    small = cp // tail
    want = []
    for g, n in enumerate(counts):  # what chunked does for each list alone
        off = 0
        while off + cp <= n and small < cp:
            want.append((g, off, cp))
            off += cp
        while off < n:
            want.append((g, off, small))
            off += small
    assert _visits(counts, cp, tail) == want


def test_certified_updates_over_several_chunks_equal_fresh(sphere4096):
    """Lists longer than two item chunks: the certified update reads them by slices, the last
    chunk of a full buffer shifted; frame after frame it equals a fresh cut."""
    from jaxrtg import lod
    from tests.lod.checks import assert_same_cut

    tree, pos, d, first = sphere4096
    k, cap = len(pos), first.stats["capacity"]
    rng = np.random.default_rng(11)
    # (a copy of the shared cut: update consumes its previous cut)
    c = lod.cut(tree, lod.Views(pos, d, 64), 0.25, capacity=cap)
    assert len(c) > 2 * ITEM_CHUNK
    certified = []
    for _ in range(3):
        pos = pos + rng.normal(scale=1e-3, size=pos.shape)
        d = d + rng.normal(scale=1e-3, size=d.shape)
        views = lod.Views(pos, d, 64)
        c = lod.update(tree, c, views, 0.25)
        certified.append(c.stats["certified"] if c.stats["certified_update"] else 0)
        assert_same_cut(c, lod.cut(tree, views, 0.25, capacity=cap), k)
    assert certified[0] == 0 and min(certified[1:]) > len(c) // 2
