"""The certified update's parts against NumPy: suspects found from packed flag words
(``pack_bits`` / ``select_bits``), moved items counted from their bits (``bits_before``), the
items that stay copied tile by tile (``_copy_kept``), short sources counted by histogram; and
certificates stay valid for any weight kappa of the distance tests."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, strategies as st

import jaxrtg.lod as lod
from jaxrtg.lod import certify, compaction, update_kernel, updates
from jaxrtg.lod.certify import ITEM_CHUNK, SELECT
from jaxrtg.lod.compaction import bit_counts, pack_bits, select_bits
from tests.lod.checks import CAPACITY, assert_same_cut, check_partition
from tests.strategies import NUM_VIEWS

_select = jax.jit(lambda mask, q0: _select_impl(mask, q0))


def _select_impl(mask, q0):
    words = pack_bits(mask)
    inc = bit_counts(words)
    return select_bits(words, inc, q0, SELECT), inc[-1]


def _flags(seed, density, clustered):
    """ITEM_CHUNK suspect flags: independent, or in runs (siblings of a collapse sit together)."""
    rng = np.random.default_rng(seed)
    if not clustered:
        return rng.random(ITEM_CHUNK) < density
    starts = rng.random(ITEM_CHUNK) < density / 8
    run = np.convolve(starts, np.ones(8, int))[:ITEM_CHUNK]
    return run > 0


@given(st.integers(0, 2**31 - 1), st.sampled_from([0.0, 0.001, 0.02, 0.3, 1.0]), st.booleans(),
       st.integers(0, 3))
def test_select_bits_finds_the_set_flags_in_order(seed, density, clustered, round_):
    mask = _flags(seed, density, clustered)
    want = np.flatnonzero(mask)
    q0 = round_ * SELECT
    rows, total = _select(jnp.asarray(mask), jnp.int32(q0))
    assert int(total) == want.size
    got = np.asarray(rows)[:max(min(SELECT, want.size - q0), 0)]
    np.testing.assert_array_equal(got, want[q0:q0 + SELECT])


def _bits_of(moved_rows, n_words):
    bits = np.zeros(n_words, np.uint32)
    np.add.at(bits, moved_rows >> 5, (np.uint32(1) << (moved_rows & 31).astype(np.uint32)))
    return bits


@given(st.integers(0, 2**31 - 1))
def test_bits_before_counts_the_moved_rows_below(seed):
    rng = np.random.default_rng(seed)
    n = 5000
    moved = np.flatnonzero(rng.random(n) < rng.choice([0.0, 0.01, 0.5]))
    bits = _bits_of(moved, n // 32 + 2)
    rows = np.sort(rng.integers(0, n, 40)).astype(np.int32)
    got = np.asarray(jax.jit(update_kernel.bits_before)(jnp.asarray(bits), jnp.asarray(rows)))
    np.testing.assert_array_equal(got, np.searchsorted(moved, rows))


_copy = jax.jit(update_kernel._copy_kept)


@pytest.mark.parametrize("case", ["sparse", "dense", "none", "all", "tiny"])
def test_copy_kept_equals_numpy(case):
    """Rows that stay land at base[v] + (their rank among the view's rows that stay), in order;
    no other output row is written: long views with few moved rows (clean tiles), many moved
    rows and short views (dirty tiles), no or every row moved, a list shorter than one tile."""
    rng = np.random.default_rng(["sparse", "dense", "none", "all", "tiny"].index(case))
    k = 1 if case == "tiny" else 37
    n_rows = 50 if case == "tiny" else 2 * ITEM_CHUNK + 4321
    count = n_rows - 7
    sizes = rng.multinomial(count, rng.dirichlet(np.full(k, 0.3)))  # some views empty
    views = np.full(n_rows, -1, np.int32)
    views[:count] = np.repeat(np.arange(k), sizes)
    nodes = rng.integers(0, 10**6, n_rows).astype(np.int32)
    dm = rng.random(n_rows + ITEM_CHUNK).astype(np.float32)
    p = {"sparse": 0.003, "dense": 0.3, "none": 0.0, "all": 1.0, "tiny": 0.2}[case]
    moved = rng.random(count) < p
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int32)
    stay = np.array([np.sum(~moved[offsets[v]:offsets[v + 1]]) for v in range(k)])
    gaps = rng.integers(0, 50, k)  # room for new items after each view's rows that stay
    base = np.concatenate([[0], np.cumsum(stay + gaps)[:-1]]).astype(np.int32)
    out_rows = int((stay + gaps).sum()) + 64
    bits = _bits_of(np.flatnonzero(moved), n_rows // 32 + ITEM_CHUNK // 32 + 2)
    moved_before = np.searchsorted(np.flatnonzero(moved), offsets).astype(np.int32)
    outs = (jnp.full(out_rows, -7, jnp.int32), jnp.full(out_rows, -7, jnp.int32),
            jnp.full(out_rows, -7.0, jnp.float32))
    got = _copy(outs, jnp.asarray(views), jnp.asarray(nodes), jnp.asarray(dm),
                jnp.int32(count), jnp.asarray(offsets), jnp.asarray(bits),
                jnp.asarray(moved_before), jnp.asarray(base))
    want = [np.full(out_rows, -7, np.int32), np.full(out_rows, -7, np.int32),
            np.full(out_rows, -7.0, np.float32)]
    for v in range(k):
        rows = np.arange(offsets[v], offsets[v + 1])
        rows = rows[~moved[rows]]
        dest = base[v] + np.arange(rows.size)
        want[0][dest], want[1][dest], want[2][dest] = v, nodes[rows], dm[rows]
    for g, w, name in zip(got, want, ("view", "node", "margin")):
        np.testing.assert_array_equal(np.asarray(g), w, err_msg=f"{case}: {name}")


@pytest.mark.parametrize("count", [0, 3, 500, 4000])
def test_source_counts_by_histogram_equal_binary_search(count):
    """Sources shorter than their key range are counted by histogram, longer ones by binary
    search: both give the first row of every key."""
    rng = np.random.default_rng(count)
    k, groups = 16, 8
    keys = np.sort(rng.integers(0, groups * k, count)).astype(np.int32)
    rows = np.zeros((5000, 2), np.int32)
    rows[7:7 + count, 0] = keys
    counts, starts = jax.jit(lambda r, c: compaction.source_counts([(r, 7, c, groups)], k))(
        jnp.asarray(rows), jnp.int32(count))
    want = np.searchsorted(keys, np.arange(groups * k + 1))
    np.testing.assert_array_equal(np.asarray(starts[0]), want)
    np.testing.assert_array_equal(np.asarray(counts).reshape(-1), np.diff(want))


@pytest.mark.parametrize("kappa", [1.0, 8.0, certify.KAPPA_MAX])
@pytest.mark.parametrize("motion", ["translate", "rotate"])
def test_certificates_hold_for_any_kappa(tree257, monkeypatch, kappa, motion):
    """Whatever weight the distance tests get (chosen from the first update's motion), the
    certified updates that follow equal fresh cuts, for motion of either kind."""
    tree, _ = tree257
    monkeypatch.setattr(updates, "choose_kappa", lambda *a: kappa)
    rng = np.random.default_rng(int(kappa) + len(motion))
    k = NUM_VIEWS  # (the update tests' view count: their compiled programs are shared)
    with jax.enable_x64(True):
        pos, d = rng.uniform(-0.5, 1.5, (k, 3)), rng.normal(size=(k, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        c = lod.cut(tree, lod.Views(pos, d, 32), 1.0, capacity=CAPACITY)
        certified = 0
        for frame in range(4):
            if motion == "translate":
                pos = pos + rng.normal(size=pos.shape) * 3e-3
            else:
                d = d + rng.normal(size=d.shape) * 3e-3
                d /= np.linalg.norm(d, axis=1, keepdims=True)
            views = lod.Views(pos, d, 32)
            c = lod.update(tree, c, views, 1.0)
            assert c.state.kappa == kappa
            certified += c.stats["certified"] if c.stats["certified_update"] else 0
            assert_same_cut(c, lod.cut(tree, views, 1.0, capacity=CAPACITY), k,
                            what=f"kappa {kappa} {motion} frame {frame}")
            check_partition(tree, c, k)
        assert certified > 0


def _certify_want(views, margins, count, motion):
    """NumPy: (margins less motion, suspect rows) of one list as certify computes them (motion
    per tile of TILE items: its view's when the tile's first and last items share a view, else
    the largest)."""
    last = len(views) - 1
    i = np.arange(count)
    t0 = i // certify.TILE * certify.TILE
    first, end = views[np.minimum(t0, last)], views[np.minimum(t0 + certify.TILE - 1, last)]
    mt = np.where((first == end)[:, None], motion[np.clip(first, 0, len(motion) - 1)],
                  motion.max(0))
    m = margins[:count]
    return m - mt[:, 0], np.flatnonzero(m <= mt[:, 1])


_certify = jax.jit(certify.certify, static_argnames=("dm_base",))


@pytest.mark.parametrize("density", [0.1, 0.6])
def test_certify_splits_both_lists_as_numpy(density):
    """Both lists in one loop (several chunks, a chunk with more suspects than SELECT, counts
    short of the buffers): margins less motion in list g's rows of dm, the suspects of each list
    in item order; at density 0.6 the longer list's suspects overflow their buffer (its first
    rows still right) and the shorter one's do not."""
    rng = np.random.default_rng(int(density * 10))
    k = 5
    motion = np.sort(rng.uniform(0.0, 1.0, (k, 2)), 1).astype(np.float32)
    lists, counts = [], []
    for n, count in ((40_000, 37_123), (70_000, 65_001)):
        views = np.sort(rng.integers(0, k, n)).astype(np.int32)
        nodes = rng.integers(0, 1 << 20, n).astype(np.int32)
        # suspects (margin below the threshold) with the given density, a few exact ties
        low = rng.random(n) < density
        margins = np.where(low, rng.uniform(-1.0, 0.0, n), rng.uniform(1.0, 2.0, n))
        margins[:50] = motion[views[:50], 1]
        lists.append((views, nodes, margins.astype(np.float32)))
        counts.append(count)
    dm_base = 40_000 + ITEM_CHUNK
    dm = jnp.zeros(dm_base + 70_000 + ITEM_CHUNK, jnp.float32)
    cap = certify.suspect_capacity(40_000)
    sus = [[jnp.zeros(cap, jnp.int32) for _ in range(3)] for _ in range(2)]
    dm, sus, n_sus, over = _certify([tuple(map(jnp.asarray, x)) for x in lists],
                                    [jnp.int32(c) for c in counts], jnp.asarray(motion), dm, sus,
                                    dm_base=dm_base)
    dm = np.asarray(dm)
    for g, ((views, nodes, margins), count) in enumerate(zip(lists, counts)):
        want_dm, rows = _certify_want(views, margins, count, motion)
        np.testing.assert_allclose(dm[g * dm_base:g * dm_base + count], want_dm, rtol=0,
                                   atol=1e-6, err_msg=f"list {g}")
        assert int(n_sus[g]) == rows.size, f"list {g}"
        assert bool(over[g]) == (rows.size > cap), f"list {g}: {rows.size} suspects, cap {cap}"
        r = rows[:cap]
        for got, want, what in zip(sus[g], (views[r], nodes[r], r), ("view", "node", "position")):
            np.testing.assert_array_equal(np.asarray(got)[:r.size], want,
                                          err_msg=f"list {g} suspects' {what}")
    if density > 0.5:
        assert bool(over[1]) and not bool(over[0])
