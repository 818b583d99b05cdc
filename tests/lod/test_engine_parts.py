"""The cut engine's parts against brute force: blocked prefix counts (``exclusive_ranks``) and
the tree's kernel arrays (packed node data, the level-order expansion table)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, strategies as st

import jaxrtg.lod as lod
from jaxrtg.lod.ranks import category_ranks, exclusive_ranks, pair_destinations, pair_ranks
from tests.lod.conftest import surfels
from tests.strategies import surfel_sets

_ranks = jax.jit(exclusive_ranks)
_categories = jax.jit(category_ranks, static_argnums=1)
_pairs = jax.jit(pair_ranks, static_argnums=2)
_dests = jax.jit(lambda a, b, st: pair_destinations(a, b, list(st)))


@given(st.sampled_from([1, 2, 3]), st.sampled_from([100, 1024, 4096, 12288]),
       st.floats(0.0, 1.0), st.integers(0, 2**31 - 1))
def test_exclusive_ranks_equal_cumsum(m, n, density, seed):
    # 1024 is below the blocked path's minimum (cumsum fallback), 100 not a multiple of 256
    rng = np.random.default_rng(seed)
    masks = rng.random((m, n)) < density
    ranks, totals = _ranks(jnp.asarray(masks))
    assert np.array_equal(np.asarray(ranks), np.cumsum(masks, 1) - masks)
    assert np.array_equal(np.asarray(totals), masks.sum(1))


def test_exclusive_ranks_all_set_fills_every_field():
    # every field at its largest block sums (256 per group of 256): no carry between fields
    masks = np.ones((3, 4096), bool)
    ranks, totals = _ranks(jnp.asarray(masks))
    assert np.array_equal(np.asarray(ranks), np.tile(np.arange(4096), (3, 1)))
    assert np.array_equal(np.asarray(totals), [4096] * 3)


@given(st.sampled_from([1, 2, 3]), st.sampled_from([1024, 4096, 65536]), st.integers(0, 2**31 - 1))
def test_category_ranks_are_a_stable_partition(k, n, seed):
    cat = np.random.default_rng(seed).integers(0, k + 1, n).astype(np.int32)  # k: none
    rank, totals = _categories(jnp.asarray(cat), k)
    want = np.zeros(n, np.int64)
    for c in range(k):
        want[cat == c] = np.arange(np.sum(cat == c))
    assert np.array_equal(np.asarray(rank), want)
    assert np.array_equal(np.asarray(totals), [np.sum(cat == c) for c in range(k)])


@given(st.sampled_from([1, 2, 3]), st.sampled_from([256, 2048, 32768]),
       st.sampled_from([0.0, 0.5, 1.0]), st.integers(0, 2**31 - 1))
def test_pair_ranks_equal_the_interleaved_partition(k, n, none, seed):
    # the interleaved sequence cat0[0], cat1[0], cat0[1], ... partitioned stably by NumPy;
    # none=0: every slot in a category (fields at their largest sums, 512 per group)
    rng = np.random.default_rng(seed)
    cat = rng.integers(0, k, (n, 2)).astype(np.int32)
    cat[rng.random((n, 2)) < none * 0.3] = k
    r0, r1, totals = _pairs(jnp.asarray(cat[:, 0]), jnp.asarray(cat[:, 1]), k)
    flat = cat.reshape(-1)
    want = np.zeros(2 * n, np.int64)
    for c in range(k):
        want[flat == c] = np.arange(np.sum(flat == c))
    assert np.array_equal(np.stack([np.asarray(r0), np.asarray(r1)], 1).reshape(-1), want)
    assert np.array_equal(np.asarray(totals), [np.sum(flat == c) for c in range(k)])
    # destinations: each category from its start, "none" to the last start
    starts = rng.integers(-1000, 10**6, k + 1).astype(np.int32)
    d0, d1, _ = _dests(jnp.asarray(cat[:, 0]), jnp.asarray(cat[:, 1]), jnp.asarray(starts))
    got = np.stack([np.asarray(d0), np.asarray(d1)], 1).reshape(-1)
    assert np.array_equal(got, np.where(flat < k, starts[np.minimum(flat, k)] + want, starts[k]))


def test_pair_ranks_one_category_counts_both_children():
    # every slot in category 0: ranks 0..2n-1 in slot order, a group's field reaches 512
    z = jnp.zeros(1024, jnp.int32)
    r0, r1, totals = _pairs(z, z, 3)
    assert np.array_equal(np.asarray(r0), 2 * np.arange(1024))
    assert np.array_equal(np.asarray(r1), 2 * np.arange(1024) + 1)
    assert np.array_equal(np.asarray(totals), [2048, 0, 0])


def test_rank_sizes_are_checked():
    with pytest.raises(ValueError, match="multiple of 256"):
        pair_ranks(jnp.zeros(300, jnp.int32), jnp.zeros(300, jnp.int32), 3)
    with pytest.raises(ValueError, match="<= 3 categories"):
        category_ranks(jnp.zeros(1024, jnp.int32), 4)


def _check_table(tree):
    tr = tree.arrays
    rows, cone_rows = np.asarray(tr.rows), np.asarray(tr.cone_rows)
    inner_node, rank = np.asarray(tr.inner_node), np.asarray(tr.inner_rank)
    sphere, cone = np.asarray(tr.sphere), np.asarray(tr.cone)
    left, right = np.asarray(tree.left), np.asarray(tree.right)
    # the packed node data: radius negative for leaves
    assert np.array_equal(sphere[:, :3], np.asarray(tree.center))
    assert np.array_equal(sphere[:, 3], np.where(left < 0, -1, 1) * np.asarray(tree.radius))
    assert np.array_equal(cone, np.c_[np.asarray(tree.cone_axis), np.asarray(tree.cone_angle)])
    ints = rows[:, -4:].view(np.int64 if rows.dtype == np.float64 else np.int32)
    inner = np.flatnonzero(left >= 0)
    assert rows.shape == (inner.size + 1, 12) and cone_rows.shape == (inner.size + 1, 8)
    # level order: rows by depth, left to right (pre-order ids within a depth)
    nodes = inner_node[:-1]
    assert np.array_equal(np.sort(nodes), inner)
    key = tree.level[nodes].astype(np.int64) * tree.num_nodes + nodes
    assert (np.diff(key) > 0).all()
    assert np.array_equal(rank[nodes], np.arange(nodes.size))
    assert (rank[left < 0] == -1).all()
    kids = np.stack([left[nodes], right[nodes]], 1)
    assert np.array_equal(ints[:-1, 2:], kids)
    assert np.array_equal(ints[:-1, :2], rank[kids])
    assert np.array_equal(rows[:-1, 0:4], sphere[kids[:, 0]])
    assert np.array_equal(rows[:-1, 4:8], sphere[kids[:, 1]])
    assert np.array_equal(cone_rows[:-1, 0:4], cone[kids[:, 0]])
    assert np.array_equal(cone_rows[:-1, 4:8], cone[kids[:, 1]])
    # the virtual root: only child the root, second child absent
    assert inner_node[-1] == 0 and ints[-1, 2] == 0 and ints[-1, 3] == -1
    assert np.array_equal(rows[-1, 0:4], sphere[0])


@given(surfel_sets())
def test_expansion_table_rows_hold_the_children(surf):
    with jax.enable_x64(True):
        _check_table(lod.build_tree(*surf))


def test_expansion_table_float32_and_single_leaf():
    _check_table(lod.build_tree(*surfels(300)))
    _check_table(lod.build_tree(*surfels(1)))
