"""Point splatting vs brute force, sample patterns vs outside definitions, and every InputError."""

from __future__ import annotations

import jax
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import qmc

import reference.raster as ref
from jaxrtg import InputError
from jaxrtg.raster import (PATTERNS, attribute_derivatives, gbuffer, interpolate, plan_raster, rasterize,
                           sample_offsets, splat_points)
from jaxrtg.scene import cornell_box, stack_cameras
from tests.helpers import assert_close
from tests.raster.conftest import PAD, camera

# ---------------------------------------------------------------------------------------- splat


def brute_force_splat(points, depth, map_index, num_maps, r):
    """Every pixel: the minimum depth over the points in it (no scatter at all), and the
    smallest index reaching it."""
    out = np.full((num_maps, r, r), np.inf)
    ids = np.full((num_maps, r, r), -1)
    cell = np.floor(points).astype(int)
    for m in range(num_maps):
        for y in range(r):
            for x in range(r):
                sel = (map_index == m) & (cell[:, 0] == x) & (cell[:, 1] == y)
                if sel.any():
                    out[m, y, x] = depth[sel].min()
                    ids[m, y, x] = np.flatnonzero(sel & (depth == depth[sel].min()))[0]
    return out, ids


@settings(max_examples=10)
@given(st.integers(0, 2**31 - 1), st.integers(1, 300), st.integers(1, 5), st.sampled_from([1, 4, 8]))
def test_splat_matches_brute_force(seed, n, num_maps, r):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-0.5, r + 0.5, size=(n, 2)).astype(np.float32)  # some fall off the map
    depth = rng.choice(np.linspace(0.5, 3.0, 7), size=n).astype(np.float32)  # many exact ties
    maps = rng.integers(0, num_maps, size=n)
    got, ids = splat_points(pts, depth, maps, num_maps, r, return_ids=True)
    want, want_ids = brute_force_splat(pts, depth, maps, num_maps, r)
    np.testing.assert_array_equal(np.asarray(got), want.astype(np.float32))
    np.testing.assert_array_equal(np.asarray(ids), want_ids)
    rd, rids = ref.splat_points(pts, depth, maps, num_maps, r, return_ids=True)
    np.testing.assert_array_equal(rd, want)
    np.testing.assert_array_equal(rids, want_ids)
    assert np.asarray(splat_points(pts, depth, maps, num_maps, r)).dtype == np.float32


def test_splat_is_jittable_and_vmappable():
    pts = np.array([[0.5, 0.5], [1.5, 0.5], [1.2, 0.9]], np.float32)
    f = jax.jit(lambda p, d: splat_points(p, d, jax.numpy.zeros(3, jax.numpy.int32), 1, 2))
    out = np.asarray(f(pts, np.array([1.0, 2.0, 0.5], np.float32)))
    np.testing.assert_array_equal(out[0], [[1.0, 0.5], [np.inf, np.inf]])
    batched = jax.vmap(lambda d: splat_points(pts, d, np.zeros(3, np.int32), 1, 2))(np.ones((4, 3), np.float32))
    assert batched.shape == (4, 1, 2, 2)


# ------------------------------------------------------------------------------------- patterns


@pytest.mark.parametrize("pattern,spp", [("grid", 1), ("grid", 4), ("grid", 16), ("rotated", 4), ("rotated", 9),
                                         ("rotated", 16), ("halton", 1), ("halton", 5), ("halton", 16)])
def test_patterns_in_unit_square_and_match_reference(pattern, spp):
    off = sample_offsets(spp, pattern=pattern)
    assert off.shape == (spp, 2) and (off >= 0).all() and (off < 1).all()
    assert len(np.unique(off, axis=0)) == spp
    np.testing.assert_array_equal(off, ref.sample_offsets(spp, pattern=pattern))


def test_rotated_grid_is_rgss_and_n_rooks():
    np.testing.assert_array_equal(sample_offsets(4, pattern="rotated"),
                                  [[0.375, 0.125], [0.875, 0.375], [0.125, 0.625], [0.625, 0.875]])
    for spp in (4, 9, 16, 25):
        off = sample_offsets(spp, pattern="rotated")
        for axis in (0, 1):  # one sample in each of the spp rows and columns
            np.testing.assert_array_equal(np.sort(np.floor(off[:, axis] * spp)), np.arange(spp))
        # a rotated square lattice: all nearest-neighbour distances are equal
        d = np.linalg.norm(off[:, None] - off[None], axis=-1) + np.eye(spp) * 9
        assert np.allclose(d.min(axis=1), d.min())


def test_halton_matches_scipy():
    want = qmc.Halton(d=2, scramble=False).random(17)[1:]
    np.testing.assert_allclose(sample_offsets(16, pattern="halton"), want, atol=1e-15)


def test_grid_pattern_is_regular():
    np.testing.assert_array_equal(sample_offsets(4, pattern="grid"), [[0.25, 0.25], [0.75, 0.25], [0.25, 0.75], [0.75, 0.75]])


# --------------------------------------------------------------------------------------- errors

TRI = np.array([[-1.0, -1, 0], [1, -1, 0], [0, 1, 0]])
CAM = camera([0.0, 0.0, 3.0])


@pytest.mark.parametrize("kwargs,match", [
    (dict(spp=3, pattern="grid"), "perfect square"),
    (dict(spp=8, pattern="rotated"), "perfect square"),
    (dict(spp=0), r"spp must be in \[1, 256\]"),
    (dict(spp=1000, pattern="halton"), r"spp must be in \[1, 256\]"),
    (dict(spp=4.0), "spp must be an integer"),
    (dict(spp=True), "spp must be an integer"),
    (dict(pattern="poisson"), "unknown sample pattern 'poisson'"),
    (dict(cull_backfaces="yes"), "cull_backfaces must be a bool"),
    (dict(min_capacity=-1), "min_capacity must be a non-negative int"),
    (dict(min_faces=2.5), "min_faces must be a non-negative int"),
])
def test_rasterize_rejects_bad_options(kwargs, match):
    with pytest.raises(InputError, match=match):
        rasterize(TRI, [[0, 1, 2]], CAM, **kwargs)


@pytest.mark.parametrize("vertices,faces,match", [
    (TRI[:, :2], [[0, 1, 2]], r"vertices must be a \(V, 3\) real array"),
    (np.array([["a", "b", "c"]]), [[0, 0, 0]], r"vertices must be a \(V, 3\) real array"),
    (np.where(np.eye(3, dtype=bool), np.nan, TRI), [[0, 1, 2]], "vertex 0 has NaN or inf"),
    (np.array([[-1.0, -1, 0], [1, -1, 0], [0, np.inf, 0]]), [[0, 1, 2]], "vertex 2 has NaN or inf"),
    (TRI, [[0, 1, 2, 0]], r"faces must be \(F, 3\) triangles"),
    (TRI, [0, 1, 2], r"faces must be \(F, 3\) triangles"),
    (TRI, [[0.0, 1.0, 2.0]], "faces must be an integer array"),
    (TRI, [[0, 1, 3]], r"face 0 \[0, 1, 3\] indexes a vertex outside \[0, 3\)"),
    (TRI, [[0, 1, 2], [0, -1, 2]], r"face 1 \[0, -1, 2\] indexes a vertex outside"),
])
def test_rasterize_rejects_bad_meshes(vertices, faces, match):
    with pytest.raises(InputError, match=match):
        rasterize(vertices, faces, CAM)
    with pytest.raises(InputError, match=match):
        plan_raster(vertices, faces, CAM)


def test_rasterize_rejects_bad_camera_and_tracing():
    with pytest.raises(InputError, match="camera must be a jaxrtg.scene.Camera"):
        rasterize(TRI, [[0, 1, 2]], "camera")
    with pytest.raises(InputError, match="cannot be traced"):
        jax.jit(lambda v: rasterize(v, [[0, 1, 2]], CAM).depth)(TRI)
    with pytest.raises(InputError, match="cannot take a traced camera"):
        jax.vmap(lambda c: rasterize(TRI, [[0, 1, 2]], c).depth)(stack_cameras([CAM, CAM]))
    big = camera([0.0, 0.0, 3.0], width=4096, height=4096)
    with pytest.raises(InputError, match="overflow int32 sample indices"):
        rasterize(TRI, [[0, 1, 2]], big, spp=256, pattern="halton")


def test_empty_mesh_is_all_background():
    g = rasterize(np.zeros((0, 3)), np.zeros((0, 3), np.int32), CAM, spp=4, **PAD)
    assert (np.asarray(g.tri_id) == -1).all() and np.isinf(np.asarray(g.depth)).all()


def test_attribute_helpers_reject_bad_input():
    g = rasterize(TRI, [[0, 1, 2]], CAM, **PAD)
    with pytest.raises(InputError, match=r"attribute must be per-vertex \(3, C\)"):
        attribute_derivatives(g, TRI, [[0, 1, 2]], CAM, np.zeros((4, 2)))
    with pytest.raises(InputError, match=r"attribute must be per-vertex \(V, C\)"):
        interpolate(g, [[0, 1, 2]], np.zeros((3, 2, 2)))
    with pytest.raises(InputError, match=r"faces must be \(F, 3\)"):
        interpolate(g, [0, 1, 2], TRI)
    with pytest.raises(InputError, match=r"faces must be \(F, 3\)"):
        attribute_derivatives(g, TRI, [[0, 1]], CAM, TRI)
    with pytest.raises(InputError, match=r"vertices must be \(V, 3\)"):
        attribute_derivatives(g, TRI[:, :2], [[0, 1, 2]], CAM, TRI)
    stacked = rasterize(TRI, [[0, 1, 2]], stack_cameras([CAM, CAM]))
    with pytest.raises(InputError, match="single-camera GBuffer"):
        attribute_derivatives(stacked, TRI, [[0, 1, 2]], CAM, TRI)


def test_gbuffer_rejects_bad_input():
    scene = cornell_box(width=8, height=8)
    with pytest.raises(InputError, match="needs a jaxrtg.scene.Scene"):
        gbuffer("scene", CAM)
    with pytest.raises(InputError, match="has no default camera"):
        gbuffer(scene.replace(camera=None))
    with pytest.raises(InputError, match="single jaxrtg.scene.Camera"):
        gbuffer(scene, stack_cameras([scene.camera, scene.camera]))
    with pytest.raises(InputError, match="perfect square"):
        gbuffer(scene, spp=5, pattern="rotated")


@pytest.mark.parametrize("args,kwargs,match", [
    ((np.zeros((3, 3)), np.zeros(3), np.zeros(3, int), 1, 4), {}, r"points must be \(N, 2\)"),
    ((np.zeros((3, 2)), np.zeros(2), np.zeros(3, int), 1, 4), {}, r"depth must be \(3,\)"),
    ((np.zeros((3, 2)), np.zeros(3), np.zeros(3), 1, 4), {}, r"map_index must be \(3,\) integers"),
    ((np.zeros((3, 2)), np.zeros(3), np.zeros(3, int), 0, 4), {}, "num_maps must be a positive int"),
    ((np.zeros((3, 2)), np.zeros(3), np.zeros(3, int), 1, 0), {}, "resolution must be a positive int"),
    ((np.zeros((3, 2)), np.zeros(3), np.zeros(3, int), 1, 2.0), {}, "resolution must be a positive int"),
    ((np.array([[0, 0], [np.nan, 0], [0, 0]]), np.zeros(3), np.zeros(3, int), 1, 4), {}, "point 1 has non-finite coordinates"),
    ((np.zeros((3, 2)), np.array([0, 0, np.inf]), np.zeros(3, int), 1, 4), {}, "point 2 has a non-finite depth"),
    ((np.zeros((3, 2)), np.zeros(3), np.array([0, 2, 0]), 2, 4), {}, r"point 1 has map_index 2 outside \[0, 2\)"),
])
def test_splat_rejects_bad_input(args, kwargs, match):
    with pytest.raises(InputError, match=match):
        splat_points(*args, **kwargs)


def test_sample_offsets_reject_bad_input():
    assert PATTERNS == ("grid", "rotated", "halton")
    with pytest.raises(InputError, match="unknown sample pattern 'stratified'"):
        sample_offsets(4, pattern="stratified")
    with pytest.raises(InputError, match="perfect square"):
        sample_offsets(2, pattern="grid")


def test_huge_triangle_near_the_eye_is_drawn_or_refused_never_dropped():
    """A screen-filling triangle 3 units in front of the eye, scaled up (far scaled too): inside
    the float32 valid range it covers every sample at depth 3; beyond it rasterize refuses it,
    naming the face; no scale silently drops it (it vanished from 3e5 on before)."""
    drawn, refused = [], []
    for scale in (1e3, 1e5, 3e5, 1e6, 3e6, 1e7, 1e9):
        v = np.array([[-1.0, -1, 0], [1, -1, 0], [0, 1, 0]]) * scale
        cam = camera([0.0, 0.0, 3.0], near=0.1, far=10 * scale)
        try:
            g = rasterize(v, [[0, 1, 2]], cam, **PAD)
        except InputError as e:
            assert "face 0 [0, 1, 2]: its plane passes 3 from the eye" in str(e)
            refused.append(scale)
            continue
        assert (np.asarray(g.tri_id) == 0).all(), f"scale {scale:g}: visible triangle dropped"
        assert_close(np.asarray(g.depth), np.full(g.depth.shape, 3.0), rtol=1e-5, atol=0, name=f"depth at {scale:g}")
        drawn.append(scale)
    assert drawn == [1e3, 1e5, 3e5, 1e6] and refused == [3e6, 1e7, 1e9], (drawn, refused)


def test_edge_on_triangle_covers_nothing_without_error():
    """The eye exactly in the triangle's plane: a line on screen, no samples (as in exact arithmetic)."""
    v = np.array([[0.0, -1, -1], [0, 1, -1], [0, 0, 1]])
    g = rasterize(v, [[0, 1, 2]], camera([0.0, 0.0, 3.0]), **PAD)
    assert (np.asarray(g.tri_id) == -1).all()
