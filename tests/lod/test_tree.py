"""Tree invariants against brute force: topology, sphere and cone containment, aggregates equal
to sums over leaves, refit, surfel sampling."""

from __future__ import annotations

import jax
import numpy as np
from hypothesis import given

import jaxrtg.lod as lod
from tests.helpers import assert_close
from tests.lod.conftest import surfels
from tests.strategies import surfel_sets


def check_topology(tree, m):
    par, lc, r = tree.parent, tree.left, tree.right
    inner = np.flatnonzero(lc >= 0)
    leaves = np.flatnonzero(lc < 0)
    assert tree.num_nodes == 2 * leaves.size - 1 and tree.root == 0 and par[0] == -1
    assert (r[inner] >= 0).all() and (r[leaves] < 0).all()
    assert (par[lc[inner]] == inner).all() and (par[r[inner]] == inner).all()
    # pre-order: left child is next, subtree = id range, children split the leaf range
    assert (lc[inner] == inner + 1).all() and (r[inner] == inner + 1 + tree.size[lc[inner]]).all()
    assert (tree.first[lc[inner]] == tree.first[inner]).all()
    assert (tree.first[r[inner]] == tree.first[inner] + tree.count[lc[inner]]).all()
    assert (tree.count[inner] == tree.count[lc[inner]] + tree.count[r[inner]]).all()
    assert (tree.count[leaves] <= tree.leaf_size).all() and tree.count[0] == m
    assert np.array_equal(np.sort(tree.order), np.arange(m))
    assert (tree.leaf_surfel[inner] == -1).all()
    assert np.array_equal(tree.leaf_surfel[leaves], tree.order[tree.first[leaves]])
    assert (tree.level[lc[inner]] == tree.level[inner] + 1).all()
    lv = tree.level[tree.level_nodes]
    assert (np.diff(lv) >= 0).all()
    assert np.array_equal(np.diff(tree.level_offsets), np.bincount(tree.level))
    # depth stays logarithmic: every split keeps at least a quarter of its range per side
    assert tree.depth <= np.ceil(np.log(max(m, 1)) / np.log(4 / 3)) + 2


def angle(u, v):
    """Angle between unit vectors, stable near 0 (arccos is not)."""
    return np.arctan2(np.linalg.norm(np.cross(u, v), axis=-1), np.sum(u * v, axis=-1))


def check_geometry(tree, p, n, a):
    c, rad = np.asarray(tree.center, np.float64), np.asarray(tree.radius, np.float64)
    ax, ang = np.asarray(tree.cone_axis, np.float64), np.asarray(tree.cone_angle, np.float64)
    tol = 1e-9 * (1 + np.abs(c).max())
    for i in range(tree.num_nodes):
        s = tree.order[tree.first[i]:tree.first[i] + tree.count[i]]
        # the sphere holds every surfel disc below, the cone every normal below
        assert (np.linalg.norm(p[s] - c[i], axis=1) + np.sqrt(a[s] / np.pi) <= rad[i] + tol).all()
        assert (angle(n[s], ax[i]) <= ang[i] + 1e-9).all()
        assert_close(np.asarray(tree.area)[i], a[s].sum(), rtol=1e-12, name="area")
        assert_close(np.asarray(tree.normal)[i], (a[s, None] * n[s]).sum(0) / a[s].sum(),
                     atol=1e-12, name="normal")
    inner = np.flatnonzero(tree.left >= 0)
    for ch in (tree.left[inner], tree.right[inner]):
        # parent sphere contains the child sphere, parent cone the child cone
        assert (np.linalg.norm(c[ch] - c[inner], axis=1) + rad[ch] <= rad[inner] + tol).all()
        # (a half-angle of pi is the whole sphere of directions: it contains any cone)
        assert ((angle(ax[ch], ax[inner]) + ang[ch] <= ang[inner] + 1e-9)
                | (ang[inner] >= np.pi)).all()


@given(surfel_sets(sizes=(1, 2, 64, 257)))
def test_tree_invariants(surf):
    p, n, a = surf
    with jax.enable_x64(True):
        tree = lod.build_tree(p, n, a)
    check_topology(tree, len(p))
    check_geometry(tree, p, n / np.linalg.norm(n, axis=1, keepdims=True), a)


def test_leaf_size_and_aggregates():
    p, n, a = surfels(300, seed=5)
    albedo = np.random.default_rng(1).random((300, 3))
    rad = np.random.default_rng(2).random(300)
    with jax.enable_x64(True):
        tree = lod.build_tree(p, n, a, albedo=albedo, radiosity=rad, leaf_size=4)
    check_topology(tree, 300)
    check_geometry(tree, p, n, a)
    assert (tree.count[tree.is_leaf] <= 4).all() and tree.count[tree.is_leaf].max() > 1
    for i in range(tree.num_nodes):
        s = tree.order[tree.first[i]:tree.first[i] + tree.count[i]]
        assert_close(np.asarray(tree.albedo)[i], (a[s, None] * albedo[s]).sum(0) / a[s].sum(),
                     atol=1e-12, name="albedo")
        assert_close(np.asarray(tree.radiosity)[i], (a[s] * rad[s]).sum() / a[s].sum(),
                     atol=1e-12, name="radiosity")


def test_refit_follows_moved_surfels_with_the_same_topology():
    p, n, a = surfels(257, seed=6)
    with jax.enable_x64(True):
        tree = lod.build_tree(p, n, a)
        same = lod.refit(tree, p, n, a)
        p2 = p + np.random.default_rng(0).normal(size=p.shape) * 0.1
        moved = lod.refit(tree, p2, n, a)
    for f in ("center", "radius", "cone_axis", "cone_angle", "area", "normal"):
        assert np.array_equal(np.asarray(getattr(same, f)), np.asarray(getattr(tree, f))), f
    assert np.array_equal(moved.parent, tree.parent) and np.array_equal(moved.order, tree.order)
    check_geometry(moved, p2, n, a)


def test_build_tree_in_float32_by_default():
    p, n, a = surfels(64)
    tree = lod.build_tree(p, n, a)
    assert np.asarray(tree.center).dtype == np.float32
    c, r = np.asarray(tree.center, np.float64), np.asarray(tree.radius, np.float64)
    inner = np.flatnonzero(tree.left >= 0)
    for ch in (tree.left[inner], tree.right[inner]):
        # containment holds in float32 too (parents are inflated by a few eps)
        assert (np.linalg.norm(c[ch] - c[inner], axis=1) + r[ch] <= r[inner] * (1 + 1e-6)).all()


def test_surfels_from_mesh_uniform_by_area():
    # two triangles, the second with 3x the area of the first
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [3, 0, 1], [6, 0, 1], [3, 1, 1]], float)
    f = np.array([[0, 1, 2], [3, 4, 5]])
    p, nrm, a, face = lod.surfels_from_mesh(v, f, 40000, seed=3)
    assert_close(a.sum(), 0.5 + 1.5, rtol=1e-12, name="total area")
    frac = np.mean(face == 1)
    assert abs(frac - 0.75) < 4 * np.sqrt(0.75 * 0.25 / 40000)
    assert np.allclose(nrm, [0, 0, 1])
    # points lie inside their triangles: barycentric coordinates in [0, 1]
    t0 = p[face == 0]
    assert (t0[:, 0] >= -1e-12).all() and (t0[:, 1] >= -1e-12).all()
    assert (t0[:, 0] + t0[:, 1] <= 1 + 1e-12).all() and np.allclose(t0[:, 2], 0)
    # uniform within a triangle: the mean is the centroid
    assert_close(t0.mean(0)[:2], [1 / 3, 1 / 3], atol=0.01, name="centroid")
    p2, *_ = lod.surfels_from_mesh(v, f, spacing=0.1, key=jax.random.key(0))
    assert len(p2) == 200


def test_tree_from_a_shared_scene(shared_data):
    import trimesh

    path = shared_data / "meshes" / "loop" / "bunny.off"
    mesh = trimesh.load(path, process=False)
    p, n, a, _ = lod.surfels_from_mesh(mesh.vertices, mesh.faces, 2000, seed=0)
    with jax.enable_x64(True):
        tree = lod.build_tree(p, n, a)
    check_topology(tree, 2000)
    assert_close(np.asarray(tree.area)[0], mesh.area, rtol=1e-9, name="mesh area")
