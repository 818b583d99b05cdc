"""Per-sample interpolation, exact screen-space derivatives and the scene G-buffer."""

from __future__ import annotations

import jax
import numpy as np
import pytest

import jaxrtg
import reference.raster as ref
from jaxrtg.raster import SceneGBuffer, attribute_derivatives, gbuffer, interpolate, rasterize, sample_offsets
from jaxrtg.scene import Material, Scene, cornell_box
from tests.helpers import assert_close
from tests.raster.conftest import PAD, camera
from tests.raster.raycast import raycast, sample_grid


def plane_barycentrics(tri, cam, xy):
    """Barycentrics of the ray through pixel positions xy (N, 2) w.r.t. the planes of tri
    (N, 3, 3), not restricted to the inside (Möller–Trumbore without the inside test)."""
    with jax.enable_x64(True):
        o, d = cam.generate_rays(np.asarray(xy, np.float64))
    o, d = np.asarray(o), np.asarray(d)
    a, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    p = np.cross(d, e2)
    inv = 1.0 / np.einsum("nk,nk->n", p, e1)
    t = o - a
    u = np.einsum("nk,nk->n", t, p) * inv
    w = np.einsum("nk,nk->n", d, np.cross(t, e1)) * inv
    return np.stack([1 - u - w, u, w], axis=1)


@pytest.fixture(scope="module")
def torus_view():
    m = jaxrtg.mesh.torus(quads=False)
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    cam = camera([0.3, 2.0, 2.5])
    return v, f, cam


def test_interpolate_linear_attribute_is_exact(torus_view):
    v, f, cam = torus_view
    g = rasterize(v, f, cam, spp=4, pattern="rotated", **PAD)
    oracle = raycast(v, f, cam, sample_offsets(4, pattern="rotated"))
    hit = (np.asarray(g.tri_id) >= 0) & ~oracle.ambiguous
    # World positions interpolate to the ray hit point eye + depth * (view ray with d_z = 1).
    pos = np.asarray(interpolate(g, f, v))
    xy = sample_grid(cam, sample_offsets(4, pattern="rotated"))
    with jax.enable_x64(True):
        o, d = cam.generate_rays(xy.reshape(-1, 2))
    d = np.asarray(d).reshape(xy.shape[:-1] + (3,))
    fwd = np.asarray(cam.forward, np.float64)
    expected = np.asarray(cam.eye, np.float64) + d * (oracle.depth / (d @ fwd))[..., None]
    assert_close(pos[hit], expected[hit], atol=1e-4, rtol=0, name="interpolated position")
    # A linear function of position interpolates to the same function of the position.
    m = np.array([[0.3, -1.2], [2.0, 0.5], [-0.7, 0.1]])
    c = np.array([0.25, -3.0])
    lin = np.asarray(interpolate(g, f, v @ m + c))
    assert_close(lin[hit], pos[hit] @ m + c, atol=1e-5, rtol=1e-5, name="linear attribute")
    assert (lin[~(np.asarray(g.tri_id) >= 0)] == 0).all()
    # (V,) attributes come back as (..., 1).
    assert interpolate(g, f, v[:, 0]).shape == (24, 32, 4, 1)


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_derivatives_match_finite_differences(torus_view, precision):
    v, f, cam = torus_view
    uv = np.stack([np.arctan2(v[:, 1], v[:, 0]), v[:, 2] * 3.0 + v[:, 0] ** 2], axis=1)
    with jax.enable_x64(precision == "float64"):
        dtype = np.float64 if precision == "float64" else np.float32
        g = rasterize(v.astype(dtype), f, cam, spp=4, pattern="halton", **PAD)
        ddx, ddy = (np.asarray(a) for a in attribute_derivatives(g, v.astype(dtype), f, cam, uv.astype(dtype)))
        tri_id = np.asarray(g.tri_id)
    hit = tri_id >= 0
    xy = sample_grid(cam, sample_offsets(4, pattern="halton"))[hit]
    tri = v[f[tri_id[hit]]]
    vals = uv[f[tri_id[hit]]]  # (N, 3, 2)
    h = 1e-3
    fd = []
    for step in ([h, 0.0], [0.0, h]):
        plus = np.einsum("nk,nkc->nc", plane_barycentrics(tri, cam, xy + step), vals)
        minus = np.einsum("nk,nkc->nc", plane_barycentrics(tri, cam, xy - step), vals)
        fd.append((plus - minus) / (2 * h))
    scale = np.abs(np.concatenate(fd)).max()
    tol = 2e-5 if precision == "float64" else 2e-3  # central differences, h = 1e-3 px
    assert_close(ddx[hit], fd[0], atol=tol * scale, rtol=0, name="d/dx")
    assert_close(ddy[hit], fd[1], atol=tol * scale, rtol=0, name="d/dy")
    assert (ddx[~hit] == 0).all() and (ddy[~hit] == 0).all()


def test_cornell_box_gbuffer():
    scene = cornell_box(width=32, height=24, floor_texture="checker")
    g = gbuffer(scene, spp=4)
    assert isinstance(g, SceneGBuffer) and g.pattern == "rotated" and g.shape == (24, 32, 4)
    tri = np.asarray(g.tri_id)
    hit = tri >= 0
    assert hit.mean() > 0.6  # the box, with background left and right at 4:3
    np.testing.assert_array_equal(np.asarray(g.material_id), np.where(hit, scene.face_material[np.maximum(tri, 0)], -1))
    raster = rasterize(scene.vertices, scene.faces, scene.camera, spp=4, pattern="rotated")
    np.testing.assert_array_equal(tri, np.asarray(raster.tri_id))
    assert_close(np.asarray(g.position), np.asarray(interpolate(raster, scene.faces, scene.vertices)),
                 atol=1e-3, rtol=1e-6, name="position")
    assert_close(np.asarray(g.uv), np.asarray(interpolate(raster, scene.faces, scene.uv)), atol=1e-6, name="uv")
    ddx, ddy = attribute_derivatives(raster, scene.vertices, scene.faces, scene.camera, scene.uv)
    assert_close(np.asarray(g.duv_dx), np.asarray(ddx), atol=1e-7, name="duv_dx")
    assert_close(np.asarray(g.duv_dy), np.asarray(ddy), atol=1e-7, name="duv_dy")
    # No scene normals: the geometric face normal, which in the Cornell box faces into the room.
    t = scene.vertices[scene.faces]
    fn = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    fn /= np.linalg.norm(fn, axis=1, keepdims=True)
    assert_close(np.asarray(g.normal)[hit], fn[tri[hit]], atol=1e-6, name="face normal")
    eye = np.asarray(scene.camera.eye)
    facing = np.einsum("nk,nk->n", np.asarray(g.normal)[hit], eye - np.asarray(g.position)[hit])
    assert (facing > 0).all()
    for field in ("position", "normal", "uv", "duv_dx", "duv_dy"):
        assert (np.asarray(getattr(g, field))[~hit] == 0).all(), field
    assert np.isinf(np.asarray(g.depth)[~hit]).all()
    check_against_reference_twin(g, ref.gbuffer(scene, spp=4))
    # A pytree: passes through jit with its static pattern.
    g2 = jax.jit(lambda x: x)(g)
    assert g2.pattern == "rotated" and len(jax.tree.leaves(g)) == 9


def test_gbuffer_interpolates_scene_normals_and_has_no_uv(torus_view):
    v, f, cam = torus_view
    m = jaxrtg.mesh.torus(quads=False)
    # Analytic torus normals: from the tube centre circle to the vertex.
    ring = v.copy()
    ring[:, 2] = 0
    ring = ring / np.linalg.norm(ring, axis=1, keepdims=True) * 1.0
    normals = (v - ring) / np.linalg.norm(v - ring, axis=1, keepdims=True)
    scene = Scene(vertices=v, faces=f, face_material=np.zeros(len(f), np.int32), materials=(Material(),),
                  normals=normals, camera=cam, name=m.name)
    g = gbuffer(scene, spp=4, pattern="grid")
    hit = np.asarray(g.tri_id) >= 0
    n = np.asarray(g.normal)
    assert_close(np.linalg.norm(n[hit], axis=-1), np.ones(hit.sum()), atol=1e-5, name="|normal|")
    raster = rasterize(v, f, cam, spp=4, pattern="grid")
    expected = np.array(interpolate(raster, f, normals))
    expected /= np.maximum(np.linalg.norm(expected, axis=-1, keepdims=True), 1e-30)
    assert_close(n[hit], expected[hit], atol=1e-5, name="interpolated normal")
    assert (np.asarray(g.uv) == 0).all() and (np.asarray(g.duv_dx) == 0).all()
    assert (np.asarray(g.material_id)[hit] == 0).all()
    check_against_reference_twin(g, ref.gbuffer(scene, spp=4, pattern="grid"))


def check_against_reference_twin(g, r):
    """jaxrtg.raster.gbuffer (float32) == reference.raster.gbuffer (float64, same signature) on the
    samples where both hit the same triangle (the rest are float32/float64 depth ties)."""
    tri = np.asarray(g.tri_id)
    same = r.tri_id == tri
    assert same.mean() > 0.99, f"only {same.mean():.2%} of the sample ids agree with the reference"
    np.testing.assert_array_equal(np.asarray(g.material_id)[same], r.material_id[same])
    np.testing.assert_array_equal(np.isinf(np.asarray(g.depth)), np.isinf(r.depth))
    hit = same & (tri >= 0)
    scale = float(np.abs(r.position[hit]).max())
    for field, atol in (("depth", 1e-5 * scale), ("position", 1e-5 * scale), ("normal", 1e-5), ("uv", 1e-5),
                        ("duv_dx", 1e-6), ("duv_dy", 1e-6)):
        assert_close(np.asarray(getattr(g, field))[hit], getattr(r, field)[hit], atol=atol, rtol=1e-4,
                     name=f"{field} vs reference twin")
