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

import pytest

from jaxrtg.aa import light_grid, render
from jaxrtg.image import flip, psnr, ssim, to_display
from jaxrtg.scene import load
from tests.aa.conftest import QUALITY
from tests.conftest import shared_path

METHODS = ("ssaa", "adaptive", "msaa", "single", "fxaa")


def spot_scene():
    d = shared_path("scenes", "textured", "spot")
    return load(d / "spot_triangulated.obj", texture=d / "spot_texture.png", width=QUALITY[0], height=QUALITY[1])


def figures(scene, lights):
    truth, _ = render(scene, lights=lights, spp=64, method="ssaa")
    ref = to_display(truth)
    out = {}
    for method in METHODS:
        img, stats = render(scene, lights=lights, spp=16, method=method)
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
def cornell_figures(cornell):
    return figures(cornell, light_grid(cornell, 8, spread=0.6))


@pytest.fixture(scope="module")
def spot_figures():
    scene = spot_scene()
    return figures(scene, light_grid(scene, 8, height=1.6, spread=1.5))


@pytest.mark.parametrize("which, max_fraction", [("cornell", 0.5), ("spot", 0.15)])
def test_adaptive_close_to_ssaa(which, max_fraction, request):
    f = request.getfixturevalue(f"{which}_figures")
    a, s = f["adaptive"], f["ssaa"]
    assert a["psnr"] >= s["psnr"] - 1.0, (a, s)
    assert a["ssim"] >= s["ssim"] - 0.002, (a, s)
    assert a["flip"] <= s["flip"] + 0.005, (a, s)
    assert a["shaded_fraction"] <= max_fraction, a
    assert a["psnr"] >= f["single"]["psnr"] + 5.0, (a, f["single"])
    assert a["psnr"] >= f["fxaa"]["psnr"] + 5.0, (a, f["fxaa"])
    assert f["single"]["psnr"] < f["msaa"]["psnr"] < s["psnr"] + 0.5, f
