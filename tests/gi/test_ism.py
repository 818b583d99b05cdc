"""Imperfect shadow maps: pull-push, agreement with exact visibility, capacity contract, IR."""

from __future__ import annotations

import numpy as np
import jax.numpy as jnp
import pytest
from hypothesis import given, strategies as st

import jaxrtg
import jaxrtg.gi as gi

from tests.gi.conftest import R


@pytest.fixture(scope="module")
def setup(ism_inputs):
    return ism_inputs


def _agreement(m, vpls, rec, exact, mask):
    vis = gi.ism_pair_visibility(m.depth, vpls.position, vpls.normal, jnp.asarray(rec.position),
                                 jnp.asarray(rec.normal), resolution=m.resolution)
    return gi.agreement(np.asarray(vis), exact, mask)


def test_cut_ism_agrees_with_exact_visibility_and_beats_uniform(setup):
    """Acceptance at R = 32: >= 95 % of the shadow tests agree (pairs with both cosines > 0);
    the cut agrees at least as often as uniform points at the same point budget."""
    tree, vpls, rec, exact, mask = setup
    cut = gi.ism(tree, vpls, R, points="cut")
    uni = gi.ism(tree, vpls, R, points="uniform")
    assert uni.stats["budget"] == round(cut.stats["splats"] / len(vpls))
    a_cut = _agreement(cut, vpls, rec, exact, mask)
    a_uni = _agreement(uni, vpls, rec, exact, mask)
    assert a_cut["pairs"] > 10000
    assert a_cut["agree"] >= 0.95, a_cut
    assert a_cut["agree"] >= a_uni["agree"], (a_cut, a_uni)
    assert cut.stats["empty_after"] == 0.0 and cut.stats["empty_before"] > 0


@given(st.integers(0, 2**31 - 1), st.sampled_from([2, 4, 8]), st.floats(0.05, 0.95))
def test_pull_push_keeps_splats_and_fills_every_hole(seed, r, fill):
    rng = np.random.default_rng(seed)
    d = rng.uniform(1, 10, (3, r, r)).astype(np.float32)
    d[rng.random(d.shape) > fill] = np.inf
    d[2] = np.inf                                      # a wholly empty map stays empty
    out = np.asarray(gi.pull_push(jnp.asarray(d)))
    kept = np.isfinite(d)
    np.testing.assert_array_equal(out[kept], d[kept])
    for k in range(2):
        if kept[k].any():
            assert np.isfinite(out[k]).all()
            assert out[k].min() >= d[k][kept[k]].min() and out[k].max() <= d[k][kept[k]].max()
    assert np.isinf(out[2]).all()


def test_pull_push_pinned_example():
    d = np.full((1, 2, 2), np.inf, np.float32)
    d[0, 0, 0], d[0, 1, 1] = 2.0, 4.0
    np.testing.assert_array_equal(np.asarray(gi.pull_push(jnp.asarray(d)))[0], [[2, 3], [3, 4]])


def test_footprint_capacity_contract(setup):
    tree, vpls, *_ = setup
    full = gi.ism(tree, vpls, R, points="cut")
    need = full.stats["footprints"]
    assert need > 8
    with pytest.raises(jaxrtg.CapacityError):
        gi.ism(tree, vpls, R, footprint_capacity=4, retry=False, cut=None)
    coarse = gi.ism(tree, vpls, R, footprint_capacity=4, strict=False)
    assert coarse.stats["overflow"] and coarse.stats["footprints"] == need
    retried = gi.ism(tree, vpls, R, footprint_capacity=4)
    assert not retried.stats["overflow"] and retried.stats["retries"] >= 1
    np.testing.assert_array_equal(np.asarray(retried.raw), np.asarray(full.raw))


def test_ir_with_isms_matches_ir_with_exact_visibility(frame_ism, frame_exact_few):
    """Acceptance (same VPLs): mean within 5 %, 8x8 block RMS <= 10 %."""
    assert frame_ism.stats["vpls"] == frame_exact_few.stats["vpls"]
    st = gi.image_stats(frame_ism.indirect, frame_exact_few.indirect)
    assert np.all(np.abs(st["mean_rel"]) <= 0.05), st
    assert st["block_rms"] <= 0.10, st
    assert frame_ism.stats["empty_after"] <= 0.01


@given(st.lists(st.integers(0, 300), min_size=1, max_size=12), st.integers(0, 2**31 - 1))
def test_block_layout_holds_every_pair_once_in_order(counts, seed):
    """The splat's blocks (one view each, BLOCK slots) hold exactly the cut's pairs, view by
    view in their order, whatever the counts (views without pairs, a view of several blocks)
    and whatever lies past the pairs in the buffer."""
    from jaxrtg.gi.node_splat import BLOCK, block_layout, num_blocks

    rng = np.random.default_rng(seed)
    count = np.asarray(counts, np.int32)
    offsets = np.concatenate([[0], np.cumsum(count)]).astype(np.int32)
    pairs = int(offsets[-1])
    buf = rng.integers(-5, 1 << 20, pairs + 37).astype(np.int32)   # garbage past the pairs
    buf[:pairs] = rng.integers(0, 1 << 20, pairs)
    view, node = (np.asarray(a) for a in block_layout(jnp.asarray(buf), jnp.asarray(offsets),
                                                      jnp.asarray(count),
                                                      blocks=num_blocks(pairs, len(count))))
    assert node.shape[1] == BLOCK
    full = node >= 0
    assert np.all(view[full.any(axis=1)] >= 0) and np.all(~full[view < 0])
    np.testing.assert_array_equal(np.repeat(view, BLOCK)[full.reshape(-1)],
                                  np.repeat(np.arange(len(count)), count))
    np.testing.assert_array_equal(node[full], buf[:pairs])
