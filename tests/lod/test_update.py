"""update: incremental equals fresh (moving and rotating views, refitted moving surfels, tau
changes); amortized update equals fresh for the updated views and keeps the others."""

from __future__ import annotations

import jax
import numpy as np
import pytest
from hypothesis import given, strategies as st

import jaxrtg.lod as lod
import reference.lod as ref
from tests.lod.checks import CAPACITY, assert_same_cut, check_partition, per_view
from tests.strategies import NUM_VIEWS, surfel_sets, view_sets

K = NUM_VIEWS


def _rotate(d, angle, rng):
    """Each direction turned by ``angle`` about a random perpendicular axis (unit output)."""
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    axis = rng.normal(size=d.shape)
    axis -= (axis * d).sum(1, keepdims=True) * d
    # a random axis parallel to d (same generator stream as the views': seed 0) has no
    # perpendicular part: use one perpendicular to a coordinate axis instead
    fallback = np.cross(d, np.where(np.abs(d[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
    norm = np.linalg.norm(axis, axis=1, keepdims=True)
    axis = np.where(norm > 1e-6, axis, fallback)
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    out = np.cos(angle) * d + np.sin(angle) * axis
    return out / np.linalg.norm(out, axis=1, keepdims=True)


@given(surfel_sets(sizes=(257,)), view_sets(), st.sampled_from(["move", "rotate", "tau", "all"]),
       st.booleans(), st.integers(0, 2**31 - 1))
def test_incremental_equals_fresh(surf, vw, motion, backfaces, seed):
    _incremental_equals_fresh(surf, vw, motion, backfaces, seed)


def test_incremental_equals_fresh_pinned_rotation():
    """Pinned hypothesis counterexample: 257 uniform surfels and views from seed 0, all motions,
    motion seed 0: the rotation helper's random axes were parallel to two view directions (the
    same generator stream), which made them NaN."""
    rng = np.random.default_rng(0)
    p = rng.random((257, 3))
    n = rng.normal(size=(257, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    surf = (p, n, rng.uniform(1e-5, 2e-3, 257))
    rng = np.random.default_rng(0)
    pos = rng.uniform(-0.5, 1.5, (K, 3))
    d = rng.normal(size=(K, 3))
    _incremental_equals_fresh(surf, (pos, d / np.linalg.norm(d, axis=1, keepdims=True)), "all",
                              False, 0)


def _incremental_equals_fresh(surf, vw, motion, backfaces, seed):
    rng = np.random.default_rng(seed)
    with jax.enable_x64(True):
        tree = lod.build_tree(*surf)
        pos, d = vw
        tau = 1.0
        c = lod.cut(tree, lod.Views(pos, d, 32), tau, capacity=CAPACITY, cull_backfaces=backfaces)
        for frame in range(4):
            if motion in ("move", "all"):
                pos = pos + rng.normal(size=pos.shape) * 0.05
            if motion in ("rotate", "all"):
                d = _rotate(d, 0.2, rng)
            if motion in ("tau", "all"):
                tau = float(rng.choice([0.5, 1.0, 2.0, 3.0]))
            views = lod.Views(pos, d, 32)
            c = lod.update(tree, c, views, tau)
            fresh = lod.cut(tree, views, tau, capacity=CAPACITY, cull_backfaces=backfaces)
            assert not c.overflow
            assert_same_cut(c, fresh, K, what=f"{motion} frame {frame}")
            check_partition(tree, c, K)


@given(surfel_sets(sizes=(257,)), view_sets(), st.integers(0, 2**31 - 1))
def test_incremental_equals_fresh_after_refit(surf, vw, seed):
    rng = np.random.default_rng(seed)
    p, n, a = surf
    with jax.enable_x64(True):
        tree = lod.build_tree(p, n, a)
        views = lod.Views(*vw, 32)
        c = lod.cut(tree, views, 1.0, capacity=CAPACITY)
        for frame in range(3):
            # surfels move (a shear plus noise): same topology, refitted node data
            p = p + 0.03 * np.c_[p[:, 1], np.zeros(len(p)), np.zeros(len(p))] \
                + 0.01 * rng.normal(size=p.shape)
            tree = lod.refit(tree, p, n, a)
            c = lod.update(tree, c, views, 1.0)
            fresh = lod.cut(tree, views, 1.0, capacity=CAPACITY)
            assert_same_cut(c, fresh, K, what=f"refit frame {frame}")


@pytest.mark.slow
@given(surfel_sets(sizes=(257,)), view_sets(), st.sampled_from([2, K - 1]))
def test_amortized_update(surf, vw, per_frame):
    """Exhaustive form (JAXRTG_SLOW=full): every example's subset capacity (a power of 2 over
    its own items) compiles an update program of its own."""
    _amortized_update(surf, vw, per_frame)


# (the subsets' previous items, times 1.5, are 4096 to 8192 in every frame: one power-of-2
# subset capacity, one compiled subset program for both cases)
@pytest.mark.parametrize("num_views, subsets", [(48, [[0, 1], [2, 4], [3, 5]]),
                                                (3, [[0, 1], [2, 0], [1, 2]])])
def test_amortized_update_bounded(sphere4096, num_views, subsets):
    """Bounded form of :func:`test_amortized_update`: the shared 4096-surfel sphere tree
    (float32), 2 views updated per frame of its 48 views (few; more pairs than one merge chunk
    of 32k, so the merge's chunk boundaries are exercised) and of 3 (all but one). One subset
    size and one tree: one compiled subset program for both (a subset size is a shape)."""
    tree, pos, d, first = sphere4096
    cap = first.stats["capacity"]
    pos, d = pos[:num_views], d[:num_views]
    c = lod.cut(tree, lod.Views(pos, d, 64), 0.25, capacity=cap)
    if num_views == 48:
        assert len(c) > 1 << 15
    _amortized_frames(tree, c, pos, d, subsets, lambda v: lod.cut(tree, v, 0.25, capacity=cap),
                      resolution=64, tau=0.25, step=0.05, one_program=True)


def _amortized_update(surf, vw, per_frame):
    with jax.enable_x64(True):
        tree = lod.build_tree(*surf)
        pos, d = vw
        c = lod.cut(tree, lod.Views(pos, d, 32), 1.0, capacity=CAPACITY)
        _amortized_frames(tree, c, pos, d, [lod.round_robin(K, per_frame, f) for f in range(3)],
                          lambda v: lod.cut(tree, v, 1.0, capacity=CAPACITY))


def _amortized_frames(tree, c, pos, d, subsets, fresh_cut, *, resolution=32, tau=1.0,
                      step=0.1, one_program=False):
    """Frames of moving views, the views ``subsets[frame]`` updated: they equal a fresh cut,
    the others keep their pairs, the lists stay sorted by view. ``one_program``: subsets of
    one size and capacity compile nothing after the first frame (the first frame's new
    buffers were uncommitted and the recycled ones committed: two programs each)."""
    from jaxrtg.lod import update_kernel
    from jaxrtg.lod.resources import ROOM

    k_views = len(pos)
    for frame, subset in enumerate(subsets):
        if frame == 1:
            compiled = (update_kernel.update_jit._cache_size(),
                        update_kernel.merge_jit._cache_size(), ROOM.cleared)
        pos = pos + step
        views = lod.Views(pos, d, resolution)
        new = lod.update(tree, c, views, tau, views_subset=subset)
        fresh = fresh_cut(views)
        assert new.stats["updated_views"] == len(subset)  # (the amortized path)
        assert np.array_equal(np.asarray(new.view),
                              np.repeat(np.arange(k_views), np.asarray(new.count)))
        for k in range(k_views):
            want = fresh if k in subset else c
            for a_, b_ in ((new, want), (new.culled, want.culled)):
                assert np.array_equal(per_view(a_, k), per_view(b_, k)), (frame, k)
        c = new
    if one_program:
        now = (update_kernel.update_jit._cache_size(), update_kernel.merge_jit._cache_size(),
               ROOM.cleared)
        # (unless the room for compiled code dropped the programs in between)
        assert now == compiled or now[2] != compiled[2], (compiled, now)


@given(surfel_sets(sizes=(257,)), view_sets(), st.sampled_from(["move", "rotate", "tau"]),
       st.booleans(), st.integers(0, 2**31 - 1))
def test_reference_update_follows_the_local_rules(surf, vw, motion, backfaces, seed):
    """The reference twin settles each previous item by the local rules: from its own cut or
    from a fast one it equals a fresh reference cut and the fast update, view by view, with as
    many tests as the fast path's first update (two per item, plus the expansions')."""
    rng = np.random.default_rng(seed)
    with jax.enable_x64(True):
        tree = lod.build_tree(*surf)
        pos, d = vw
        c = lod.cut(tree, lod.Views(pos, d, 32), 1.0, capacity=CAPACITY,
                    cull_backfaces=backfaces)
        r = ref.cut(tree, lod.Views(pos, d, 32), 1.0, cull_backfaces=backfaces)
        tau = 1.0
        if motion == "move":
            pos = pos + rng.normal(size=pos.shape) * 0.05
        elif motion == "rotate":
            d = _rotate(d, 0.2, rng)
        else:
            tau = float(rng.choice([0.5, 2.0, 3.0]))
        views = lod.Views(pos, d, 32)
        fresh = ref.cut(tree, views, tau, cull_backfaces=backfaces)
        from_ref = ref.update(tree, r, views, tau)
        from_fast = ref.update(tree, c, views, tau)
        fast = lod.update(tree, c, views, tau)
    assert_same_cut(from_ref, fresh, K, what="reference update vs reference cut")
    assert_same_cut(from_fast, fresh, K, what="reference update of a fast cut")
    assert_same_cut(fast, from_ref, K, what="fast vs reference update")
    assert not fast.stats["certified_update"]
    assert fast.stats["tests"] == int(from_ref.stats["tests"].sum())


def test_reference_update_of_a_subset_keeps_the_other_views(tree257):
    tree, _ = tree257
    rng = np.random.default_rng(8)
    with jax.enable_x64(True):
        pos, d = rng.uniform(-0.5, 1.5, (K, 3)), rng.normal(size=(K, 3))
        r = ref.cut(tree, lod.Views(pos, d, 32), 1.0)
        views = lod.Views(pos + 0.1, d, 32)
        got = ref.update(tree, r, views, views_subset=[1, 4])
        fresh = ref.cut(tree, views, 1.0)
    for k in range(K):
        want = fresh if k in (1, 4) else r
        for a_, b_ in ((got, want), (got.culled, want.culled)):
            assert np.array_equal(per_view(a_, k), per_view(b_, k)), k
    assert got.stats["tests"][0] == 0 and got.stats["tests"][1] > 0


def test_round_robin_covers_every_view():
    seen = np.concatenate([lod.round_robin(7, 3, f) for f in range(7)])
    assert np.array_equal(np.bincount(seen, minlength=7), np.full(7, 3))
    assert lod.round_robin(7, 3, 2).tolist() == [6, 0, 1]


def test_update_counts_its_work(tree257):
    """Small motion: few pairs expand or collapse; unchanged views cost two tests per item."""
    tree, _ = tree257
    rng = np.random.default_rng(4)
    with jax.enable_x64(True):
        pos, d = rng.uniform(-0.5, 1.5, (K, 3)), rng.normal(size=(K, 3))
        c = lod.cut(tree, lod.Views(pos, d, 32), 1.0, capacity=CAPACITY)
        same = lod.update(tree, c, lod.Views(pos, d, 32), 1.0)
    assert same.stats["expanded"] == 0 and same.stats["collapsed"] == 0
    assert same.stats["tests"] == 2 * (len(c) + len(c.culled))
    assert_same_cut(same, c, K)


@given(surfel_sets(sizes=(257,)), view_sets(), st.sampled_from([1e-4, 1e-3, 1e-2]),
       st.integers(0, 2**31 - 1))
def test_certified_update_equals_fresh(surf, vw, step, seed):
    """Frame after frame of small motion: from the second update on, items whose margin exceeds
    the views' motion are kept untested, and the cut still equals a fresh one."""
    rng = np.random.default_rng(seed)
    with jax.enable_x64(True):
        tree = lod.build_tree(*surf)
        pos, d = vw
        c = lod.cut(tree, lod.Views(pos, d, 32), 1.0, capacity=CAPACITY)
        kept = 0
        for frame in range(5):
            pos = pos + rng.normal(size=pos.shape) * step
            d = _rotate(d, step, rng)
            views = lod.Views(pos, d, 32)
            c = lod.update(tree, c, views, 1.0)
            assert c.stats["certified_update"] == (frame > 0)
            kept += c.stats["certified"]
            assert_same_cut(c, lod.cut(tree, views, 1.0, capacity=CAPACITY), K,
                            what=f"step {step} frame {frame}")
            check_partition(tree, c, K)
        if step <= 1e-3:
            assert kept > 0


def test_certificates_are_not_used_across_tau_or_refit(tree257):
    tree, (p, n, a) = tree257
    rng = np.random.default_rng(5)
    with jax.enable_x64(True):
        pos, d = rng.uniform(-0.5, 1.5, (K, 3)), rng.normal(size=(K, 3))
        views = lod.Views(pos, d, 32)
        c = lod.update(tree, lod.cut(tree, views, 1.0, capacity=CAPACITY), views, 1.0)
        c = lod.update(tree, c, views, 1.0)
        assert c.stats["certified_update"]
        c = lod.update(tree, c, views, 2.0)           # a new tau: margins computed afresh
        assert not c.stats["certified_update"]
        c = lod.update(tree, c, views, 2.0)
        assert c.stats["certified_update"]
        moved = lod.refit(tree, p + 0.01, n, a)       # the same topology, other node data
        u = lod.update(moved, c, views, 2.0)
        assert not u.stats["certified_update"]
        assert_same_cut(u, lod.cut(moved, views, 2.0, capacity=CAPACITY), K)


@pytest.mark.parametrize("suspects", ["fit", "overflow"])
def test_certified_update_with_too_many_expansions_falls_back(tree257, monkeypatch, suspects):
    """More items to expand than the frame loop's seed buffer holds: the update is redone in
    the wide program (certified where the suspects fit their buffer, else every item tested)
    and still equals a fresh cut; the loop recycles dropped results' buffers (the cut from two
    frames back) as outputs; the state remembers the wide program and, when the suspects
    overflowed, to skip the certificates: one run per frame after the first."""
    from jaxrtg.lod import resources, updates

    # (the frame loop's program with a one-row seed buffer: x_rows is static, its own program,
    # so the shared capacity's other programs are not touched)
    cap = CAPACITY
    monkeypatch.setattr(updates, "seed_rows", lambda cfg: 1)
    if suspects == "overflow":
        # a one-row suspects buffer (scratch of its own: a fresh arena, so no cached buffers)
        monkeypatch.setattr(updates, "suspect_capacity", lambda n: 1)
        monkeypatch.setattr(updates, "SCRATCH", resources.Arena())
    calls = []
    real = updates.update_jit

    def counted(*args, **kw):
        calls.append(args[9])  # (x_rows)
        return real(*args, **kw)

    monkeypatch.setattr(updates, "update_jit", counted)
    tree, _ = tree257
    rng = np.random.default_rng(7)
    with jax.enable_x64(True):
        pos, d = rng.uniform(-0.5, 1.5, (K, 3)), rng.normal(size=(K, 3))
        c = lod.update(tree, lod.cut(tree, lod.Views(pos, d, 32), 1.0, capacity=cap),
                       lod.Views(pos, d, 32), 1.0, capacity=cap)
        assert not bool(c.state.wide)
        for frame in range(3):
            pos = pos + rng.normal(size=pos.shape) * 0.2
            d = _rotate(d, 0.2, rng)
            views = lod.Views(pos, d, 32)
            del calls[:]
            c = lod.update(tree, c, views, 1.0, capacity=cap)
            assert c.stats["expanded"] > 1
            assert c.stats["certified_update"] == (suspects == "fit")
            # the state remembers that the wide program was needed (and that the suspects
            # did not fit): after the first frame's two runs (frame loop's program, overflow,
            # wide) each frame runs once, in the wide program
            assert bool(c.state.wide) and c.stats["appended"] > 1
            assert bool(c.state.skip_certificates) == (suspects == "overflow")
            assert len(calls) == (2 if frame == 0 else 1), (frame, calls)
            assert calls[-1] > 1
            assert_same_cut(c, lod.cut(tree, views, 1.0, capacity=CAPACITY), K,
                            what=f"frame {frame}")
            check_partition(tree, c, K)
