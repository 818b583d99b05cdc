"""Watertight top-left fill rule: no sample hit twice by neighbours sharing an edge, no gaps.

For a closed mesh seen from outside, every ray enters as often as it leaves, so at every sample
the number of front-facing triangles that cover it equals the number of back-facing ones; for a
convex mesh both are 0 or 1. Screen-covering tilings must cover every sample exactly once, also
when their edges and vertices pass exactly through sample positions.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings

import reference.raster as ref
from jaxrtg.raster import rasterize, sample_offsets
from tests.raster.conftest import PAD, builtin_in_view, camera
from tests.raster.coverage import jax_coverage, reference_coverage
from tests.strategies import cameras_looking_at, closed_triangle_meshes, convex_hulls

IMPLEMENTATIONS = {"jaxrtg": jax_coverage, "reference": reference_coverage}


def front_facing(vertices, faces, cam):
    """Host-side orientation: the triangle's normal points to the eye."""
    t = np.asarray(vertices, np.float64)[np.asarray(faces)]
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    return np.einsum("fk,fk->f", n, np.asarray(cam.eye, np.float64) - t[:, 0]) > 0


def check_closed(vertices, faces, cam, spp, pattern, impl, *, convex=False):
    cov = IMPLEMENTATIONS[impl](vertices, faces, cam, spp, pattern)
    front = front_facing(vertices, faces, cam)
    n_front = cov[front].sum(axis=0)
    n_back = cov[~front].sum(axis=0)
    bad = n_front != n_back
    assert not bad.any(), (f"{impl}: {bad.sum()} samples where front-facing coverage != back-facing "
                           f"coverage, first at {tuple(np.argwhere(bad)[0])}")
    if convex:
        assert n_front.max() <= 1, f"{impl}: a sample covered by {n_front.max()} front faces of a convex mesh"
    assert n_front.sum() > 0, "mesh not in view: the test would be vacuous"


@pytest.mark.parametrize("impl", IMPLEMENTATIONS)
@pytest.mark.parametrize("name", ["icosahedron", "torus", "irregular", "cube", "octahedron"])
def test_builtin_closed_meshes_are_watertight(name, impl):
    v, faces, cam = builtin_in_view(name, [1.1, 2.0, 0.9], fov=45.0)
    check_closed(v, faces, cam, 4, "rotated", impl, convex=name not in ("torus", "irregular"))


@settings(max_examples=6)
@given(cameras_looking_at(closed_triangle_meshes()))
def test_random_closed_meshes_are_watertight(mesh_cam):
    mesh, cam = mesh_cam
    check_closed(mesh.vertices, mesh.faces, cam, 4, "grid", "jaxrtg")


@settings(max_examples=4)
@given(cameras_looking_at(convex_hulls()))
def test_random_convex_hulls_reference_watertight(mesh_cam):
    mesh, cam = mesh_cam
    check_closed(mesh.vertices, mesh.faces, cam, 4, "halton", "reference", convex=True)


def screen_to_world(cam, xy, depth):
    """World points whose projection is the pixel position xy (N, 2) at view depth ``depth``."""
    xy = np.asarray(xy, np.float64)
    sy = float(cam.tan_half_fov)
    sx = sy * cam.width / cam.height
    x = (xy[:, 0] / cam.width * 2 - 1) * sx * depth
    y = (1 - xy[:, 1] / cam.height * 2) * sy * depth
    basis = np.stack([np.asarray(a, np.float64) for a in (cam.right, cam.up, cam.forward)])
    view = np.stack([x, y, np.full_like(x, depth)], axis=1)
    return np.asarray(cam.eye, np.float64) + view @ basis


def check_tiling(vertices, faces, cam, spp, pattern):
    for impl, cover in IMPLEMENTATIONS.items():
        count = cover(vertices, faces, cam, spp, pattern).sum(axis=0)
        assert count.min() == 1 and count.max() == 1, (
            f"{impl}: samples covered {count.min()}..{count.max()} times; holes at "
            f"{np.argwhere(count == 0)[:3].tolist()}, doubles at {np.argwhere(count > 1)[:3].tolist()}")
    # The full rasterizer sees one layer: every sample gets a triangle.
    g = rasterize(vertices, faces, cam, spp=spp, pattern=pattern, **PAD)
    assert (np.asarray(g.tri_id) >= 0).all()


@pytest.mark.parametrize("diagonal", ["main", "anti"])
@pytest.mark.parametrize("flip", [False, True])
def test_quad_split_along_diagonal_through_samples(diagonal, flip):
    """A screen-covering quad whose diagonal passes exactly through grid sample positions."""
    cam = camera([0.0, 0.0, 5.0])
    # grid spp=4 samples sit at (x + 1/4 or 3/4, y + 1/4 or 3/4): the lines px = py and
    # px + py = 24.5 run through (k + 1/4, k + 1/4) and (k + 1/4, 24.25 - k).
    if diagonal == "main":
        corners = [(-7.75, -7.75), (40.25, -7.75), (40.25, 40.25), (-7.75, 40.25)]
    else:  # corners 0 and 2 on px + py = 24.5
        corners = [(-15.75, 40.25), (-15.75, -15.75), (40.25, -15.75), (40.25, 40.25)]
    v = screen_to_world(cam, corners, 5.0)
    quad = [[0, 1, 2], [0, 2, 3]] if not flip else [[0, 2, 1], [0, 3, 2]]
    check_tiling(v, np.asarray(quad), cam, 4, "grid")


def test_fan_around_a_vertex_on_a_sample():
    """Twelve triangles meeting at a vertex placed exactly on a sample: it is covered once."""
    cam = camera([0.0, 0.0, 4.0])
    centre = (16.25, 12.25)
    ang = np.linspace(0, 2 * np.pi, 13)[:-1] + 0.1
    ring = np.stack([centre[0] + 60 * np.cos(ang), centre[1] + 60 * np.sin(ang)], axis=1)
    pts = np.concatenate([[centre], ring])
    v = screen_to_world(cam, pts, 4.0)
    faces = np.array([[0, 1 + i, 1 + (i + 1) % 12] for i in range(12)])
    check_tiling(v, faces, cam, 4, "grid")


def test_grid_mesh_with_vertices_on_samples():
    """A triangulated grid whose vertices all sit on sample positions (many exact edge hits)."""
    cam = camera([0.0, 0.0, 3.0])
    xs = np.concatenate([[-4.0], np.arange(0.25, 32, 2.5), [36.0]])
    ys = np.concatenate([[-4.0], np.arange(0.75, 24, 1.5), [28.0]])
    gx, gy = np.meshgrid(xs, ys)
    v = screen_to_world(cam, np.stack([gx.ravel(), gy.ravel()], 1), 3.0)
    nx = len(xs)
    faces = []
    for j in range(len(ys) - 1):
        for i in range(nx - 1):
            a, b, c, d = j * nx + i, j * nx + i + 1, (j + 1) * nx + i + 1, (j + 1) * nx + i
            faces += [[a, b, c], [a, c, d]] if (i + j) % 2 else [[a, b, d], [b, c, d]]
    check_tiling(v, np.asarray(faces), cam, 4, "grid")


def test_depth_ties_go_to_the_smaller_id():
    """Duplicated and coplanar triangles: the smaller triangle index wins every exact tie."""
    cam = camera([0.0, 0.0, 3.0])
    v = np.array([[-1.0, -1, 0], [1, -1, 0], [0, 1, 0]])
    faces = np.array([[0, 1, 2], [0, 1, 2], [1, 2, 0], [2, 0, 1]])  # same triangle, 4 ids
    for order in ([3, 1, 0, 2], [2, 3, 1, 0]):
        f = faces[order]
        g = np.asarray(rasterize(v, f, cam, spp=4, **PAD).tri_id)
        r = ref.rasterize(v, f, cam, spp=4).tri_id
        hit = g >= 0
        assert hit.sum() > 100
        # rotated vertex orders give the same plane, so depths tie exactly only up to rounding;
        # the exact duplicates (same vertex order) must resolve to the smaller index of the two.
        exact = [i for i in range(4) if order[i] in (0, 1)]
        assert not np.isin(g[hit], [max(exact)]).any(), "the larger id of an exact duplicate won a tie"
        assert not np.isin(r[r >= 0], [max(exact)]).any()


@pytest.mark.parametrize("spp", [1, 4])
def test_key_pass_equals_two_passes(torus_tri, spp):
    """The float32 kernel's one pass of 64-bit (depth, id) keys gives the z-buffer and ids of the
    two-pass form (depth scatter-min, then ids among the depth-equal fragments) bit for bit: on a
    torus (small triangles, the per-pixel list), two large overlapping triangles (the per-block
    list) and exact duplicates of both (every tie to the smaller id)."""
    import jax
    import jax.numpy as jnp

    from jaxrtg.raster import kernel as K
    from jaxrtg.raster.plan import classify, pad_mesh, plan_raster

    tv, tf = torus_tri
    big = np.array([[-3.0, -3, 0.2], [3, -3, 0.2], [0, 3, 0.2], [-3, 3, -0.1], [-3, -3, -0.1], [3, 0, -0.1]])
    v = np.concatenate([tv, big])
    n = len(tv)
    f = np.concatenate([tf, [[n, n + 1, n + 2], [n + 3, n + 4, n + 5], [n, n + 1, n + 2]], tf[:40]])
    cam = camera([0.3, -0.5, 4.0])
    plan = plan_raster(v, f, cam, spp=spp, pattern="grid", **PAD)
    assert plan.blocks > 0
    vp, fp = pad_mesh(v, f, plan.num_vertices, plan.num_faces)
    off = jnp.asarray(sample_offsets(spp, pattern="grid"), jnp.float32)

    @jax.jit
    def both(v, f, cam):
        cls = classify(v, f, cam, False)
        z1, i1, _ = K.key_pass(plan, cls, cam, off)
        z2, _ = K.depth_pass(plan, cls, cam, off)
        return z1, i1, z2, K.id_pass(plan, cls, cam, off, z2)

    z1, i1, z2, i2 = (np.asarray(a) for a in both(jnp.asarray(vp, jnp.float32), jnp.asarray(fp), cam))
    assert z1.dtype == np.float32 and i1.dtype == np.int32
    covered = i2 != K._NO_TRI
    assert covered.mean() > 0.3 and (i2[covered] >= len(tf)).any() and (i2[covered] < len(tf)).any()
    np.testing.assert_array_equal(i1, i2)
    np.testing.assert_array_equal(z1.view(np.int32), z2.view(np.int32))
    assert not np.isin(i1, np.arange(len(tf) + 2, len(f))).any(), "a duplicate (larger id) won an exact tie"
