"""Deferred shader and material lookup: JAX vs NumPy reference, radiometric invariants, bad input."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import reference.aa_shade as ref
from jaxrtg import InputError
from jaxrtg.aa import build_mipmap, material_lookup, shade
from jaxrtg.scene import DirectionalLight, PointLight, cornell_box, pack_lights
from jaxrtg.scene.lights import LightArrays
from tests.helpers import assert_close

MODELS = ["blinn_phong", "ggx"]


def unit(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def random_scene(seed, n=64, n_lights=13):
    """Samples on random surfaces facing the eye, mixed point and directional lights."""
    rng = np.random.default_rng(seed)
    eye = np.array([0.3, -0.2, 4.0])
    pos = rng.uniform(-1, 1, (n, 3))
    normal = unit(rng.normal(size=(n, 3)))
    normal = np.where(np.sum(normal * (eye - pos), -1, keepdims=True) < 0, -normal, normal)
    albedo = rng.uniform(0, 1, (n, 3))
    specular = rng.uniform(0, 1, (n, 3)) * (rng.random((n, 1)) < 0.8)  # some with no lobe
    shininess = 10 ** rng.uniform(0, 3, n)
    lights = pack_lights(
        [PointLight(rng.uniform(-3, 3, 3), color=rng.uniform(0, 1, 3), intensity=rng.uniform(1, 20))
         for _ in range(n_lights - 3)]
        + [DirectionalLight(rng.normal(size=3), color=rng.uniform(0, 1, 3), intensity=2.0) for _ in range(3)])
    return dict(position=pos, normal=normal, eye=eye, albedo=albedo, specular=specular, shininess=shininess), lights


def args_of(s, dtype=None):
    return [jnp.asarray(s[k], dtype) for k in ("position", "normal", "eye", "albedo", "specular", "shininess")]


@pytest.mark.parametrize("model", MODELS)
def test_matches_reference(model, x64):
    s, lights = random_scene(0)
    kw = dict(model=model, ambient=np.array([0.01, 0.02, 0.03]), emission=np.full((64, 3), 0.1))
    got = shade(*args_of(s), lights, light_block=4, **kw)  # 13 lights: padded last block
    want = ref.shade(*(s[k] for k in ("position", "normal", "eye", "albedo", "specular", "shininess")), lights, **kw)
    assert got.dtype == jnp.float64
    assert_close(got, want, atol=1e-12, rtol=1e-10, name=model)


def test_float32_by_default_and_any_leading_shape():
    s, lights = random_scene(1, n=10)
    args = [a.reshape(2, 5, *a.shape[1:]) if a.ndim and a.shape[0] == 10 else a for a in args_of(s, jnp.float32)]
    out = shade(*args, lights)
    assert out.shape == (2, 5, 3) and out.dtype == jnp.float32
    assert_close(out.reshape(10, 3), shade(*args_of(s, jnp.float32), lights), atol=1e-6, rtol=1e-6, name="reshape")


@pytest.mark.parametrize("block,samples", [(1, 64), (3, 24), (16, 7)])
def test_blocking_does_not_change_result(block, samples):
    """Light blocks and sample chunks (with padding when they do not divide) only reorder sums."""
    s, lights = random_scene(2)
    base = shade(*args_of(s, jnp.float32), lights, light_block=8)
    got = shade(*args_of(s, jnp.float32), lights, light_block=block, sample_block=samples)
    assert_close(got, base, atol=1e-5, rtol=2e-4, name=f"light_block {block}, sample_block {samples}")


def test_empty_batch():
    _, lights = random_scene(2)
    out = shade(jnp.zeros((0, 3)), jnp.zeros((0, 3)), jnp.zeros(3), jnp.zeros((0, 3)), jnp.zeros((0, 3)),
                jnp.zeros(0), lights)
    assert out.shape == (0, 3)


@pytest.mark.parametrize("model", MODELS)
def test_lambert_head_on_point_and_directional(model, x64):
    """Normalization: a Lambert surface facing a light at distance d returns albedo * I / (π d²);
    a directional light of irradiance I gives albedo * I / π."""
    albedo, intensity, d = np.array([0.2, 0.5, 0.8]), 7.0, 2.5
    n = jnp.array([[0.0, 0.0, 1.0]])
    common = dict(normal=n, eye=jnp.array([0.3, 0.0, 5.0]), albedo=jnp.asarray([albedo]), specular=jnp.zeros((1, 3)),
                  shininess=jnp.ones(1))
    point = pack_lights([PointLight([0.0, 0.0, d], intensity=intensity)])
    out = shade(jnp.zeros((1, 3)), lights=point, model=model, **common)
    assert_close(out[0], albedo * intensity / (np.pi * d * d), atol=1e-14, rtol=1e-12, name="point")
    sun = pack_lights([DirectionalLight([0.0, 0.0, -1.0], intensity=intensity)])
    out = shade(jnp.zeros((1, 3)), lights=sun, model=model, **common)
    assert_close(out[0], albedo * intensity / np.pi, atol=1e-14, rtol=1e-12, name="directional")


@pytest.mark.parametrize("model", MODELS)
def test_light_behind_surface_contributes_nothing(model):
    s, _ = random_scene(3, n=32)
    n = jnp.asarray(s["normal"], jnp.float32)
    p = jnp.asarray(s["position"], jnp.float32)
    # One point light below each sample's tangent plane and one directional light from below.
    below = p - 0.5 * n
    for i in range(4):
        lights = LightArrays(np.asarray(below)[i:i + 1], np.ones((1, 3)), np.zeros(1, bool))
        out = shade(p[i:i + 1], n[i:i + 1], s["eye"], s["albedo"][i:i + 1], np.ones((1, 3)), s["shininess"][i:i + 1],
                    lights, model=model)
        assert np.all(np.asarray(out) == 0.0), out
    lights = pack_lights([DirectionalLight([0.0, 0.0, 1.0])])  # travelling up: lights z < 0 faces
    up = jnp.array([[0.0, 0.0, 1.0]])
    out = shade(jnp.zeros((1, 3)), up, jnp.array([0.0, 1.0, 3.0]), jnp.ones((1, 3)), jnp.ones((1, 3)), jnp.ones(1),
                lights, model=model)
    assert np.all(np.asarray(out) == 0.0)


@pytest.mark.parametrize("model", MODELS)
def test_linear_in_light_colour(model):
    s, lights = random_scene(4)
    rng = np.random.default_rng(5)
    c1, c2 = rng.uniform(0, 5, lights.colors.shape), rng.uniform(0, 5, lights.colors.shape)

    def with_colors(c):
        return shade(*args_of(s, jnp.float32), LightArrays(lights.positions, c, lights.directional), model=model)

    sum_ = np.asarray(with_colors(c1)) + np.asarray(with_colors(c2))
    assert_close(with_colors(c1 + c2), sum_, atol=1e-5, rtol=1e-5, name="additivity")
    assert_close(with_colors(2.5 * c1), 2.5 * np.asarray(with_colors(c1)), atol=1e-5, rtol=1e-5, name="scaling")


@pytest.mark.parametrize("model", MODELS)
def test_reciprocity(model, x64):
    """Helmholtz reciprocity: swapping the light and view directions leaves the BRDF unchanged,
    so radiance / (n·l) under a unit directional light is symmetric in (l, v)."""
    rng = np.random.default_rng(15)
    n = 32
    a = unit(rng.normal(size=(n, 3)) * [1, 1, 0.3] + [0, 0, 1.0])
    b = unit(rng.normal(size=(n, 3)) * [1, 1, 0.3] + [0, 0, 1.0])
    a, b = a * np.sign(a[:, 2:]), b * np.sign(b[:, 2:])  # both above the surface
    up = np.tile([0.0, 0.0, 1.0], (n, 1))
    alb, spec, shin = rng.uniform(0, 1, (n, 3)), rng.uniform(0.01, 1, (n, 3)), 10 ** rng.uniform(0, 3, n)

    def one(nrm, view, al, sp, sh, light):  # one point under its own unit directional light
        return shade(jnp.zeros((1, 3)), nrm[None], 1e3 * view, al[None], sp[None], sh[None],
                     LightArrays(light[None], jnp.ones((1, 3)), jnp.ones(1, bool)), model=model)[0]

    def brdf(light_dir, view_dir):  # the n points in one vmapped call (n eager calls took ~25 s)
        out = jax.vmap(one)(*(jnp.asarray(x) for x in (up, view_dir, alb, spec, shin, light_dir)))
        return np.asarray(out) / light_dir[:, 2:]

    assert_close(brdf(a, b), brdf(b, a), atol=1e-9, rtol=1e-6, name="f(l, v) = f(v, l)")


def test_rotation_invariance():
    """Rotating samples, normals, eye and lights together changes nothing."""
    s, lights = random_scene(16)
    q, _ = np.linalg.qr(np.random.default_rng(17).normal(size=(3, 3)))
    rot = {k: (s[k] @ q.T if k in ("position", "normal", "eye") else s[k]) for k in s}
    rot_lights = LightArrays(lights.positions @ q.T, lights.colors, lights.directional)
    for model in MODELS:
        assert_close(shade(*args_of(rot, jnp.float32), rot_lights, model=model),
                     shade(*args_of(s, jnp.float32), lights, model=model), atol=1e-5, rtol=2e-4, name=model)


def test_vmap_over_frames():
    s, lights = random_scene(6, n=16)
    eyes = jnp.asarray([[0.0, 0.0, 4.0], [1.0, 2.0, 3.0], [-2.0, 0.5, 3.5]], jnp.float32)
    pos, nrm, _, alb, spec, shin = args_of(s, jnp.float32)
    frames = jnp.stack([pos, pos + 0.1, pos * 0.5])

    def one(p, e):
        return shade(p, nrm, e, alb, spec, shin, lights, model="ggx")

    mapped = jax.jit(jax.vmap(one))(frames, eyes)
    for f in range(3):
        # float32 with exponents up to 1000: n·h rounding (1e-7) is amplified s-fold in (n·h)^s.
        assert_close(mapped[f], one(frames[f], eyes[f]), atol=1e-5, rtol=2e-4, name=f"frame {f}")


@pytest.mark.parametrize("model", MODELS)
def test_gradients_match_finite_differences(model, x64):
    """shade is smooth wherever every light is in front of every sample: reverse-mode gradients
    with respect to positions, normals and light colours match central differences."""
    from jax.test_util import check_grads

    s, _ = random_scene(11, n=6)
    pos, _, eye, alb, spec, shin = args_of(s)
    # Samples lie in [-1, 1]³ with normals near +z; the lights sit well above them.
    lights = LightArrays(np.array([[3.0, 1.0, 6.0], [-2.0, 1.0, 5.0], [0.5, -3.0, 4.0], [0.0, 0.0, 7.0]]),
                         np.random.default_rng(12).uniform(1, 10, (4, 3)), np.zeros(4, bool))
    nrm = jnp.asarray(unit(np.asarray(s["normal"]) * 0.2 + [0.0, 0.0, 1.0]))

    def f(p, n, c):
        return shade(p, n, eye, alb, spec, shin, LightArrays(lights.positions, c, lights.directional), model=model)

    check_grads(f, (pos, nrm, jnp.asarray(lights.colors)), order=1, modes=["rev"], eps=1e-6, atol=1e-5, rtol=1e-5)


def hemisphere_lights(count):
    """Directional lights on a uniform-solid-angle Fibonacci hemisphere around +z, each with
    irradiance 2π/count at normal incidence: shading sums ≈ ∫ f cos dω (a white furnace)."""
    i = np.arange(count) + 0.5
    z = 1 - i / count
    phi = np.pi * (1 + 5 ** 0.5) * i
    r = np.sqrt(1 - z * z)
    to_light = np.stack([r * np.cos(phi), r * np.sin(phi), z], 1)
    return LightArrays(to_light, np.full((count, 3), 2 * np.pi / count), np.ones(count, bool))


@pytest.fixture(scope="module")
def furnace():
    """Reflectance of each model under uniform illumination for exponents × view angles."""
    lights = hemisphere_lights(40000)
    shin = np.repeat([1.0, 16.0, 64.0, 256.0, 1024.0], 3)
    angles = np.radians(np.tile([0.0, 45.0, 75.0], 5))
    eye = 10 * np.stack([np.sin(angles), np.zeros_like(angles), np.cos(angles)], 1)
    n = len(shin)
    up = np.tile([0.0, 0.0, 1.0], (n, 1))
    out = {}
    with jax.enable_x64(True):
        out["lambert"] = np.asarray(shade(np.zeros((n, 3)), up, eye, np.full((n, 3), 0.6), np.zeros((n, 3)), shin,
                                          lights, light_block=256))[:, 0]
        for model in MODELS:
            out[model] = np.asarray(shade(np.zeros((n, 3)), up, eye, np.zeros((n, 3)), np.ones((n, 3)), shin,
                                          lights, model=model, light_block=256))[:, 0]
    return shin, np.degrees(angles), out


def test_furnace_lambert_returns_albedo(furnace):
    _, _, out = furnace
    assert_close(out["lambert"], np.full(15, 0.6), atol=1e-4, rtol=0, name="∫ albedo/π cos dω")


def test_furnace_blinn_phong_normalized_at_normal_incidence(furnace):
    """The (s + 8)/(8π) factor keeps the reflectance near 1 at normal incidence for every s
    (1.07 at s = 16, within 1 % from s = 256 on); without it the lobe's energy falls as 1/s."""
    shin, angle, out = furnace
    head_on = angle == 0
    assert np.all(np.abs(out["blinn_phong"][head_on] - 1.0) < 0.08), out["blinn_phong"][head_on]
    assert np.all(np.abs(out["blinn_phong"][head_on & (shin >= 256)] - 1.0) < 0.01)


def test_furnace_ggx_conserves_energy(furnace):
    """GGX with F0 = 1 never reflects more than it receives; single scattering loses energy for
    rough lobes (0.42 at s = 1, α = 0.82) and approaches 1 as the lobe sharpens."""
    shin, _, out = furnace
    assert np.all(out["ggx"] <= 1.0 + 1e-3), out["ggx"]
    assert np.all(out["ggx"][shin == 1024] > 0.97), out["ggx"]
    assert np.all(np.diff(out["ggx"].reshape(5, 3)[:, 0]) > 0), "sharper lobes lose less energy"


def test_zero_lights_gives_ambient_and_emission():
    s, _ = random_scene(7, n=8)
    none = pack_lights([])
    out = shade(*args_of(s, jnp.float32), none, ambient=0.25, emission=jnp.full((8, 3), 0.5))
    assert_close(out, 0.25 * s["albedo"] + 0.5, atol=1e-6, rtol=0, name="ambient + emission")


def test_no_specular_means_pure_lambert():
    s, lights = random_scene(8)
    s["specular"] = np.zeros_like(s["specular"])
    bp = shade(*args_of(s, jnp.float32), lights, model="blinn_phong")
    ggx = shade(*args_of(s, jnp.float32), lights, model="ggx")
    assert_close(ggx, bp, atol=1e-6, rtol=1e-6, name="ggx with F0 = 0")


# ----------------------------------------------------------------------------- material lookup

@pytest.fixture(scope="module")
def box():
    scene = cornell_box(floor_texture="checker")
    return scene, scene.material_table(), [build_mipmap(t) for t in scene.textures()]


def test_material_lookup_matches_reference(box, x64):
    scene, table, mips = box
    rng = np.random.default_rng(9)
    n = 120
    mid = rng.integers(-1, len(scene.materials), n)
    uv = rng.uniform(0, 1, (n, 2))
    dx, dy = rng.normal(0, 0.01, (n, 2)), rng.normal(0, 0.01, (n, 2))
    got = material_lookup(table, jnp.asarray(mid), jnp.asarray(uv), jnp.asarray(dx), jnp.asarray(dy), mips)
    want = ref.material_lookup(table, mid, uv, dx, dy, mips)
    for name, g, w in zip(("albedo", "specular", "shininess", "emission", "valid"), got, want):
        assert_close(np.asarray(g, np.float64), np.asarray(w, np.float64), atol=1e-9, rtol=0, name=name)
    assert not np.any(np.asarray(got.valid)[mid < 0]) and np.all(np.asarray(got.albedo)[mid < 0] == 0)
    textured = table["texture_id"][np.maximum(mid, 0)] >= 0
    assert np.any(textured & (mid >= 0)), "the draw must include textured samples"
    untextured = (mid >= 0) & ~textured
    assert_close(np.asarray(got.albedo)[untextured], table["diffuse"][mid[untextured]], atol=0, rtol=0, name="plain")


def test_material_lookup_rejects_bad_tables(box):
    scene, table, mips = box
    z = jnp.zeros((2, 2))
    with pytest.raises(InputError, match=r"lacks \['texture_id'\]"):
        material_lookup({k: v for k, v in table.items() if k != "texture_id"}, jnp.zeros(2, int), z, z, z, mips)
    with pytest.raises(InputError, match="only 0 mipmaps were given"):
        material_lookup(table, jnp.zeros(2, int), z, z, z, [])
    with pytest.raises(InputError, match=r"mipmaps\[0\] is ndarray, not a MipMap"):
        material_lookup(table, jnp.zeros(2, int), z, z, z, [np.zeros((4, 4, 3))])


def test_shade_rejects_bad_input():
    s, lights = random_scene(10, n=4)
    a = args_of(s, jnp.float32)
    with pytest.raises(InputError, match="model must be one of"):
        shade(*a, lights, model="phong")
    with pytest.raises(InputError, match="light_block must be an integer >= 1"):
        shade(*a, lights, light_block=0)
    with pytest.raises(InputError, match="sample_block must be an integer >= 1"):
        shade(*a, lights, sample_block=2.5)
    with pytest.raises(InputError, match=r"normal must have shape \(\.\.\., 3\)"):
        shade(a[0], a[1][:, :2], *a[2:], lights)
    with pytest.raises(InputError, match="lights must be a LightArrays"):
        shade(*a, [PointLight([0, 0, 1])])
    with pytest.raises(InputError, match=r"positions \(L, 3\), colors \(L, 3\), directional \(L,\)"):
        shade(*a, LightArrays(np.zeros((2, 3)), np.zeros((3, 3)), np.zeros(2, bool)))
    with pytest.raises(InputError, match="do not broadcast"):
        shade(a[0], a[1], a[2], jnp.zeros((5, 3)), *a[4:], lights)


@pytest.mark.parametrize("model", MODELS)
def test_strict_dtype_and_rank_promotion(box, model, strict_promotion):
    """Documented shapes ((3,) eye and ambient, (N,) shininess) need no implicit rank promotion."""
    _, table, mips = box
    lights = pack_lights([PointLight([0.0, 0.0, 3.0]), DirectionalLight([0.0, 0.0, -1.0])])
    up = jnp.tile(jnp.array([0.0, 0.0, 1.0]), (5, 1))
    uv, d = jnp.full((5, 2), 0.3), jnp.full((5, 2), 0.01)
    surf = material_lookup(table, jnp.arange(5, dtype=jnp.int32) - 1, uv, d, d, mips)
    out = shade(jnp.zeros((5, 3)), up, jnp.array([0.0, 0.0, 5.0]), surf.albedo, surf.specular, surf.shininess,
                lights, model=model, ambient=jnp.full((3,), 0.1), emission=surf.emission)
    assert out.shape == (5, 3) and out.dtype == jnp.float32


def test_docstring_examples_run():
    import doctest
    import importlib

    result = doctest.testmod(importlib.import_module("jaxrtg.aa.shading"))
    assert result.attempted > 0 and result.failed == 0, result
