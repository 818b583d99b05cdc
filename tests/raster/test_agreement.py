"""jaxrtg.raster.rasterize vs reference.raster.rasterize vs brute-force ray casting.

Every sample that the oracle does not flag as ambiguous (within 1e-3 px of an edge line of a
triangle it lies in, or with two hits / a clip plane within a relative depth tolerance) must get
the nearest ray-cast triangle, its depth and its barycentrics, from both implementations.
"""

from __future__ import annotations

import jax
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import jaxrtg
import reference.raster as ref
from jaxrtg.raster import rasterize, sample_offsets
from tests.helpers import assert_close
from tests.raster.conftest import PAD, builtin_in_view, camera
from tests.raster.raycast import raycast
from tests.strategies import cameras_looking_at, closed_triangle_meshes

SPP_PATTERNS = [(4, "grid"), (4, "rotated"), (4, "halton")]


def check_against_oracle(vertices, faces, cam, spp, pattern, *, cull_backfaces=False, max_ambiguous=0.1,
                         drawn=False):
    """Assert jaxrtg (float32 and float64) and the reference agree with ray casting.

    More than ``max_ambiguous`` of the samples too near an edge or a depth tie for the oracle to
    decide makes a weak check: a fixed input then fails, a ``drawn`` (hypothesis) one is
    discarded (``assume``; hypothesis's health check fails if it has to discard too many)."""
    oracle = raycast(vertices, faces, cam, sample_offsets(spp, pattern=pattern), cull_backfaces=cull_backfaces,
                     depth_rtol=1e-4)
    ok = ~oracle.ambiguous
    if drawn:
        assume(ok.mean() >= 1 - max_ambiguous)
    assert ok.mean() >= 1 - max_ambiguous, f"too many ambiguous samples ({1 - ok.mean():.1%}): test is weak"
    g = rasterize(vertices, faces, cam, spp=spp, pattern=pattern, cull_backfaces=cull_backfaces, **PAD)
    r = ref.rasterize(vertices, faces, cam, spp=spp, pattern=pattern, cull_backfaces=cull_backfaces)
    with jax.enable_x64(True):
        g64 = rasterize(np.asarray(vertices, np.float64), faces, cam, spp=spp, pattern=pattern,
                        cull_backfaces=cull_backfaces, **PAD)
        g64 = jax.tree.map(np.asarray, g64)
    hit = ok & (oracle.tri_id >= 0)
    # The camera's float32 basis is orthonormal only to ~1e-7, so the oracle's world-space rays
    # (generate_rays) and the rasterizers' view space (to_view) differ at that level (1e-6),
    # and float32 depth = |det| / sum E keeps ~1e-4 (sum E cancels for small, distant triangles);
    # both errors grow as 1 / cos(incidence).
    grazing = 1.0 / np.maximum(oracle.cos[hit], 1e-2)
    for name, got, tol in (("jaxrtg f32", g, 1e-4), ("jaxrtg f64", g64, 1e-6), ("reference", r, 1e-6)):
        ids = np.asarray(got.tri_id)
        bad = ok & (ids != oracle.tri_id)
        assert not bad.any(), (f"{name}: {bad.sum()} unambiguous samples differ from ray casting, first at "
                               f"{tuple(np.argwhere(bad)[0])}: {ids[bad][0]} vs {oracle.tri_id[bad][0]}")
        depth_err = np.abs(np.asarray(got.depth)[hit] - oracle.depth[hit]) / oracle.depth[hit]
        assert_close(depth_err / grazing, np.zeros_like(depth_err), atol=tol, rtol=0, name=f"{name} depth")
        bary_err = np.abs(np.asarray(got.bary)[hit] - oracle.bary[hit]).max(axis=-1)
        assert_close(bary_err / grazing, np.zeros_like(bary_err), atol=10 * tol, rtol=0, name=f"{name} bary")
        assert np.all(np.isinf(np.asarray(got.depth)[ids < 0])), f"{name}: background depth must be +inf"
    # jaxrtg in float64 and the reference make the same decisions everywhere but at ties.
    same = np.asarray(g64.tri_id) == r.tri_id
    assert same[ok].all()
    both = ok & (r.tri_id >= 0)
    assert_close(np.asarray(g64.depth)[both], r.depth[both], rtol=1e-9, atol=0, name="f64 vs reference depth")
    assert_close(np.asarray(g64.bary)[both], r.bary[both], atol=1e-8, rtol=0, name="f64 vs reference bary")
    return oracle


@settings(max_examples=8)
@given(cameras_looking_at(closed_triangle_meshes()), st.sampled_from(SPP_PATTERNS), st.booleans())
def test_closed_meshes_agree_with_raycast(mesh_cam, spp_pattern, cull):
    mesh, cam = mesh_cam
    check_against_oracle(mesh.vertices, mesh.faces, cam, *spp_pattern, cull_backfaces=cull, drawn=True)


@st.composite
def triangle_soups(draw):
    """Random, interpenetrating triangles around the origin; the camera may sit among them, so
    that triangles cross the near plane or lie behind the eye."""
    seed = draw(st.integers(0, 2**31 - 1))
    n = draw(st.integers(1, 40))
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-1, 1, size=(n, 1, 3))
    v = (centres + rng.normal(scale=draw(st.sampled_from([0.1, 0.4, 1.0])), size=(n, 3, 3))).reshape(-1, 3)
    f = np.arange(3 * n).reshape(n, 3)
    dist = draw(st.sampled_from([0.5, 1.5, 3.0]))
    d = rng.normal(size=3)
    eye = d / np.linalg.norm(d) * dist
    near = draw(st.sampled_from([0.05, 0.3, 1.0]))
    cam = camera(eye, up=(0.0, 0.0, 1.0) if abs(eye[2]) < 0.9 * dist else (0.0, 1.0, 0.0),
                 fov=draw(st.floats(30.0, 100.0)), near=near, far=draw(st.sampled_from([1e6, 2.5])))
    return v, f, cam


@settings(max_examples=10)
@given(triangle_soups(), st.sampled_from(SPP_PATTERNS))
def test_triangle_soups_agree_with_raycast(soup, spp_pattern):
    v, f, cam = soup
    check_against_oracle(v, f, cam, *spp_pattern, drawn=True)


@pytest.mark.parametrize("name", ["icosahedron", "torus", "irregular", "cube"])
def test_builtin_meshes_agree_with_raycast(name):
    v, faces, cam = builtin_in_view(name, [1.3, 1.9, 1.1], fov=50.0)
    oracle = check_against_oracle(v, faces, cam, 4, "rotated")
    assert (oracle.tri_id >= 0).mean() > 0.1  # the mesh is in view


def test_single_sample_grid():
    mesh = jaxrtg.mesh.torus(quads=False)
    check_against_oracle(mesh.vertices, mesh.faces, camera([0.3, 2.0, 2.5], near=0.5), 1, "grid")


def test_sixteen_samples_rotated():
    mesh = jaxrtg.mesh.icosahedron()
    check_against_oracle(mesh.vertices, mesh.faces, camera([0.5, 1.0, 2.5]), 16, "rotated")


def test_pinned_hull4_grazing_depth():
    """Counterexample found by hypothesis (test_closed_meshes_agree_with_raycast): a thin
    tetrahedron seen at grazing incidence, where float64 depth first disagreed with the oracle
    because the x64 context did not reach the kernel's dtype choice."""
    v = np.array([[0.17804731, -0.18707448, 0.90690632], [0.09828085, -0.50186829, 0.33877817],
                  [0.66132045, 0.4803098, -0.35689761], [-0.60102568, -0.29603098, 0.01962822]])
    f = np.array([[3, 2, 1], [0, 2, 3], [3, 1, 0], [0, 1, 2]])
    eye = np.array([0.32677385, -0.32244498, 1.7859086])
    cam = camera(eye, target=eye + np.array([-0.18881711, 0.19839032, -0.9617637]), fov=20.0)
    for spp, pattern in SPP_PATTERNS:
        check_against_oracle(v, f, cam, spp, pattern)
        check_against_oracle(v, f, cam, spp, pattern, cull_backfaces=True)
