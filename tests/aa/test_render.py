"""render: adaptive == SSAA with zero thresholds, plane test, resolve invariants, JAX == reference."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import jaxrtg
import reference.aa as ref
from jaxrtg.aa import classify, render, resolve, resolve_samples, schedule
from tests.helpers import assert_close, assert_ulp_close
from tests.strategies.gbuffer import gbuffers, synthetic_gbuffer

ZERO = dict(depth_tol=0.0, normal_tol_deg=0.0, specular_tol=0.0, texture_tol=0.0, light_tol=0.0)


@pytest.fixture(scope="module")
def tiny(cornell, tiny_camera, tiny_lights, tiny_gbuffers):
    """(scene, camera, lights, 16-spp G-buffer, 1-spp G-buffer) of the 12x9 Cornell view, 4 lights."""
    return cornell, tiny_camera, tiny_lights, tiny_gbuffers[16], tiny_gbuffers[1]


def test_zero_thresholds_equal_ssaa(tiny):
    """With every threshold at 0 each covered sample is its own cluster, shaded with its own
    footprint at its own position: adaptive is SSAA. The two go through different compiled
    programs (shade_list vs shade_every_sample), which may round differently in the last bit on
    another CPU; a pixel averages 16 samples, so one ulp of its brightest sample is at most 16 ulp
    of the pixel."""
    scene, cam, lights, g16, _ = tiny
    ssaa, s1 = render(scene, cam, lights, g=g16, method="ssaa")
    adaptive, s2 = render(scene, cam, lights, g=g16, method="adaptive", **ZERO)
    assert_ulp_close(adaptive, ssaa, max_ulp=16, name="adaptive (zero thresholds) vs ssaa")
    assert s2.shaded_samples == int((np.asarray(g16.tri_id) >= 0).sum())


def test_plane_shades_one_sample_per_pixel(plane_scene):
    img_ssaa, _ = render(plane_scene, spp=16, method="ssaa")
    img, stats = render(plane_scene, spp=16, method="adaptive")
    assert np.all(stats.shaded_per_pixel == 1)
    assert stats.shaded_samples == 16 * 12
    assert stats.cluster_histogram[1] == 16 * 12
    assert_close(img, img_ssaa, atol=1e-6, rtol=1e-5, name="plane adaptive vs ssaa")


def _check_constant_resolve(g, value):
    # The box filter sums the S samples in order: each of the S - 1 additions rounds, so the mean
    # of S equal values is that value to S * eps (relative).
    rtol = np.shape(g.tri_id)[-1] * float(np.finfo(np.float32).eps)
    plan = classify(g, normal_tol_deg=20.0)
    lst, _ = schedule(plan)
    colors = np.full((lst.capacity, 3), value, np.float32)
    # Background takes the same colour, so the whole image must be that colour.
    img = np.asarray(resolve(plan, lst, colors, background=np.full(3, value, np.float32)))
    np.testing.assert_allclose(img, value, rtol=rtol, atol=0)
    samples = np.full(np.shape(g.tri_id) + (3,), value, np.float32)
    img = np.asarray(resolve_samples(samples, np.asarray(g.tri_id), background=np.full(3, value, np.float32)))
    np.testing.assert_allclose(img, value, rtol=rtol, atol=0)


# Subnormal colours are out of scope: XLA:CPU flushes them to zero (a hypothesis counterexample,
# value 1.4e-45, came back as 0); the smallest normal float32 is pinned below, and 3.36067795753479,
# whose 16-sample mean rounds by 3 ulp (it failed a 2e-7 tolerance).
@given(gbuffers(spp=(16,)), st.floats(0.0, 10.0, width=32, allow_subnormal=False))
def test_resolve_of_constant_colour_is_that_colour(g, value):
    _check_constant_resolve(g, value)


@pytest.mark.parametrize("value", [float(np.finfo(np.float32).tiny), 0.0, 3.36067795753479, 10.0])
def test_resolve_of_constant_colour_at_the_range_ends(value):
    _check_constant_resolve(synthetic_gbuffer(np.random.default_rng(7), 3, 4, 16), value)


@pytest.mark.parametrize("method", ["ssaa", "adaptive", "msaa", "single", "fxaa"])
def test_matches_reference(tiny, method):
    """The same G-buffer through both twins: clustering and shading agree (float32 vs float64)."""
    scene, cam, lights, g16, g1 = tiny
    g = g1 if method in ("single", "fxaa") else g16
    img, stats = render(scene, cam, lights, g=g, method=method)
    expected, want = ref.render(scene, cam, lights, g=g, method=method)
    assert_close(img, expected, atol=2e-6, rtol=1e-4, name=f"{method} vs reference")
    assert stats.shaded_samples == want.shaded_samples and stats.total_samples == want.total_samples
    np.testing.assert_array_equal(stats.shaded_per_pixel, want.shaded_per_pixel)
    if method in ("adaptive", "msaa"):
        np.testing.assert_array_equal(stats.cluster_histogram, want.cluster_histogram)


def test_ggx_matches_reference(tiny):
    scene, cam, lights, g16, _ = tiny
    img, _ = render(scene, cam, lights, g=g16, method="adaptive", model="ggx")
    expected, _ = ref.render(scene, cam, lights, g=g16, method="adaptive", model="ggx")
    assert_close(img, expected, atol=2e-6, rtol=1e-4, name="ggx adaptive vs reference")


@pytest.mark.parametrize("method", ["adaptive", "single"])
def test_reference_twin_rasterizes_the_scene_itself(tiny, method):
    """``reference.aa.render(scene, camera, lights, ...)`` without a G-buffer (NumPy rasterizer and
    G-buffer in float64) == ``jaxrtg.aa.render`` with the same arguments, on every pixel whose
    samples hit the same triangles in both (the rest are float32/float64 depth ties)."""
    from reference.raster import gbuffer as ref_gbuffer

    scene, cam, lights, g16, g1 = tiny
    g = g1 if method == "single" else g16
    r = ref_gbuffer(scene, cam, spp=g.spp, pattern=g.pattern)
    same = np.all(r.tri_id == np.asarray(g.tri_id), axis=-1)
    assert same.mean() > 0.95, f"only {same.mean():.1%} of the pixels agree on their triangles"
    img, _ = render(scene, cam, lights, spp=16, method=method)
    expected, _ = ref.render(scene, cam, lights, spp=16, method=method)
    assert_close(img[same], expected[same], atol=1e-5, rtol=1e-3, name=f"{method}: twins from the scene")


def test_stats_are_consistent(tiny):
    scene, cam, lights, g16, _ = tiny
    img, stats = render(scene, cam, lights, g=g16, method="adaptive")
    h, w = img.shape[:2]
    assert stats.total_samples == h * w * 16
    assert stats.shaded_samples == int(stats.shaded_per_pixel.sum())
    assert stats.shaded_fraction == pytest.approx(stats.shaded_samples / stats.total_samples)
    assert stats.cluster_histogram.sum() == h * w and len(stats.cluster_histogram) == 17
    assert set(stats.timings) == {"classify", "schedule", "shade", "resolve"}
    _, ss = render(scene, cam, lights, g=g16, method="ssaa")
    assert ss.shaded_fraction == 1.0


def test_render_overflow_non_strict_is_flagged(tiny):
    scene, cam, lights, g16, _ = tiny
    _, stats = render(scene, cam, lights, g=g16, method="adaptive", capacity=1, strict=False, **ZERO)
    assert stats.overflow and stats.capacity == 12 * 9
    _, stats = render(scene, cam, lights, g=g16, method="adaptive", capacity=1, **ZERO)
    assert not stats.overflow and stats.compactions == 2
    with pytest.raises(jaxrtg.CapacityError, match="shade list overflowed"):
        render(scene, cam, lights, g=g16, method="adaptive", capacity=1, retry=False, **ZERO)


def test_bad_input(plane_scene):
    with pytest.raises(jaxrtg.InputError, match="perfect square"):
        render(plane_scene, spp=8, pattern="rotated")
    with pytest.raises(jaxrtg.InputError, match="unknown method 'taa'"):
        render(plane_scene, method="taa")
    with pytest.raises(jaxrtg.InputError, match="unknown shading model 'lambert'"):
        render(plane_scene, model="lambert")
    with pytest.raises(jaxrtg.InputError, match=r"unknown thresholds \['depth'\]"):
        render(plane_scene, depth=0.1)
    with pytest.raises(jaxrtg.InputError, match="has no camera"):
        render(plane_scene.replace(camera=None))


@pytest.fixture(scope="module")
def synthetic_scene():
    """Materials for synthetic G-buffers: textured diffuse, glossy, emissive; 3 lights."""
    from jaxrtg.scene import Material, PointLight, Scene, checker_texture

    mats = (Material(diffuse=(0.9, 0.8, 0.7), texture=checker_texture(32, 4)),
            Material(diffuse=(0.3, 0.5, 0.2), specular=(0.5, 0.5, 0.5), shininess=30.0),
            Material(diffuse=(0.2, 0.2, 0.2), emission=(0.5, 0.1, 0.0)))
    lights = (PointLight((0.0, 0.5, -1.0), intensity=20.0), PointLight((1.0, -0.5, 0.5), intensity=5.0),
              PointLight((-0.5, 0.0, 3.0), intensity=8.0))
    return Scene(vertices=np.eye(3), faces=np.array([[0, 1, 2]]), face_material=np.array([0]), materials=mats,
                 lights=lights, uv=np.zeros((3, 2)), camera=None, name="synthetic")


@given(gbuffers(spp=(16,)), st.sampled_from(["adaptive", "msaa", "ssaa"]))
def test_matches_reference_on_synthetic_gbuffers(synthetic_scene, g, method):
    from jaxrtg.scene import Camera

    g.material_id = np.where(g.tri_id >= 0, g.tri_id % 3, -1).astype(np.int32)
    cam = Camera.look_at([0.0, 0.0, -1.0], [0.0, 0.0, 0.0], [0.0, 1.0, 0.0], 40.0, 3, 3)
    img, _ = render(synthetic_scene, cam, g=g, method=method, normal_tol_deg=20.0)
    expected, _ = ref.render(synthetic_scene, cam, g=g, method=method, normal_tol_deg=20.0)
    assert_close(img, expected, atol=2e-6, rtol=1e-4, name=f"{method} vs reference")


def test_warns_on_unlit_scene(plane_scene):
    """aa.render calls scene.warn_if_unlit: no light and no emission -> UnlitSceneWarning naming the
    renderer and the scene, and a black image; a lit scene renders without the warning."""
    import warnings

    from jaxrtg.scene import UnlitSceneWarning

    dark = plane_scene.replace(lights=())
    with pytest.warns(UnlitSceneWarning, match=r"scene 'plane' .*aa\.render renders it black"):
        img, _ = render(dark, spp=1, method="single")
    assert not np.any(img), "an unlit, non-emissive scene must render black"
    with pytest.warns(UnlitSceneWarning, match=r"aa\.render"):
        render(plane_scene, lights=[], spp=1, method="single")  # lights given explicitly: none
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnlitSceneWarning)
        img, _ = render(plane_scene, spp=1, method="single")
    assert np.any(img > 0)


def test_progress_names_each_stage_as_it_starts(plane_scene):
    """render(progress=f) calls f with each stage's name before the stage runs, in pipeline order;
    so does reference.aa.render with its own stages."""
    seen = []
    _, stats = render(plane_scene, spp=16, method="adaptive", progress=seen.append)
    assert seen == ["raster", "classify", "schedule", "shade", "resolve"]
    assert list(stats.timings) == seen
    seen.clear()
    render(plane_scene, spp=16, method="fxaa", progress=seen.append)
    assert seen == ["raster", "shade", "resolve", "post"]
    # The NumPy twin reports its own stages (its per-pixel loop shades and box-filters at once).
    seen.clear()
    ref.render(plane_scene, spp=16, method="adaptive", progress=seen.append)
    assert seen == ["raster", "classify", "shade"]
    seen.clear()
    ref.render(plane_scene, spp=16, method="fxaa", progress=seen.append)
    assert seen == ["raster", "shade", "post"]


def test_shades_only_the_used_slots(tiny, monkeypatch):
    """A list far larger than its count (MSAA's list given a slot per sample) is shaded on its used slots only,
    rounded up to max(256, capacity / 8): the image equals the default list's to 4 ulp (other
    compiled shapes), with the same shaded count."""
    from jaxrtg.aa import methods

    scene, cam, lights, g16, _ = tiny
    widths = []
    real = methods.shade_list

    def spy(ga, plan, lst, *args, **kwargs):
        widths.append(lst.capacity)
        return real(ga, plan, lst, *args, **kwargs)

    monkeypatch.setattr(methods, "shade_list", spy)
    a, sa = render(scene, cam, lights, g=g16, method="msaa")  # about one cluster per pixel
    b, sb = render(scene, cam, lights, g=g16, method="msaa", capacity=12 * 9 * 16)
    assert sb.capacity == 12 * 9 * 16 and sb.shaded_samples == sa.shaded_samples <= 256
    assert widths == [sa.capacity, 256], widths
    assert_ulp_close(b, a, max_ulp=4, name="used-slot shading vs the default list")
