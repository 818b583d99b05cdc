"""classify: cluster invariants (hypothesis), JAX == NumPy reference, thresholds, bad input."""

from __future__ import annotations

import math
import types

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import jaxrtg
import reference.aa as ref
from jaxrtg.aa import classify
from jaxrtg.aa import cluster_passes as passes
from tests.strategies.gbuffer import SyntheticGBuffer, gbuffers, synthetic_gbuffer

PLAN_FIELDS = ("cluster", "rep", "count", "shade", "num_clusters")


def check_invariants(g, plan):
    tri = np.asarray(g.tri_id)
    cluster, rep, count = (np.asarray(getattr(plan, k)) for k in ("cluster", "rep", "count"))
    num = np.asarray(plan.num_clusters)
    h, w, s = tri.shape
    for y in range(h):
        for x in range(w):
            k = num[y, x]
            assert 1 <= k <= s
            # Each sample is in exactly one cluster: ids cover 0..K-1, counts add up to S.
            assert set(cluster[y, x]) == set(range(k))
            assert count[y, x, :k].sum() == s and np.all(count[y, x, k:] == 0)
            assert np.all(count[y, x, :k] <= s)
            for c in range(k):
                members = np.flatnonzero(cluster[y, x] == c)
                assert len(members) == count[y, x, c]
                assert len(set(tri[y, x, members])) == 1, "a cluster spans two primitive ids"
                assert rep[y, x, c] in members
            assert np.all(rep[y, x, k:] == -1)


@given(gbuffers())
def test_cluster_invariants(g):
    check_invariants(g, classify(g, normal_tol_deg=20.0, depth_tol=0.05))


@given(gbuffers())
def test_classify_matches_reference(g):
    table = {"diffuse": np.ones((2, 3)), "specular": np.array([[0.0] * 3, [0.5] * 3]),
             "shininess": np.array([1.0, 40.0]), "emission": np.zeros((2, 3)),
             "texture_id": np.array([-1, -1])}
    plan = classify(g, materials=table, normal_tol_deg=15.0, depth_tol=0.03, specular_tol=0.5)
    expected = ref.classify(g, materials=table, normal_tol_deg=15.0, depth_tol=0.03, specular_tol=0.5)
    for k in PLAN_FIELDS:
        np.testing.assert_array_equal(np.asarray(getattr(plan, k)), expected[k], err_msg=k)


def test_zero_thresholds_make_singletons():
    g = synthetic_gbuffer(np.random.default_rng(1), 3, 4, 16, normal_jitter=0.0, depth_jitter=0.0)
    plan = classify(g, depth_tol=0.0, normal_tol_deg=0.0, specular_tol=0.0, texture_tol=0.0)
    covered = np.asarray(g.tri_id) >= 0
    # Every covered sample leads its own cluster; background samples share one.
    expected = covered.sum(-1) + (~covered).any(-1)
    np.testing.assert_array_equal(np.asarray(plan.num_clusters), expected)


def test_infinite_thresholds_cluster_by_primitive():
    g = synthetic_gbuffer(np.random.default_rng(2), 3, 4, 16, normal_jitter=1.0, depth_jitter=0.5)
    plan = classify(g, depth_tol=math.inf, normal_tol_deg=math.inf, specular=False)
    tri = np.asarray(g.tri_id)
    distinct = np.array([[len(set(tri[y, x])) for x in range(4)] for y in range(3)])
    np.testing.assert_array_equal(np.asarray(plan.num_clusters), distinct)


def test_specular_term_splits_on_sharp_lobes():
    g = synthetic_gbuffer(np.random.default_rng(3), 3, 4, 16, num_tris=1, background=0.0,
                          normal_jitter=0.05, depth_jitter=0.0)
    g.material_id[:] = 1
    table = {"diffuse": np.ones((2, 3)), "specular": np.array([[0.0] * 3, [1.0] * 3]),
             "shininess": np.array([1.0, 500.0]), "emission": np.zeros((2, 3)), "texture_id": np.array([-1, -1])}
    dull = classify(g, materials=table, specular=False)
    sharp = classify(g, materials=table, specular=True)
    assert np.all(np.asarray(dull.num_clusters) == 1)
    assert np.all(np.asarray(sharp.num_clusters) > 1)


def test_histogram_counts_pixels():
    g = synthetic_gbuffer(np.random.default_rng(4), 3, 4, 4)
    plan = classify(g)
    hist = plan.histogram()
    assert hist.shape == (5,) and hist.sum() == 12
    assert np.array_equal(hist, np.bincount(np.asarray(plan.num_clusters).ravel(), minlength=5))


# ----------------------------------------------------------------------------- bad input

def _good():
    return synthetic_gbuffer(np.random.default_rng(0), 3, 4, 4)


def test_missing_field():
    g = _good()
    fields = {k: getattr(g, k) for k in ("tri_id", "material_id", "depth", "position", "uv", "duv_dx",
                                         "duv_dy", "sample_offsets", "pattern")}
    with pytest.raises(jaxrtg.InputError, match=r"lacks fields \['normal'\]"):
        classify(types.SimpleNamespace(**fields))


def test_mismatched_sample_counts():
    g = _good()
    g.normal = np.concatenate([g.normal, g.normal], axis=2)
    with pytest.raises(jaxrtg.InputError, match="mismatched sample counts: G-buffer normal has 8 samples"):
        classify(g)
    g = _good()
    g.sample_offsets = g.sample_offsets[:3]
    with pytest.raises(jaxrtg.InputError, match="mismatched sample counts: G-buffer sample_offsets"):
        classify(g)


def test_wrong_component_count():
    g = _good()
    g.uv = g.uv[..., :1]
    with pytest.raises(jaxrtg.InputError, match=r"G-buffer uv must have shape \(3, 4, 4, 2\)"):
        classify(g)


def test_nan_normals():
    g = _good()
    g.tri_id[1, 2, 3] = 0
    g.normal[1, 2, 3] = np.nan
    with pytest.raises(jaxrtg.InputError, match=r"normal is NaN, inf or zero at pixel \(y=1, x=2\) sample 3"):
        classify(g)


def test_nan_normal_on_background_is_fine():
    g = _good()
    g.tri_id[0, 0, 0] = -1
    g.normal[0, 0, 0] = np.nan
    classify(g)


def test_bad_thresholds():
    with pytest.raises(jaxrtg.InputError, match="threshold depth_tol must be >= 0"):
        classify(_good(), depth_tol=-1.0)
    with pytest.raises(jaxrtg.InputError, match="threshold normal_tol_deg must be >= 0, got nan"):
        classify(_good(), normal_tol_deg=float("nan"))


def test_synthetic_type_is_duck_typed():
    # The classifier needs only the fields, not the rasterizer's class.
    assert isinstance(_good(), SyntheticGBuffer)
    assert classify(_good()).cluster.shape == (3, 4, 4)


@given(st.integers(0, 1 << 22), st.sampled_from([1, 2, 4, 8]))
def test_row_buckets_bound_the_padding(n, steps):
    """A compacted pass gets at least its rows, at most 1/steps of them padding, and only
    ``steps`` sizes per octave (so frames with similar counts share a compiled program)."""
    rows = passes.bucket(n, steps)
    assert rows >= max(n, passes.MIN_ROWS)
    assert n <= passes.MIN_ROWS or rows - n < rows / steps
    assert passes.bucket(rows, steps) == rows and passes.bucket(n + 1, steps) >= rows
    octave = 1 << max(n - 1, passes.MIN_ROWS).bit_length()
    assert len({passes.bucket(m, steps) for m in range(octave // 2 + 1, octave + 1, max(1, octave // 64))}) == steps


def test_row_buckets_pinned():
    assert [passes.bucket(n) for n in (0, 64, 65, 129, 20640, 37439, 32768)] == [64, 64, 80, 160, 24576, 40960, 32768]
