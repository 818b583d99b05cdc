"""Demo part: the Cornell box (checker floor, glossy blocks, 16 lights) with every anti-aliasing
method at 160x120, 16 spp, against a 64-spp SSAA reference."""

from __future__ import annotations

from pathlib import Path

ORDER = 50
SIZE = (160, 120)


def run(out: Path) -> list[dict]:
    from tqdm import tqdm

    from jaxrtg.aa import METHODS, light_grid, render
    from jaxrtg.aa.figures import comparison_strip
    from jaxrtg.image import flip, psnr, ssim, to_display, write
    from jaxrtg.scene import cornell_box

    folder = out / "aa"
    folder.mkdir(parents=True, exist_ok=True)
    scene = cornell_box(floor_texture="checker", specular_blocks=True, width=SIZE[0], height=SIZE[1])
    lights = light_grid(scene, 16, spread=0.6)
    truth, _ = render(scene, lights=lights, spp=64, method="ssaa")
    ref = to_display(truth)
    write(folder / "reference_ssaa64.png", ref)
    rows, images, heat = [], {}, {}
    for method in tqdm(METHODS, desc="aa methods", leave=False):
        img, stats = render(scene, lights=lights, spp=16, method=method)
        images[method], heat[method] = img, stats.shaded_per_pixel
        disp = to_display(img)
        write(folder / f"cornell_{method}.png", disp)
        write(folder / f"cornell_{method}.exr", img)
        rows.append({"what": f"Cornell box, {method}, 16 spp", "file": str(folder / f"cornell_{method}.png"),
                     "PSNR dB": f"{psnr(ref, disp):.2f}", "SSIM": f"{ssim(ref, disp):.4f}",
                     "FLIP": f"{flip(ref, disp):.4f}", "shaded %": f"{100 * stats.shaded_fraction:.1f}"})
    strip = comparison_strip(images, truth, heat, spp=16, scale=2)
    write(folder / "cornell_strip.png", strip)
    rows.append({"what": "strip: renders / error maps (0..0.1) / shaded samples per pixel (0..16)",
                 "file": str(folder / "cornell_strip.png")})
    return rows
