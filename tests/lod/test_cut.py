"""cut: validity on random trees and views, equality with the reference, tau monotonicity,
test counts, pinhole views, back-face culling, classify, multi-device sharding."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import jax
import numpy as np
from hypothesis import given, strategies as st

import jaxrtg.lod as lod
import reference.lod as ref
from tests.lod.checks import (CAPACITY, assert_same_cut, check_criterion, check_partition,
                              check_structure, per_view)
from tests.lod.conftest import random_views, surfels
from tests.strategies import NUM_VIEWS, resolutions, surfel_sets, taus, view_sets

K = NUM_VIEWS


@given(surfel_sets(), view_sets(), taus, resolutions, st.booleans())
def test_cut_is_valid_and_equals_reference(surf, vw, tau, res, backfaces):
    with jax.enable_x64(True):
        tree = lod.build_tree(*surf)
        views = lod.Views(*vw, res)
        c = lod.cut(tree, views, tau, capacity=CAPACITY, cull_backfaces=backfaces)
        assert not c.overflow
        check_structure(c, K)
        check_partition(tree, c, K)
        check_criterion(tree, views, tau, c, cull_backfaces=backfaces)
        r = ref.cut(tree, views, tau, cull_backfaces=backfaces)
        assert_same_cut(c, r, K, what="jaxrtg vs reference")
        # a breadth-first traversal of a binary tree tests 2 * (emitted + culled) - 1 per view
        ec = np.asarray(c.count) + np.asarray(c.culled.count)
        assert np.array_equal(r.stats["tests"], 2 * ec - 1)
        assert c.stats["tests"] == int(r.stats["tests"].sum())
        assert c.stats["tests"] <= 2 * (len(c) + len(c.culled)) + len(c.culled)


@given(surfel_sets(sizes=(257,)), view_sets())
def test_larger_tau_gives_a_coarser_cut(surf, vw):
    with jax.enable_x64(True):
        tree = lod.build_tree(*surf)
        views = lod.Views(*vw, 32)
        cuts = [lod.cut(tree, views, t, capacity=CAPACITY) for t in (0.5, 1.0, 2.0, 8.0)]
    first, count = np.asarray(tree.first), np.asarray(tree.count)
    for fine, coarse in zip(cuts, cuts[1:]):
        for k in range(K):
            nf = np.concatenate([per_view(fine, k), per_view(fine.culled, k)])
            nc = np.concatenate([per_view(coarse, k), per_view(coarse.culled, k)])
            assert nc.size <= nf.size
            # every node of the finer cut lies under (or is) a node of the coarser one
            lo, hi = first[nc], first[nc] + count[nc]
            inside = (first[nf][:, None] >= lo) & (first[nf][:, None] + count[nf][:, None] <= hi)
            assert inside.any(axis=1).all()


def test_pinhole_views_cull_outside_the_frustum(tree257):
    tree, _ = tree257
    with jax.enable_x64(True):
        views = random_views(K, seed=5, kind="pinhole")
        c = lod.cut(tree, views, 1.0, capacity=CAPACITY)
        r = ref.cut(tree, views, 1.0)
        assert_same_cut(c, r, K, what="pinhole")
        check_partition(tree, c, K)
        check_criterion(tree, views, 1.0, c)
        # a frustum sees less than the hemisphere of the same axis
        hemi = lod.cut(tree, lod.Views(views.positions, views.directions, 32), 1.0,
                       capacity=CAPACITY)
        assert len(c.culled) > 0 and len(c) < len(hemi)


def test_single_surfel_tree():
    with jax.enable_x64(True):
        tree = lod.build_tree(np.zeros((1, 3)), [[0, 0, 1.0]], [1e-3])
        views = lod.Views([[0, 0, 1.0], [0, 0, 1.0]], [[0, 0, -1.0], [0, 0, 1.0]], 16)
        c = lod.cut(tree, views, 1.0)
    assert np.asarray(c.node).tolist() == [0] and np.asarray(c.view).tolist() == [0]
    assert np.asarray(c.culled.view).tolist() == [1]


def test_classify_matches_reference_scalar_criterion(tree257):
    tree, _ = tree257
    with jax.enable_x64(True):
        views = random_views(K, seed=9)
        rng = np.random.default_rng(0)
        nodes = rng.integers(0, tree.num_nodes, 500)
        vids = rng.integers(0, K, 500)
        for bf in (False, True):
            got = np.asarray(lod.classify(tree, views, 1.5, nodes, vids, cull_backfaces=bf))
            tn = ref._tree_np(tree)
            pos, axis, _ = ref._view_arrays(views)
            s = np.sin(1.5 * views.pixel_angle / 2)
            want = [ref.classify_one(tn, pos[v], axis[v], None, s, n, bf)
                    for n, v in zip(nodes, vids)]
            assert got.tolist() == want


def test_criterion_by_hand():
    """One surfel disc at distance 10 with radius r = sqrt(a/pi): small exactly when
    r <= 10 sin(tau delta / 2); behind the view plane it is culled; inside it, never small."""
    r = 0.01
    with jax.enable_x64(True):
        tree = lod.build_tree(np.zeros((2, 3)) + [[0, 0, 0], [0, 0, 0]], [[0, 0, 1.0]] * 2,
                              [np.pi * r**2] * 2)
        R = 64
        s_needed = np.arcsin(tree.radius[0] / 10) * 2 / (2 / R)  # tau at which the root is small
        views = lod.Views([[0, 0, 10.0], [0, 0, 10.0], [0, 0, 0.0]],
                          [[0, 0, -1.0], [0, 0, 1.0], [0, 0, 1.0]], R)
        lo = np.asarray(lod.classify(tree, views, float(s_needed) * 0.999, [0, 0, 0], [0, 1, 2]))
        hi = np.asarray(lod.classify(tree, views, float(s_needed) * 1.001, [0, 0, 0], [0, 1, 2]))
    assert lo.tolist() == [lod.REFINE, lod.CULL, lod.REFINE]
    assert hi.tolist() == [lod.EMIT, lod.CULL, lod.REFINE]


def test_float32_cut_matches_float64_reference_on_a_clear_case():
    p, n, a = surfels(257, seed=1)
    tree = lod.build_tree(p, n, a)
    assert np.asarray(tree.center).dtype == np.float32
    views = random_views(K, seed=2)
    c = lod.cut(tree, views, 1.0, capacity=CAPACITY)
    check_partition(tree, c, K)
    r = ref.cut(tree, views, 1.0)
    mismatched = sum(not np.array_equal(per_view(c, k), per_view(r, k)) for k in range(K))
    assert mismatched == 0


SHARDED = textwrap.dedent("""
    import numpy as np, jax
    import jaxrtg.lod as lod
    assert len(jax.devices()) == 4, jax.devices()
    rng = np.random.default_rng(0)
    p = rng.random((257, 3)); n = rng.normal(size=(257, 3)); a = rng.uniform(1e-5, 2e-3, 257)
    tree = lod.build_tree(p, n, a)
    views = lod.Views(rng.uniform(-0.5, 1.5, (7, 3)), rng.normal(size=(7, 3)), 32)
    one = lod.cut(tree, views, 1.0, capacity=4096)
    four = lod.cut(tree, views, 1.0, capacity=4096, devices=jax.devices())
    for f in ("view", "node", "offsets", "count"):
        assert np.array_equal(np.asarray(getattr(one, f)), np.asarray(getattr(four, f))), f
        assert np.array_equal(np.asarray(getattr(one.culled, f)),
                              np.asarray(getattr(four.culled, f))), f
    assert four.stats["devices"] == 4 and one.stats["tests"] == four.stats["tests"]
    print("SHARDED-OK", len(one))
""")


def test_sharded_over_four_cpu_devices_equals_one_device():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4",
               JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", SHARDED], env=env, capture_output=True,
                         text=True, timeout=300, cwd=os.path.dirname(os.path.dirname(
                             os.path.dirname(os.path.abspath(__file__)))))
    assert out.returncode == 0, out.stderr[-3000:]
    assert "SHARDED-OK" in out.stdout
