"""Near/far clipping (triangles crossing the near plane are clipped, not dropped) and vmap."""

from __future__ import annotations

import jax
import numpy as np
import pytest

import jaxrtg
import reference.raster as ref
from jaxrtg.raster import rasterize, sample_offsets
from jaxrtg.scene import stack_cameras
from tests.helpers import assert_ulp_close
from tests.raster.conftest import PAD, camera
from tests.raster.raycast import raycast

#: Batched and single-camera rasterization are different XLA programs: they may contract
#: multiply-adds differently, so depths (|det| / sum E) agree to some ulp, not bit for bit.
#: The edge sums of a large (clipped) triangle cancel, which scales the difference up: on one
#: CPU 2397 of 3072 depths differed by one ulp, on another the off-axis Cornell camera's
#: differed by up to 29 ulp (3.5e-6 relative). 128 ulp is 1.5e-5 relative: far below any
#: depth-ordering effect at these scenes' depth gaps. Triangle ids are compared exactly.
DEPTH_ULP = 128


def check_clipped(v, f, cam, spp=4, pattern="rotated"):
    oracle = raycast(v, f, cam, sample_offsets(spp, pattern=pattern))
    ok = ~oracle.ambiguous
    g = rasterize(v, f, cam, spp=spp, pattern=pattern, **PAD)
    r = ref.rasterize(v, f, cam, spp=spp, pattern=pattern)
    for name, ids in (("jaxrtg", np.asarray(g.tri_id)), ("reference", r.tri_id)):
        bad = ok & (ids != oracle.tri_id)
        assert not bad.any(), f"{name}: {bad.sum()} samples differ from ray casting"
    near = float(cam.near)
    d = np.asarray(g.depth)
    assert np.all(d[np.asarray(g.tri_id) >= 0] >= near * (1 - 1e-6))
    return oracle, g


@pytest.mark.parametrize("behind", [1, 2])
def test_triangle_crossing_near_plane_keeps_its_visible_part(behind):
    """One or two vertices behind the near plane (even behind the eye): the part in front is drawn."""
    cam = camera([0.0, 0.0, 0.0], target=(0.0, 0.0, -1.0), near=0.5)
    front = [[-2.0, -1.5, -3.0], [2.5, -1.0, -3.5], [0.3, 2.0, -2.5]]
    v = np.array(front)
    v[:behind, 2] = [1.0, 0.2][:behind]  # z = +1 is behind the eye (forward is -z)
    oracle, g = check_clipped(v, np.array([[0, 1, 2]]), cam)
    covered = (np.asarray(g.tri_id) >= 0).mean()
    assert 0.05 < covered < 1.0, f"clipped triangle covers {covered:.1%} of the samples"


def test_floor_under_the_camera_is_cut_at_near():
    """A floor reaching under and behind the camera: samples whose hit is nearer than ``near``
    are empty (exact per-sample clipping), farther ones are drawn."""
    cam = camera([0.0, 1.0, 0.0], target=(0.0, 0.0, -3.0), near=1.5, fov=90.0)
    v = np.array([[-5.0, 0.0, 5.0], [5.0, 0.0, 5.0], [5.0, 0.0, -20.0], [-5.0, 0.0, -20.0]])
    f = np.array([[0, 1, 2], [0, 2, 3]])
    oracle, g = check_clipped(v, f, cam)
    ids = np.asarray(g.tri_id)
    rows = (ids >= 0).any(axis=(1, 2))
    assert rows.any() and not rows[-1], "the bottom rows (hits nearer than near) must be empty"


def test_far_plane_clips_too():
    cam = camera([0.0, 0.0, 4.0], far=4.2)
    mesh = jaxrtg.mesh.icosahedron()
    oracle, g = check_clipped(np.asarray(mesh.vertices), mesh.faces, cam)
    assert np.all(np.asarray(g.depth)[np.asarray(g.tri_id) >= 0] <= 4.2 * (1 + 1e-6))


def test_triangle_entirely_behind_is_empty():
    cam = camera([0.0, 0.0, 0.0], target=(0.0, 0.0, -1.0), near=0.1)
    v = np.array([[-1.0, -1, 2], [1, -1, 2], [0, 1, 2]])
    g = rasterize(v, [[0, 1, 2]], cam, **PAD)
    assert (np.asarray(g.tri_id) == -1).all()


def test_vmap_over_cameras_equals_a_loop(torus_tri):
    v, f = torus_tri
    cams = [camera(e, near=0.3) for e in ([0.3, 2.0, 2.5], [2.5, 0.4, 0.2], [0.0, 0.1, 1.0], [1.2, 0.1, 0.1])]
    batched = rasterize(v, f, stack_cameras(cams), spp=4, pattern="rotated", **PAD)
    assert batched.tri_id.shape == (4, 24, 32, 4) and batched.sample_offsets.shape == (4, 2)
    for k, cam in enumerate(cams):
        single = rasterize(v, f, cam, spp=4, pattern="rotated", **PAD)
        np.testing.assert_array_equal(np.asarray(batched.tri_id[k]), np.asarray(single.tri_id))
        assert_ulp_close(batched.depth[k], single.depth, max_ulp=DEPTH_ULP, name=f"depth, camera {k}")
        np.testing.assert_allclose(np.asarray(batched.bary[k]), np.asarray(single.bary), atol=1e-6)


def test_back_face_culling_matches_ray_casting(torus_tri):
    v, f = torus_tri
    cam = camera([0.4, 1.8, 1.5])
    oracle = raycast(v, f, cam, sample_offsets(4, pattern="grid"), cull_backfaces=True)
    g = rasterize(v, f, cam, spp=4, cull_backfaces=True, **PAD)
    ok = ~oracle.ambiguous
    assert not (ok & (np.asarray(g.tri_id) != oracle.tri_id)).any()
    # Seen from outside, the nearest surface of a closed mesh faces the camera: culling is invisible.
    full = rasterize(v, f, cam, spp=4, **PAD)
    np.testing.assert_array_equal(np.asarray(full.tri_id)[ok], np.asarray(g.tri_id)[ok])


def test_backfaces_seen_from_inside_are_culled(torus_tri):
    v, f = torus_tri
    cam = camera([1.0, 0.0, 0.05], target=(0.0, 1.0, 0.0), up=(0.0, 0.0, 1.0), near=0.01)  # inside the tube
    g = rasterize(v, f, cam, spp=1, cull_backfaces=True, **PAD)
    full = rasterize(v, f, cam, spp=1, **PAD)
    assert (np.asarray(full.tri_id) >= 0).all()  # inside a closed surface every ray hits it
    oracle = raycast(v, f, cam, sample_offsets(1, pattern="grid"), cull_backfaces=True)
    ok = ~oracle.ambiguous
    assert not (ok & (np.asarray(g.tri_id) != oracle.tri_id)).any()
    # The tube's inside is culled: rays escape it and see the torus' far side or nothing.
    assert (np.asarray(g.tri_id) != np.asarray(full.tri_id)).mean() > 0.9


def test_float64_kernel_under_x64(torus_tri, x64):
    v, f = torus_tri
    g = rasterize(np.asarray(v, np.float64), f, camera([0.3, 2.0, 2.5]), spp=1)
    assert g.depth.dtype == np.float64 and g.bary.dtype == np.float64
    assert jax.numpy.asarray(g.sample_offsets).dtype == np.float32


@pytest.mark.parametrize("size", [(5, 3), (37, 29), (8, 8)])
def test_image_sizes_smaller_than_or_not_multiple_of_a_block(size):
    """Large triangles are drawn in 8x8 blocks: blocks at the border and images smaller than a
    block must give the same ids as the reference and as ray casting."""
    scene = jaxrtg.scene.cornell_box(width=size[0], height=size[1])
    cam = scene.camera
    oracle = raycast(scene.vertices, scene.faces, cam, sample_offsets(4, pattern="rotated"))
    ok = ~oracle.ambiguous
    g = np.asarray(rasterize(scene.vertices, scene.faces, cam, spp=4, pattern="rotated").tri_id)
    r = ref.rasterize(scene.vertices, scene.faces, cam, spp=4, pattern="rotated").tri_id
    assert ok.mean() > 0.9 and (g >= 0).mean() > 0.5
    assert not (ok & (g != oracle.tri_id)).any()
    assert not (ok & (r != oracle.tri_id)).any()


def test_overflow_is_reported_and_a_grown_plan_recovers(torus_tri):
    """A plan sized for a far camera, used inside jit for a near one: overflow is flagged (never
    silently truncated) and growing the plan gives exactly rasterize()'s result."""
    import jax.numpy as jnp

    from jaxrtg.raster import pad_mesh, plan_raster, rasterize_planned

    v, f = torus_tri
    far, near = camera([0.0, 2.2, 2.2]), camera([0.0, 1.5, 1.5])
    plan = plan_raster(v, f, far, spp=4)
    vp, fp = pad_mesh(v, f, plan.num_vertices, plan.num_faces)
    args = (jnp.asarray(vp, jnp.float32), jnp.asarray(fp), near, jnp.asarray(sample_offsets(4, pattern="grid"), jnp.float32))
    run = jax.jit(rasterize_planned, static_argnums=0)
    g, overflow = run(plan, *args)
    assert bool(overflow)
    for _ in range(8):
        if not bool(overflow):
            break
        plan = plan.grown()
        g, overflow = run(plan, *args)
    assert not bool(overflow)
    want = rasterize(v, f, near, spp=4)
    np.testing.assert_array_equal(np.asarray(g.tri_id), np.asarray(want.tri_id))


def test_vmap_over_cameras_with_large_triangles():
    """Stacked cameras through the block path (the Cornell box's triangles cover many 8x8 blocks)."""
    scene = jaxrtg.scene.cornell_box(width=32, height=24)
    c0 = scene.camera
    c1 = camera([278.0, 273.0, -300.0], target=(250.0, 200.0, 300.0), near=1.0, far=5000.0)
    batched = rasterize(scene.vertices, scene.faces, stack_cameras([c0, c1]), spp=4, pattern="rotated")
    for k, cam in enumerate([c0, c1]):
        single = rasterize(scene.vertices, scene.faces, cam, spp=4, pattern="rotated")
        np.testing.assert_array_equal(np.asarray(batched.tri_id[k]), np.asarray(single.tri_id))
        assert_ulp_close(batched.depth[k], single.depth, max_ulp=DEPTH_ULP, name=f"depth, camera {k}")
