"""Texture filtering: JAX vs NumPy reference, brute force, invariants, and OpenImageIO's TextureSystem.

OpenImageIO set-up (so that both sides filter the same data): the pyramid that
``jaxrtg.aa.build_mipmap`` builds is written level by level into a tiled, MIP-mapped float32
OpenEXR file (OpenEXR's round-down level sizes are our ``n // 2``), so OIIO never builds its own
levels (no automip, no resize to powers of two) and never converts colour (float data, linear).
Options: wrap periodic on both axes, bilinear interpolation (OIIO's default is smart bicubic),
``mipmode`` Trilinear or Aniso with ``anisotropic = 16``. Lookups pass ``t = 1 - v`` and
``dt = -dv``.

Residual differences are rule differences, not bugs; ``test_oiio_rules_emulated`` proves it by
re-implementing OIIO's rules on our pyramid and matching OIIO to ~1e-6:
- trilinear: OIIO takes the filter width from the derivative *components*
  (``max(|dsdx|, |dsdy|, |dtdx|, |dtdy|)``) and blends levels linearly in width
  (``2 w - 1``); we use OpenGL's vector lengths and a blend linear in ``log2``.
- aniso: OIIO spreads ``2·aspect - 1`` probes over ±(major - minor) with Gaussian weights (a wider,
  smoother filter along the major axis) and widens the ellipse when clamped; we use ``ceil(aspect)``
  equal-weight probes covering one pixel (a box filter).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import reference.aa_shade as ref
from jaxrtg import InputError
from jaxrtg.aa import build_mipmap, represented_footprint, sample, widen_footprint
from jaxrtg.aa.texture import box_downsample_matrix
from jaxrtg.image import read
from jaxrtg.scene.builtin import checker_texture
from tests.conftest import shared_path
from tests.helpers import assert_close

N_LOOKUPS = 300
jsample = jax.jit(sample, static_argnames=("mode", "max_aniso", "wrap"))

# RMSE bounds against OIIO (values in [0, 1]); measured values are in docs/texture_filtering.md.
RMSE_BOUND = {("checker", "trilinear"): 0.025, ("checker", "aniso"): 0.055,
              ("spot", "trilinear"): 0.012, ("spot", "aniso"): 0.02}


def srgb_to_linear(c):
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


@pytest.fixture(scope="module")
def textures():
    spot = srgb_to_linear(read(shared_path("scenes", "textured", "spot", "spot_texture.png"))[..., :3])
    return {"checker": checker_texture(), "spot": spot.astype(np.float32)}


@pytest.fixture(scope="module")
def mips(textures):
    return {name: build_mipmap(t) for name, t in textures.items()}


def random_lookups(rng, n, width, height, *, uv_range=(-0.5, 1.5)):
    """uv and per-pixel derivatives: footprints from 0.3 to 300 texels, aspect 1..20, any angle,
    up to ±30° of shear between the two pixel steps."""
    uv = rng.uniform(*uv_range, (n, 2))
    major = 10.0 ** rng.uniform(-0.5, 2.5, n)
    aspect = 10.0 ** rng.uniform(0.0, 1.3, n)
    ang = rng.uniform(0, np.pi, n)
    shear = rng.uniform(-np.pi / 6, np.pi / 6, n)
    jx = np.stack([np.cos(ang), np.sin(ang)], 1) * major[:, None]
    jy = np.stack([-np.sin(ang + shear), np.cos(ang + shear)], 1) * (major / aspect)[:, None]
    texel = np.array([1.0 / width, 1.0 / height])
    return uv, jx * texel, jy * texel


def lookups_for(name, mip, seed):
    return random_lookups(np.random.default_rng(seed), N_LOOKUPS, mip.widths[0], mip.heights[0])


# ----------------------------------------------------------------------------- OpenImageIO oracle

def write_mip_exr(path, mip):
    import OpenImageIO as oiio

    out = oiio.ImageOutput.create(str(path))
    for level, texels in enumerate(mip.levels()):
        h, w, c = texels.shape
        spec = oiio.ImageSpec(w, h, c, oiio.FLOAT)
        spec.tile_width = spec.tile_height = 64
        spec.attribute("textureformat", "Plain Texture")  # makes the EXR writer store MIP levels
        spec.attribute("wrapmodes", "periodic,periodic")
        assert out.open(str(path), spec, "Create" if level == 0 else "AppendMIPLevel"), out.geterror()
        assert out.write_image(np.ascontiguousarray(texels, np.float32)), out.geterror()
    out.close()
    # The file holds exactly our levels, so OIIO has nothing to generate or resize.
    inp = oiio.ImageInput.open(str(path))
    sizes = []
    while inp.seek_subimage(0, len(sizes)):
        sizes.append((inp.spec().height, inp.spec().width))
    inp.close()
    assert sizes == list(zip(mip.heights, mip.widths)), sizes


@pytest.fixture(scope="module")
def oiio_files(mips, tmp_path_factory):
    folder = tmp_path_factory.mktemp("oiio_textures")
    files = {}
    for name, mip in mips.items():
        files[name] = folder / f"{name}.exr"
        write_mip_exr(files[name], mip)
    return files


def oiio_texture(path, uv, duv_dx, duv_dy, *, mode, channels=3):
    import OpenImageIO as oiio

    ts = oiio.TextureSystem(shared=False)
    ts.attribute("automip", 0)  # the default; explicit because a missing level must not be invented
    ts.attribute("gray_to_rgb", 0)
    opt = oiio.TextureOpt()
    opt.mipmode = {"trilinear": oiio.MipMode.Trilinear, "aniso": oiio.MipMode.Aniso}[mode]
    opt.interpmode = oiio.InterpMode.Bilinear
    opt.swrap = opt.twrap = oiio.Wrap.Periodic
    opt.anisotropic = 16
    out = [ts.texture(str(path), opt, float(u), float(1.0 - v), float(dx[0]), float(-dx[1]),
                      float(dy[0]), float(-dy[1]), channels)
           for (u, v), dx, dy in zip(uv, duv_dx, duv_dy)]
    return np.asarray(out, np.float64)


def rmse(a, b):
    return float(np.sqrt(np.mean((np.asarray(a, np.float64) - np.asarray(b, np.float64)) ** 2)))


@pytest.fixture(scope="module")
def oiio_results(mips, oiio_files):
    """Per (texture, mode): lookups, OIIO's answer, ours, and plain bilinear for scale."""
    res = {}
    for seed, (name, mip) in enumerate(mips.items()):
        uv, dx, dy = lookups_for(name, mip, seed)
        args = [jnp.asarray(a, jnp.float32) for a in (uv, dx, dy)]
        bil = np.asarray(jsample(mip, *args, mode="bilinear"))
        for mode in ("trilinear", "aniso"):
            res[name, mode] = dict(lookups=(uv, dx, dy), oiio=oiio_texture(oiio_files[name], uv, dx, dy, mode=mode),
                                   ours=np.asarray(jsample(mip, *args, mode=mode)), bilinear=bil)
    return res


@pytest.mark.parametrize("name,mode", sorted(RMSE_BOUND))
def test_oiio_rmse_bound(oiio_results, name, mode):
    r = oiio_results[name, mode]
    err = rmse(r["ours"], r["oiio"])
    print(f"{name}/{mode}: RMSE vs OIIO {err:.4f} (max {np.abs(r['ours'] - r['oiio']).max():.3f}); "
          f"level-0 bilinear {rmse(r['bilinear'], r['oiio']):.4f}")  # figures for docs (-s)
    assert err <= RMSE_BOUND[name, mode], f"{name}/{mode}: RMSE vs OIIO {err:.4f} > {RMSE_BOUND[name, mode]}"
    # The bound discriminates: ignoring the footprint (level-0 bilinear) is far outside it.
    assert rmse(r["bilinear"], r["oiio"]) > 3 * RMSE_BOUND[name, mode]


def _oiio_levels(levels, width):
    """OIIO's compute_miplevels: the first level where the filter is <= 1 texel, blended 2w - 1."""
    for m, lv in enumerate(levels):
        r = width * min(lv.shape[:2])
        if r <= 1.0:
            if m == 0:
                return [(0, 1.0)], True
            b = min(max(2.0 * r - 1.0, 0.0), 1.0)
            return [(m - 1, 1.0 - b), (m, b)], False
    return [(len(levels) - 1, 1.0)], False


def oiio_rule_trilinear(levels, s, t, dsdx, dtdx, dsdy, dtdy):
    width = max(abs(dsdx), abs(dsdy), abs(dtdx), abs(dtdy))
    return sum(w * ref.bilinear(levels[m], s, t, "periodic") for m, w in _oiio_levels(levels, width)[0])


def oiio_rule_aniso(levels, s, t, dsdx, dtdx, dsdy, dtdy, aniso=16):
    a, b, c = dtdx ** 2 + dtdy ** 2, -2.0 * (dsdx * dtdx + dsdy * dtdy), dsdx ** 2 + dsdy ** 2
    root = math.hypot(a - c, b)
    major, minor = math.sqrt(max((a + c + root) / 2, 0.0)), math.sqrt(max((a + c - root) / 2, 0.0))
    theta = math.atan2(b, a - c) / 2 + math.pi / 2
    aspect = max(major / minor, 1.0) if minor > 0 else 1e6
    if aspect > aniso:  # OIIO's "split the difference" clamp
        aspect, major = aniso, 0.5 * (major + minor * aniso)
        minor = major / aniso
    level_weights, magnified = _oiio_levels(levels, minor)
    if magnified and minor * max(levels[0].shape[:2]) < 0.5:
        aspect = min(max(major * max(levels[0].shape[:2]) * 2, 1.0), aniso)
    n = max(1, int(2 * aspect - 1))
    if n <= 2:
        pos, wts = ([0.0], [1.0]) if n == 1 else ([-0.5, 0.5], [0.5, 0.5])
    else:
        pos = [2 * (i + 0.5) / n - 1 for i in range(n)]
        wts = [math.exp(-2 * (p * major / (2 * (major - minor))) ** 2) for p in pos]
        wts = [w / sum(wts) for w in wts]
    ds, dt = math.cos(theta) * (major - minor), math.sin(theta) * (major - minor)
    return sum(lw * sum(w * ref.bilinear(levels[m], s + p * ds, t + p * dt, "periodic") for p, w in zip(pos, wts))
               for m, lw in level_weights)


@pytest.mark.parametrize("name,mode", sorted(RMSE_BOUND))
def test_oiio_rules_emulated(oiio_results, mips, name, mode):
    """OIIO's own rules on our pyramid reproduce OIIO: same data, same (s, t) and texel-centre
    conventions, so the residual in test_oiio_rmse_bound is the rule difference alone."""
    r = oiio_results[name, mode]
    levels = mips[name].levels()
    rule = oiio_rule_trilinear if mode == "trilinear" else oiio_rule_aniso
    uv, dx, dy = r["lookups"]
    emulated = np.array([rule(levels, u, 1 - v, x[0], -x[1], y[0], -y[1]) for (u, v), x, y in zip(uv, dx, dy)])
    assert_close(emulated, r["oiio"], atol=1e-4, rtol=0, name=f"{name}/{mode} OIIO-rule emulation")


def test_oiio_tiny_footprint_is_bilinear(mips, oiio_files):
    mip = mips["checker"]
    uv, dx, dy = lookups_for("checker", mip, 7)
    ours = np.asarray(jsample(mip, *(jnp.asarray(a, jnp.float32) for a in (uv, dx, dy)), mode="bilinear"))
    theirs = oiio_texture(oiio_files["checker"], uv, dx * 1e-4, dy * 1e-4, mode="trilinear")
    assert_close(ours, theirs, atol=1e-4, rtol=0, name="bilinear vs OIIO at tiny footprints")


# ----------------------------------------------------------------------------- exact checks

@pytest.fixture(scope="module")
def small():
    """A non-power-of-two random texture (13×9, 2 channels) and its pyramid."""
    tex = np.random.default_rng(3).random((13, 9, 2)).astype(np.float32)
    return tex, build_mipmap(tex)


def brute_force_bilinear(tex, uv):
    """Bilinear = tent-weighted sum over every texel, periodic distances."""
    h, w = tex.shape[:2]
    s, t = uv[:, 0], 1.0 - uv[:, 1]
    xc, yc = (np.arange(w) + 0.5) / w, (np.arange(h) + 0.5) / h

    def tent(d, n):
        d = (d + 0.5) % 1.0 - 0.5  # periodic distance in texture units
        return np.clip(1.0 - np.abs(d * n), 0.0, None)

    wx = tent(s[:, None] - xc[None], w)
    wy = tent(t[:, None] - yc[None], h)
    return np.einsum("ny,nx,yxc->nc", wy, wx, tex.astype(np.float64))


def brute_force_nearest(tex, uv):
    h, w = tex.shape[:2]
    s, t = uv[:, 0] % 1.0, (1.0 - uv[:, 1]) % 1.0
    # The texel whose centre is closest in the periodic sense is the one whose cell holds (s, t).
    dx = np.abs(((s[:, None] - (np.arange(w) + 0.5) / w) + 0.5) % 1.0 - 0.5)
    dy = np.abs(((t[:, None] - (np.arange(h) + 0.5) / h) + 0.5) % 1.0 - 0.5)
    return tex[np.argmin(dy, 1), np.argmin(dx, 1)].astype(np.float64)


def test_nearest_and_bilinear_vs_brute_force(small, x64):
    tex, mip = small
    uv = np.random.default_rng(4).uniform(-1.5, 2.5, (N_LOOKUPS, 2))
    zero = np.zeros_like(uv)
    assert_close(sample(mip, jnp.asarray(uv), zero, zero, mode="bilinear"), brute_force_bilinear(tex, uv),
                 atol=1e-12, rtol=0, name="bilinear")
    assert_close(sample(mip, jnp.asarray(uv), zero, zero, mode="nearest"), brute_force_nearest(tex, uv),
                 atol=0, rtol=0, name="nearest")


@pytest.mark.parametrize("wrap", ["periodic", "clamp"])
@pytest.mark.parametrize("mode", ["nearest", "bilinear", "trilinear", "aniso"])
def test_matches_reference(small, mode, wrap, x64):
    tex, mip = small
    uv, dx, dy = random_lookups(np.random.default_rng(5), 200, 9, 13)
    got = sample(mip, jnp.asarray(uv), jnp.asarray(dx), jnp.asarray(dy), mode=mode, max_aniso=8, wrap=wrap)
    want = ref.sample(mip.levels(), uv, dx, dy, mode=mode, max_aniso=8, wrap=wrap)
    assert_close(got, want, atol=1e-9, rtol=0, name=f"{mode}/{wrap}")


def test_pyramid_matches_reference_and_preserves_means(small):
    tex, mip = small
    levels = ref.build_mipmap(tex)
    assert [lv.shape[:2] for lv in levels] == [(13, 9), (6, 4), (3, 2), (1, 1)]
    assert (mip.heights, mip.widths) == ((13, 6, 3, 1), (9, 4, 2, 1))
    for got, want in zip(mip.levels(), levels):
        assert_close(got, want, atol=1e-6, rtol=0, name="pyramid level")
        # Area-weighted box filtering keeps the texture's mean (its sum per unit area).
        assert_close(want.mean(axis=(0, 1)), tex.astype(np.float64).mean(axis=(0, 1)), atol=1e-12, rtol=0,
                     name="level mean")


@pytest.mark.parametrize("n", [1, 2, 3, 7, 64, 1023])
def test_box_weights_partition(n):
    w = box_downsample_matrix(n)
    assert w.shape == (max(1, n // 2), n)
    assert_close(w.sum(axis=1), np.ones(w.shape[0]), atol=1e-12, rtol=0, name="rows")
    assert_close(w.sum(axis=0), np.full(n, w.shape[0] / n), atol=1e-12, rtol=0, name="columns")


@pytest.fixture(scope="module")
def constant_mip():
    return build_mipmap(np.broadcast_to(np.array([0.2, 0.5, 0.9], np.float32), (23, 17, 3)))


@settings(max_examples=20)
@given(data=st.data())
def test_constant_texture_any_footprint(constant_mip, data):
    seed = data.draw(st.integers(0, 2**31 - 1), label="seed")
    mode = data.draw(st.sampled_from(["trilinear", "aniso", "bilinear", "nearest"]), label="mode")
    wrap = data.draw(st.sampled_from(["periodic", "clamp"]), label="wrap")
    scale = data.draw(st.sampled_from([1e-6, 1.0, 1e3]), label="footprint scale")
    uv, dx, dy = random_lookups(np.random.default_rng(seed), 64, 17, 23, uv_range=(-3.0, 3.0))
    got = jsample(constant_mip, *(jnp.asarray(a, jnp.float32) for a in (uv, dx * scale, dy * scale)),
                  mode=mode, wrap=wrap)
    assert_close(got, np.broadcast_to([0.2, 0.5, 0.9], got.shape), atol=2e-6, rtol=0, name="constant")


def test_degenerate_footprints_are_finite(constant_mip):
    uv = jnp.full((4, 2), 0.3)
    dx = jnp.array([[0.0, 0.0], [0.1, 0.0], [0.1, 0.1], [1e30, 0.0]])
    dy = jnp.array([[0.0, 0.0], [0.0, 0.0], [0.1, 0.1], [0.0, 1e-30]])  # zero, line, collinear, huge
    for mode in ("trilinear", "aniso"):
        assert_close(sample(constant_mip, uv, dx, dy, mode=mode), np.broadcast_to([0.2, 0.5, 0.9], (4, 3)),
                     atol=2e-6, rtol=0, name=mode)


@pytest.mark.parametrize("mode,scale,atol", [("trilinear", 1e-3, 2e-6), ("aniso", 1e-7, 2e-5)])
def test_tiny_footprint_is_level0_bilinear(mips, mode, scale, atol):
    """Below one texel trilinear is level-0 bilinear exactly. Aniso still spreads its probes over
    the (tiny) major axis, here at most 3e-5 texels: symmetric probes of the piecewise-linear
    bilinear surface average to its centre value except across a texel edge, where the error is
    below spread × slope < 2e-5."""
    mip = mips["checker"]
    uv, dx, dy = lookups_for("checker", mip, 11)
    args = [jnp.asarray(a, jnp.float32) for a in (uv, dx * scale, dy * scale)]
    assert_close(jsample(mip, *args, mode=mode), jsample(mip, *args, mode="bilinear"), atol=atol, rtol=0,
                 name=mode)


def test_vmap_and_jit_agree(small):
    tex, mip = small
    uv, dx, dy = (jnp.asarray(a, jnp.float32).reshape(4, 25, 2) for a in random_lookups(np.random.default_rng(8), 100, 9, 13))
    batched = sample(mip, uv, dx, dy, mode="aniso")
    mapped = jax.vmap(lambda m, a, b, c: sample(m, a, b, c, mode="aniso"), in_axes=(None, 0, 0, 0))(mip, uv, dx, dy)
    assert batched.shape == (4, 25, 2)
    assert_close(mapped, batched, atol=1e-6, rtol=0, name="vmap")
    assert_close(jax.jit(lambda m: sample(m, uv, dx, dy, mode="aniso"))(mip), batched, atol=1e-6, rtol=0, name="jit")


# ----------------------------------------------------------------------------- footprint widening

GRID4 = np.stack(np.meshgrid((np.arange(4) + 0.5) / 4 - 0.5, (np.arange(4) + 0.5) / 4 - 0.5), -1).reshape(16, 2)


def test_full_cluster_widens_to_one_pixel():
    members = np.ones(16, bool)
    centroid, spread = represented_footprint(GRID4, members, 5)
    assert_close(centroid, -GRID4[5], atol=1e-7, rtol=0, name="centroid")
    assert_close(spread, GRID4.std(axis=0), atol=1e-7, rtol=0, name="spread")
    uv, dx, dy = jnp.array([0.4, 0.6]), jnp.array([0.01, 0.002]), jnp.array([-0.003, 0.02])
    wuv, wdx, wdy = widen_footprint(uv, dx, dy, centroid=centroid, spread=spread, sample_width=0.25)
    assert_close(wdx, dx, atol=1e-7, rtol=0, name="duv_dx")  # the whole pixel: per-pixel derivatives
    assert_close(wdy, dy, atol=1e-7, rtol=0, name="duv_dy")
    # Re-centred on the pixel centre: the representative sat at GRID4[5] from it.
    assert_close(wuv, uv - dx * GRID4[5, 0] - dy * GRID4[5, 1], atol=1e-7, rtol=0, name="uv")
    ruv, rdx, rdy = ref.widen_footprint(uv, dx, dy, centroid=centroid, spread=spread, sample_width=0.25)
    assert_close(wuv, ruv, atol=1e-7, rtol=0, name="reference uv")
    assert_close(wdx, rdx, atol=1e-7, rtol=0, name="reference dx")


def test_single_sample_keeps_its_own_footprint():
    members = np.eye(16, dtype=bool)[3]
    centroid, spread = represented_footprint(GRID4, members, 3)
    assert_close(centroid, np.zeros(2), atol=0, rtol=0, name="centroid")
    _, dx, dy = widen_footprint(jnp.zeros(2), jnp.array([0.01, 0.0]), jnp.array([0.0, 0.02]),
                                centroid=centroid, spread=spread, sample_width=0.25)
    assert_close(dx, [0.0025, 0.0], atol=1e-9, rtol=0, name="dx")
    assert_close(dy, [0.0, 0.005], atol=1e-9, rtol=0, name="dy")


@settings(max_examples=25)
@given(mask=st.lists(st.booleans(), min_size=16, max_size=16).filter(any), rep=st.integers(0, 15))
def test_represented_footprint_is_mean_and_std(mask, rep):
    members = np.asarray(mask)
    centroid, spread = represented_footprint(GRID4, members, rep)
    chosen = GRID4[members]
    assert_close(centroid, chosen.mean(0) - GRID4[rep], atol=1e-6, rtol=0, name="centroid")
    assert_close(spread, chosen.std(0), atol=1e-6, rtol=0, name="spread")
    uv, dx, dy = jnp.array([0.5, 0.5]), jnp.array([0.02, 0.01]), jnp.array([-0.01, 0.03])
    wuv, wdx, wdy = widen_footprint(uv, dx, dy, centroid=centroid, spread=spread, sample_width=0.25)
    # Never narrower than one sample; widening scales each pixel step, never rotates it.
    assert float(wdx[0] / dx[0]) >= 0.25 - 1e-6 and float(wdy[1] / dy[1]) >= 0.25 - 1e-6
    assert_close(wdx / dx, np.full(2, wdx[0] / dx[0]), atol=1e-6, rtol=0, name="dx direction")
    assert_close(wuv, uv + dx * centroid[0] + dy * centroid[1], atol=1e-7, rtol=0, name="re-centred uv")


def test_widened_lookup_approximates_supersampling(mips):
    """A representative standing for all 16 samples: its widened, re-centred lookup must be close
    to the average of the 16 per-sample lookups (what SSAA would resolve); the un-widened lookup
    of the representative alone aliases."""
    mip = mips["checker"]
    rng = np.random.default_rng(12)
    n = 200
    uv, dx, dy = random_lookups(rng, n, 256, 256, uv_range=(0.0, 1.0))
    dx, dy = dx * 4, dy * 4  # minified: 1.2..1200 texels per pixel
    sub = [uv + dx * o[0] + dy * o[1] for o in GRID4]
    f = lambda a, b, c: np.asarray(jsample(mip, *(jnp.asarray(x, jnp.float32) for x in (a, b, c)), mode="aniso"))
    ssaa = np.mean([f(s, dx / 4, dy / 4) for s in sub], axis=0)
    rep = rng.integers(0, 16, n)
    rep_uv = np.stack([sub[r][i] for i, r in enumerate(rep)])
    centroid, spread = represented_footprint(np.broadcast_to(GRID4, (n, 16, 2)), np.ones((n, 16), bool), rep)
    wuv, wdx, wdy = widen_footprint(rep_uv, dx, dy, centroid=centroid, spread=spread, sample_width=0.25)
    widened = f(np.asarray(wuv), np.asarray(wdx), np.asarray(wdy))
    plain = f(rep_uv, dx / 4, dy / 4)
    e_w, e_p = rmse(widened, ssaa), rmse(plain, ssaa)
    print(f"vs 16-sample average: widened RMSE {e_w:.4f}, un-widened {e_p:.4f}")  # for docs (-s)
    assert e_w < 0.5 * e_p, f"widened RMSE {e_w:.4f} vs un-widened {e_p:.4f}"
    assert e_w < 0.05


# ----------------------------------------------------------------------------- bad input

def test_build_mipmap_rejects_bad_textures():
    with pytest.raises(InputError, match=r"must be \(H, W, C\)"):
        build_mipmap(np.zeros((2, 2, 2, 2)))
    with pytest.raises(InputError, match=r"must be \(H, W, C\)"):
        build_mipmap(np.zeros((0, 4, 3)))
    with pytest.raises(InputError, match="NaN, inf"):
        build_mipmap(np.full((2, 2), np.nan))


def test_sample_rejects_bad_options(small):
    _, mip = small
    uv = jnp.zeros((3, 2))
    with pytest.raises(InputError, match="mode must be one of"):
        sample(mip, uv, uv, uv, mode="cubic")
    with pytest.raises(InputError, match="wrap must be one of"):
        sample(mip, uv, uv, uv, wrap="mirror")
    with pytest.raises(InputError, match="max_aniso must be an integer >= 1"):
        sample(mip, uv, uv, uv, max_aniso=0)
    with pytest.raises(InputError, match=r"uv must have shape \(\.\.\., 2\)"):
        sample(mip, jnp.zeros((3, 3)), uv, uv)
    with pytest.raises(InputError, match="do not broadcast"):
        sample(mip, uv, jnp.zeros((4, 2)), uv)
    with pytest.raises(InputError, match="mip must be a MipMap"):
        sample(np.zeros((4, 4, 3)), uv, uv, uv)
    with pytest.raises(InputError, match=r"centroid must have shape \(\.\.\., 2\)"):
        widen_footprint(uv, uv, uv, centroid=jnp.zeros(3), spread=jnp.zeros(2))


@pytest.mark.parametrize("mode", ["bilinear", "trilinear", "aniso"])
def test_gradients_on_a_ramp(mode, x64):
    """Channel 0 holds the column index x, channel 1 the row y. Box filtering keeps a ramp a ramp,
    so away from the edges every mode returns (u W - 1/2, (1 - v) H - 1/2) whatever the footprint:
    d/du = (W, 0), d/dv = (0, -H), d/d(duv) = 0, finite also for round and degenerate footprints."""
    h = w = 64
    ramp = np.stack(np.meshgrid(np.arange(w), np.arange(h)), -1).astype(np.float32)
    mip = build_mipmap(ramp)
    uv = jnp.asarray(np.random.default_rng(13).uniform(0.4, 0.6, (6, 2)))
    dx = jnp.asarray([[2.0, 0.0], [1.0, 1.0], [3.0, 0.5], [0.0, 0.0], [5.0, 0.0], [0.2, 0.0]]) / w
    dy = jnp.asarray([[0.0, 2.0], [-1.0, 1.0], [0.1, 0.4], [0.0, 0.0], [0.0, 0.0], [0.0, 0.2]]) / w

    def f(uv, dx, dy, c):
        return jnp.sum(sample(mip, uv, dx, dy, mode=mode, wrap="clamp")[:, c])

    value = sample(mip, uv, dx, dy, mode=mode, wrap="clamp")
    assert_close(value, np.stack([uv[:, 0] * w - 0.5, (1 - uv[:, 1]) * h - 0.5], -1), atol=1e-9, rtol=0, name="ramp")
    for c, expect in ((0, [w, 0.0]), (1, [0.0, -h])):
        g_uv, g_dx, g_dy = jax.grad(f, argnums=(0, 1, 2))(uv, dx, dy, c)
        assert_close(g_uv, np.broadcast_to(expect, (6, 2)), atol=1e-7, rtol=0, name=f"d/duv channel {c}")
        assert_close(g_dx, np.zeros((6, 2)), atol=1e-6, rtol=0, name=f"d/dduv_dx channel {c}")
        assert_close(g_dy, np.zeros((6, 2)), atol=1e-6, rtol=0, name=f"d/dduv_dy channel {c}")


@pytest.mark.parametrize("mode", ["nearest", "bilinear", "trilinear", "aniso"])
def test_strict_dtype_and_rank_promotion(small, mode, strict_promotion):
    _, mip = small
    uv = jnp.full((5, 2), 0.3)
    d = jnp.full((5, 2), 0.05)
    assert sample(mip, uv, d, d * 0.3, mode=mode).shape == (5, 2)
    c, s = represented_footprint(jnp.zeros((5, 4, 2)), jnp.ones((5, 4), bool), jnp.zeros(5, jnp.int32))
    assert widen_footprint(uv, d, d, centroid=c, spread=s, sample_width=0.25)[0].shape == (5, 2)


def test_new_texels_and_lookups_do_not_retrace():
    """A MipMap's level layout is static, its texels are data: another texture of the same size
    and new lookups reuse the compiled function."""
    traces = []

    @jax.jit
    def f(mip, uv):
        traces.append(1)
        return sample(mip, uv, jnp.full_like(uv, 0.01), jnp.full_like(uv, 0.002), mode="aniso")

    rng = np.random.default_rng(14)
    for _ in range(3):
        f(build_mipmap(rng.random((12, 20, 3), np.float32)), jnp.asarray(rng.random((8, 2)), jnp.float32))
    assert len(traces) == 1
    f(build_mipmap(rng.random((13, 20, 3), np.float32)), jnp.zeros((8, 2)))  # new layout: one more trace
    assert len(traces) == 2


def test_docstring_examples_run():
    import doctest
    import importlib

    # importlib: the attribute jaxrtg.aa.texture may be the function re-exported under that name.
    result = doctest.testmod(importlib.import_module("jaxrtg.aa.texture"))
    assert result.attempted > 0 and result.failed == 0, result
