"""Image quality against a 64-spp SSAA ground truth (PSNR, SSIM, FLIP on display-encoded images),
reported beside shaded samples per pixel. Small images (96x72) keep the suite fast; the
benchmark (benchmarks/aa.py) measures the same at 640x480 and 1280x720.

Thresholds (stated here, met at 96x72 with the default classifier thresholds):

- adaptive within 1 dB PSNR, 0.002 SSIM and 0.005 FLIP of 16-spp SSAA;
- adaptive at least 5 dB PSNR better than ``single`` and than ``fxaa``;
- adaptive shades at most 50 % (Cornell box: at this coarse resolution a pixel spans ~1 cm, so
  the light-proximity term supersamples the walls near the lights) and 15 % (Spot) of the samples;
- MSAA (one shade per primitive) lies between single and SSAA.
"""

from __future__ import annotations

import numpy as np
import pytest

from jaxrtg.aa import light_grid, render
from jaxrtg.image import flip, psnr, ssim, to_display
from jaxrtg.raster import gbuffer, plan_raster
from jaxrtg.raster.plan import BLOCK
from jaxrtg.scene import Material, load
from tests.aa.conftest import QUALITY
from tests.conftest import shared_path

METHODS = ("ssaa", "adaptive", "msaa", "single", "fxaa")
#: (samples per pixel, pattern) of the G-buffers: the 64-spp truth, the 16-spp methods, single/fxaa.
GBUFFERS = ((64, "rotated"), (16, "rotated"), (1, "grid"))


def spot_scene():
    d = shared_path("scenes", "textured", "spot")
    return load(d / "spot_triangulated.obj", texture=d / "spot_texture.png", width=QUALITY[0], height=QUALITY[1])


def one_shape(*scenes):
    """The scenes padded to one shape, so that one compiled program of each stage serves them all
    (compiling, not computing, is what a 96x72 quality figure costs):

    - as many vertices and faces: degenerate triangles on vertex 0 are appended (zero area: they
      cover no sample, as the rasterizer's own padding);
    - as many materials, with textures of the same sizes in the same order: each scene gets
      unused materials holding black textures of the other scenes' sizes (before its own
      materials for the scenes listed before it, after them for those after it), then plain
      unused materials up to the largest count.

    What each scene shows is unchanged: the same visible triangles with the same materials (the
    shaders filter every bound texture and keep the sample's own material's; test_padding_keeps_each_face).
    """
    nv = max(len(sc.vertices) for sc in scenes)
    nf = max(len(sc.faces) for sc in scenes)
    dummies = [tuple(Material(texture=np.zeros_like(t), name="padding") for t in sc.textures()) for sc in scenes]
    out = []
    for i, sc in enumerate(scenes):
        before = sum(dummies[:i], ())
        mats = before + tuple(sc.materials) + sum(dummies[i + 1:], ())
        out.append([sc, before, mats])
    nm = max(len(m) for _, _, m in out)
    padded = []
    for sc, before, mats in out:
        mats = mats + tuple(Material(name="padding") for _ in range(nm - len(mats)))
        v, f = len(sc.vertices), len(sc.faces)
        vertices = np.concatenate([sc.vertices, np.repeat(sc.vertices[:1], nv - v, axis=0)])
        faces = np.concatenate([sc.faces, np.zeros((nf - f, 3), sc.faces.dtype)])
        fm = np.concatenate([sc.face_material + len(before), np.full(nf - f, len(before), sc.face_material.dtype)])
        pad = lambda a: None if a is None else np.concatenate([a, np.repeat(a[:1], nv - v, axis=0)])  # noqa: E731
        padded.append(sc.replace(vertices=vertices, faces=faces, face_material=fm, materials=mats,
                                 uv=pad(sc.uv), normals=pad(sc.normals)))
    return padded


def common_capacity(scenes) -> int:
    """A rasterizer pair-list bound (``min_capacity``) that gives every scene the same lists."""
    plans = [plan_raster(sc.vertices, sc.faces, sc.camera, spp=1) for sc in scenes]
    return max(max(p.pairs for p in plans), max(p.blocks for p in plans) * BLOCK * BLOCK)


def figures(scene, lights, min_capacity):
    g = {spp: gbuffer(scene, spp=spp, pattern=pattern, min_capacity=min_capacity) for spp, pattern in GBUFFERS}
    truth, _ = render(scene, lights=lights, g=g[64], method="ssaa")
    ref = to_display(truth)
    out = {}
    # One shade-list capacity for every scene and method: a slot per sample (nothing overflows),
    # so the lists share their compiled programs too.
    cap = dict(capacity=int(np.prod(g[16].tri_id.shape)))
    for method in METHODS:
        img, stats = render(scene, lights=lights, g=g[1 if method in ("single", "fxaa") else 16], method=method,
                            **(cap if method in ("adaptive", "msaa") else {}))
        test = to_display(img)
        out[method] = dict(psnr=psnr(ref, test), ssim=ssim(ref, test), flip=flip(ref, test),
                           shaded_fraction=stats.shaded_fraction,
                           shaded_per_pixel=stats.shaded_samples / (img.shape[0] * img.shape[1]))
    print(f"\n{scene.name} {QUALITY[0]}x{QUALITY[1]}, 16 spp vs 64-spp SSAA:")
    for method, f in out.items():
        print(f"  {method:9s} PSNR {f['psnr']:6.2f} dB  SSIM {f['ssim']:.4f}  FLIP {f['flip']:.4f}  "
              f"shaded {100 * f['shaded_fraction']:5.1f} % ({f['shaded_per_pixel']:.2f} per pixel)")
    return out


@pytest.fixture(scope="module")
def scenes(cornell):
    """{name: (scene, lights)}: the Cornell box and Spot, padded to one shape, 8 point lights each."""
    spot = spot_scene()
    c, s = one_shape(cornell, spot)
    return {"cornell": (c, light_grid(cornell, 8, spread=0.6)), "spot": (s, light_grid(spot, 8, height=1.6, spread=1.5))}


@pytest.fixture(scope="module")
def all_figures(scenes):
    cap = common_capacity([sc for sc, _ in scenes.values()])
    return {name: figures(sc, lights, cap) for name, (sc, lights) in scenes.items()}


@pytest.mark.parametrize("which, max_fraction", [("cornell", 0.5), ("spot", 0.15)])
def test_adaptive_close_to_ssaa(which, max_fraction, all_figures):
    f = all_figures[which]
    a, s = f["adaptive"], f["ssaa"]
    assert a["psnr"] >= s["psnr"] - 1.0, (a, s)
    assert a["ssim"] >= s["ssim"] - 0.002, (a, s)
    assert a["flip"] <= s["flip"] + 0.005, (a, s)
    assert a["shaded_fraction"] <= max_fraction, a
    assert a["psnr"] >= f["single"]["psnr"] + 5.0, (a, f["single"])
    assert a["psnr"] >= f["fxaa"]["psnr"] + 5.0, (a, f["fxaa"])
    assert f["single"]["psnr"] < f["msaa"]["psnr"] < s["psnr"] + 0.5, f


def test_padding_keeps_each_face(scenes, cornell):
    """one_shape: one shape for both scenes; every real face keeps its vertices, uv, material and
    texture; padded faces are degenerate (host-side check, no compile)."""
    (c, _), (s, _) = scenes["cornell"], scenes["spot"]
    assert len(c.vertices) == len(s.vertices) and len(c.faces) == len(s.faces)
    assert len(c.materials) == len(s.materials)
    assert [t.shape for t in c.textures()] == [t.shape for t in s.textures()]
    for padded, scene in ((c, cornell), (s, spot_scene())):
        n = len(scene.faces)
        np.testing.assert_array_equal(padded.vertices[padded.faces[:n]], scene.vertices[scene.faces])
        np.testing.assert_array_equal(padded.uv[padded.faces[:n]], scene.uv[scene.faces])
        assert all(np.all(f == f[0]) for f in padded.faces[n:])
        own, table = padded.face_material[:n], padded.material_table()
        for m_new, m_old in set(zip(own.tolist(), scene.face_material.tolist())):
            a, b = padded.materials[m_new], scene.materials[m_old]
            assert (a.diffuse.tolist(), a.specular.tolist(), a.shininess, a.emission.tolist()) == (
                b.diffuse.tolist(), b.specular.tolist(), b.shininess, b.emission.tolist())
            if b.texture is not None:
                assert padded.textures()[table["texture_id"][m_new]] is a.texture
                np.testing.assert_array_equal(a.texture, b.texture)


@pytest.mark.slow
def test_padding_changes_no_image(scenes, cornell):
    """The padded scenes render what the scenes themselves do: every G-buffer field bit-equal, every
    method's image within 1e-6 (other compiled programs: the lookup filters one more texture; at
    96x72 on 2026-12-25 the largest difference was 2.4e-7, Cornell's msaa). Slow: it compiles every
    stage for the unpadded shapes too, which is what the padding saves."""
    originals = {"cornell": cornell, "spot": spot_scene()}
    cap = common_capacity([sc for sc, _ in scenes.values()])
    for name, (padded, lights) in scenes.items():
        scene = originals[name]
        for spp, pattern in GBUFFERS:
            a, b = gbuffer(scene, spp=spp, pattern=pattern), gbuffer(padded, spp=spp, pattern=pattern, min_capacity=cap)
            for field in ("tri_id", "depth", "position", "normal", "uv", "duv_dx", "duv_dy"):
                np.testing.assert_array_equal(np.asarray(getattr(b, field)), np.asarray(getattr(a, field)),
                                              err_msg=f"{name} {spp} spp {field}")
            methods = {64: ("ssaa",), 16: ("ssaa", "adaptive", "msaa"), 1: ("single", "fxaa")}[spp]
            for method in methods:
                want, _ = render(scene, lights=lights, g=a, method=method)
                got, _ = render(padded, lights=lights, g=b, method=method)
                np.testing.assert_allclose(got, want, atol=1e-6, rtol=0, err_msg=f"{name} {method} {spp} spp")
