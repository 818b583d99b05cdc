"""Bad input raises jaxrtg.InputError eagerly, naming what is wrong."""

from __future__ import annotations

import jax
import numpy as np
import pytest

import jaxrtg
import jaxrtg.lod as lod
from tests.lod.conftest import random_views, surfels

P, N, A = surfels(8)


@pytest.fixture(scope="module")
def small():
    tree = lod.build_tree(P, N, A)
    return tree, random_views(3)


def test_nan_points():
    p = P.copy()
    p[5, 1] = np.nan
    with pytest.raises(jaxrtg.InputError, match="points has NaN or infinite values at surfel 5"):
        lod.build_tree(p, N, A)


@pytest.mark.parametrize("value", [0.0, -1e-3])
def test_non_positive_areas(value):
    a = A.copy()
    a[2] = value
    with pytest.raises(jaxrtg.InputError, match="areas must be positive: surfel 2"):
        lod.build_tree(P, N, a)


def test_empty_points():
    with pytest.raises(jaxrtg.InputError, match="points is empty"):
        lod.build_tree(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))


def test_bad_shapes_and_normals():
    with pytest.raises(jaxrtg.InputError, match=r"points must have shape \(M, 3\)"):
        lod.build_tree(P[:, :2], N, A)
    with pytest.raises(jaxrtg.InputError, match="normals must have shape"):
        lod.build_tree(P, N[:4], A)
    n = N.copy()
    n[3] = 0
    with pytest.raises(jaxrtg.InputError, match="surfel 3 has a zero normal"):
        lod.build_tree(P, n, A)
    with pytest.raises(jaxrtg.InputError, match="leaf_size must be >= 1"):
        lod.build_tree(P, N, A, leaf_size=0)
    with pytest.raises(jaxrtg.InputError, match="albedo has NaN"):
        lod.build_tree(P, N, A, albedo=np.full(8, np.nan))


def test_surfels_whose_node_data_would_overflow_are_refused():
    """Coordinates whose squared distances overflow float32 (1e19: the node data would be
    infinite), areas that round to zero, area-weighted sums past the range: refused, naming the
    first surfel at fault; in float64 the same points build a finite tree."""
    with pytest.raises(jaxrtg.InputError, match=r"points must lie within \+-2.3\de\+18 of the "
                                                r"origin in float32 .*: surfel 0 has a coordinate"):
        lod.build_tree(P * 1e19, N, A)
    a = A.copy()
    a[4] = 1e-40
    with pytest.raises(jaxrtg.InputError, match="areas must be at least .* surfel 4 has area"):
        lod.build_tree(P, N, a)
    a[4] = 1e38
    with pytest.raises(jaxrtg.InputError, match="area-weighted sums of points overflow float32"):
        lod.build_tree(P * 1e17, N, a)
    with pytest.raises(jaxrtg.InputError, match="area-weighted sums of albedo overflow"):
        lod.build_tree(P, N, np.ones(8), albedo=np.full(8, 1e38))  # (the root's sum: 8e38)
    with jax.enable_x64(True):
        tree = lod.build_tree(P * 1e19, N, A)
        assert np.isfinite(np.asarray(tree.center)).all()
        assert np.isfinite(tree.root_sphere).all()


def test_views_beyond_the_coordinate_limit(small):
    tree, views = small
    far = lod.Views(np.r_[views.positions[:2], [[0.0, -3e18, 0.0]]], views.directions, 8)
    for call in (lambda: lod.cut(tree, far, 1.0), lambda: lod.classify(tree, far, 1.0, [0], [0])):
        with pytest.raises(jaxrtg.InputError, match="view positions must lie within .*: view 2"):
            call()


def test_refit_needs_the_same_surfel_count(small):
    tree, _ = small
    with pytest.raises(jaxrtg.InputError, match="refit needs 8 surfels"):
        lod.refit(tree, P[:7], N[:7], A[:7])


def test_zero_view_direction():
    d = np.ones((3, 3))
    d[1] = 0
    with pytest.raises(jaxrtg.InputError, match="view direction 1 is zero"):
        lod.Views(np.zeros((3, 3)), d, 32)


@pytest.mark.parametrize("res", [0, -4, 2.5])
def test_resolution_below_one(res):
    with pytest.raises(jaxrtg.InputError, match="view resolution must be an integer >= 1"):
        lod.Views(np.zeros((1, 3)), np.ones((1, 3)), res)


def test_view_kind_fov_and_nan():
    with pytest.raises(jaxrtg.InputError, match="view kind must be one of"):
        lod.Views(np.zeros((1, 3)), np.ones((1, 3)), 8, kind="fisheye")
    with pytest.raises(jaxrtg.InputError, match=r"fov_y_deg must be in \(0, 180\)"):
        lod.Views(np.zeros((1, 3)), np.ones((1, 3)), 8, kind="pinhole", fov_y_deg=180)
    with pytest.raises(jaxrtg.InputError, match="view positions has NaN"):
        lod.Views(np.full((1, 3), np.nan), np.ones((1, 3)), 8)
    with pytest.raises(jaxrtg.InputError, match=r"view positions must have shape \(K, 3\)"):
        lod.Views(np.zeros((0, 3)), np.zeros((0, 3)), 8)


@pytest.mark.parametrize("tau", [0.0, -1.0, float("nan"), "big"])
def test_tau_must_be_positive(small, tau):
    tree, views = small
    with pytest.raises(jaxrtg.InputError, match="tau must be a positive"):
        lod.cut(tree, views, tau)
    with pytest.raises(jaxrtg.InputError, match="tau must be a positive"):
        lod.classify(tree, views, tau, [0], [0])


def test_cut_and_update_arguments(small):
    tree, views = small
    with pytest.raises(jaxrtg.InputError, match="views must be jaxrtg.lod.Views"):
        lod.cut(tree, np.zeros((3, 3)), 1.0)
    with pytest.raises(jaxrtg.InputError, match="capacity must be >= 1"):
        lod.cut(tree, views, 1.0, capacity=0)
    c = lod.cut(tree, views, 1.0, capacity=64)
    with pytest.raises(jaxrtg.InputError, match="previous cut has 3 views, views has 2"):
        lod.update(tree, c, random_views(2), 1.0)
    with pytest.raises(jaxrtg.InputError, match=r"views_subset indices must be in \[0, 3\)"):
        lod.update(tree, c, views, 1.0, views_subset=[5])
    for other in (lod.build_tree(*surfels(9)), lod.build_tree(*surfels(8, seed=5))):
        # another tree (of another size, or of as many nodes): refused
        with pytest.raises(jaxrtg.InputError, match="update needs the same topology"):
            lod.update(other, c, views, 1.0)
    with pytest.raises(jaxrtg.InputError, match="previous must be a jaxrtg.lod.Cut"):
        lod.update(tree, "cut", views, 1.0)
    with pytest.raises(jaxrtg.InputError, match=r"nodes must be in \[0, 15\): nodes\[1\] is 15"):
        lod.classify(tree, views, 1.0, [0, 15], [0, 0])
    with pytest.raises(jaxrtg.InputError, match="must have one shape"):
        lod.classify(tree, views, 1.0, [0, 1], [0])


def test_surfels_from_mesh_errors():
    v = np.eye(3)
    with pytest.raises(jaxrtg.InputError, match=r"faces must have shape \(F, 3\)"):
        lod.surfels_from_mesh(v, np.zeros((0, 3), int), 10)
    with pytest.raises(jaxrtg.InputError, match="faces index vertices out of range"):
        lod.surfels_from_mesh(v, [[0, 1, 3]], 10)
    with pytest.raises(jaxrtg.InputError, match="zero total area"):
        lod.surfels_from_mesh(v, [[0, 0, 1]], 10)
    with pytest.raises(jaxrtg.InputError, match="give count > 0 or spacing > 0"):
        lod.surfels_from_mesh(v, [[0, 1, 2]])
    with pytest.raises(jaxrtg.InputError, match="vertices has NaN"):
        lod.surfels_from_mesh(np.full((3, 3), np.nan), [[0, 1, 2]], 10)
