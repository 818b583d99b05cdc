"""Shade-list compaction: every cluster to shade gets exactly one slot, first clusters first, and
the overflow contract (retry, CapacityError, flagged coarser result)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given

import jaxrtg
from jaxrtg.aa import allocate, classify, compact, resolve, schedule
from tests.strategies.gbuffer import gbuffers, synthetic_gbuffer


def check_list(plan, lst):
    shade = np.asarray(plan.shade)
    rep = np.asarray(plan.rep)
    slot = np.asarray(lst.slot)
    h, w, s = shade.shape
    count = int(lst.count)
    assert count == shade.sum()
    assert bool(lst.overflow) == (count > lst.capacity)
    # Slots of clusters to shade are a permutation of 0..count-1; others are -1.
    assert np.all(slot[~shade] == -1)
    assert sorted(slot[shade].tolist()) == list(range(count))
    # Every pixel's first cluster comes before any later cluster.
    if shade[..., 1:].any() and shade[..., 0].any():
        assert slot[..., 0][shade[..., 0]].max() < slot[..., 1:][shade[..., 1:]].min()
    sample, cluster, valid = (np.asarray(a) for a in (lst.sample, lst.cluster, lst.valid))
    assert valid.sum() == min(count, lst.capacity)
    for y, x, c in np.argwhere(shade):
        j = slot[y, x, c]
        if j < lst.capacity:
            assert sample[j] == (y * w + x) * s + rep[y, x, c]
            assert cluster[j] == c


@given(gbuffers(spp=(16,)))
def test_compaction_invariants(g):
    plan = classify(g, normal_tol_deg=20.0)
    lst, tries = schedule(plan)
    assert not bool(lst.overflow)
    check_list(plan, lst)


def test_overflow_flag_without_truncation():
    g = synthetic_gbuffer(np.random.default_rng(5), 3, 4, 16, normal_jitter=0.5)
    plan = classify(g, depth_tol=0.0)  # every covered sample is its own cluster
    lst = compact(plan, capacity=16)  # one slot per pixel: far too few
    assert bool(lst.overflow) and int(lst.count) > 16
    check_list(plan, lst)


def test_schedule_retries_to_the_true_count():
    g = synthetic_gbuffer(np.random.default_rng(6), 3, 4, 16)
    plan = classify(g, depth_tol=0.0)
    lst, tries = schedule(plan, capacity=16)
    assert tries == 2 and not bool(lst.overflow) and lst.capacity >= int(lst.count)
    check_list(plan, lst)


def test_no_retry_raises_capacity_error():
    g = synthetic_gbuffer(np.random.default_rng(6), 3, 4, 16)
    plan = classify(g, depth_tol=0.0)
    with pytest.raises(jaxrtg.CapacityError, match="shade list overflowed: .* capacity 16"):
        schedule(plan, capacity=16, retry=False)


def test_non_strict_returns_flagged_coarser_image():
    g = synthetic_gbuffer(np.random.default_rng(7), 3, 4, 16, background=0.0)
    plan = classify(g, depth_tol=0.0)
    lst, tries = schedule(plan, capacity=12, strict=False)  # one slot per pixel
    assert tries == 1 and bool(lst.overflow) and lst.capacity == 12
    # Colour each slot by its slot index + 1; clusters that did not fit take their pixel's first
    # cluster's colour, so every pixel is a mix of colours of its own shaded clusters.
    colors = np.repeat(np.arange(1, lst.capacity + 1, dtype=np.float32)[:, None], 3, axis=1)
    img = np.asarray(resolve(plan, lst, colors))
    slot = np.asarray(lst.slot)
    first = slot[..., 0]
    assert np.all(first < 12)
    np.testing.assert_allclose(img[..., 0], first + 1.0, rtol=0, atol=0)  # every other cluster overflowed


def test_allocate_bounds():
    assert allocate(100, 16) >= 100
    assert allocate(100, 1) == 100
    assert allocate(10_000, 16, expected=100.0) == 160_000
    with pytest.raises(jaxrtg.InputError, match="capacity_multiplier must be >= 1"):
        allocate(100, 16, capacity_multiplier=0.5)
