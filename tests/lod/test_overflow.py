"""Capacity contract: every undersized capacity is flagged, the coarser cut is valid, the retry
gives the exact cut, and nothing is ever silently truncated."""

from __future__ import annotations

import jax
import pytest

import jaxrtg
import jaxrtg.lod as lod
from tests.lod.checks import CAPACITY, assert_same_cut, check_partition, check_structure
from tests.lod.conftest import random_views

K = 6


@pytest.fixture(scope="module")
def exact(tree257):
    tree, _ = tree257
    with jax.enable_x64(True):
        views = random_views(K, seed=11)
        return tree, views, lod.cut(tree, views, 1.0, capacity=CAPACITY)


def _check_capacities(exact, capacities):
    tree, views, full = exact
    required = full.stats["required_capacity"]
    assert required > 2 * K
    for cap in sorted({max(c, 1) for c in capacities(required)}):
        with jax.enable_x64(True):
            c = lod.cut(tree, views, 1.0, capacity=cap, strict=False)
        effective = c.stats["capacity"]
        assert c.overflow == (effective < required), (cap, effective, required)
        check_structure(c, K)
        check_partition(tree, c, K)  # a valid (coarser) cut either way
        if not c.overflow:
            assert_same_cut(c, full, K)
        else:
            assert len(c) + len(c.culled) < len(full) + len(full.culled)


def test_undersized_capacities_are_flagged_and_valid(exact):
    """The bounded form (in every run): one capacity per view, a quarter, a half, and the
    capacities just below and at the need."""
    _check_capacities(exact, lambda r: [K, r // 4, r // 2, r - 2, r - 1, r])


@pytest.mark.slow
def test_every_undersized_capacity_is_flagged_and_valid(exact):
    """The exhaustive form: every even capacity up to the need (``JAXRTG_SLOW=full``)."""
    _check_capacities(exact, lambda r: range(K, r + 1, 2))


def test_retry_gives_the_exact_cut(exact):
    tree, views, full = exact
    with jax.enable_x64(True):
        c = lod.cut(tree, views, 1.0, capacity=16)
    # the overflow's count of the whole cut sizes the retry: one step
    assert not c.overflow and c.stats["retries"] == 1
    assert c.stats["capacity"] >= c.stats["required_capacity"]
    assert_same_cut(c, full, K)


def test_no_retry_raises_capacity_error(exact):
    tree, views, _ = exact
    with jax.enable_x64(True), pytest.raises(jaxrtg.CapacityError, match="capacity=16"):
        lod.cut(tree, views, 1.0, capacity=16, retry=False)


def test_update_overflow_flagged_or_retried(exact):
    """An update that outgrows its capacity: flagged (a valid coarser cut), raised, or grown to
    the exact need in one retry."""
    tree, views, _ = exact
    with jax.enable_x64(True):
        moved = lod.Views(views.positions + 0.2, views.directions, 32)
        fresh = lod.cut(tree, moved, 1.0, capacity=CAPACITY)

        def previous():
            return lod.cut(tree, views, 1.0, capacity=CAPACITY)

        small = lod.update(tree, previous(), moved, 1.0, capacity=16, strict=False)
        assert small.overflow
        check_partition(tree, small, K)
        with pytest.raises(jaxrtg.CapacityError, match="capacity=16"):
            lod.update(tree, previous(), moved, 1.0, capacity=16, retry=False)
        again = lod.update(tree, previous(), moved, 1.0, capacity=16)
    assert not again.overflow and again.stats["retries"] == 1
    assert_same_cut(again, fresh, K)
