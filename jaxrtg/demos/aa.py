"""Demo part: the Cornell box (checker floor, glossy blocks, 16 lights) with every anti-aliasing
method at 640x480, 16 spp, against a 64-spp SSAA reference: full renders, and a labelled strip of
crops (render, error map, shaded samples per pixel) enlarged so that single pixels show."""

from __future__ import annotations

from pathlib import Path

ORDER = 50
SIZE = (640, 480)
#: The strip's window (y0, y1, x0, x1): floor checker, the short block and a wall edge; x2 nearest.
CROP = (270, 390, 280, 440)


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
    steps = tqdm(total=len(METHODS) + 1, desc="aa demo (64-spp reference, then each method)", leave=False)
    truth, _ = render(scene, lights=lights, spp=64, method="ssaa")
    steps.update()
    ref = to_display(truth)
    write(folder / "reference_ssaa64.png", ref)
    rows, images, heat, notes = [], {}, {}, {}
    for method in METHODS:
        img, stats = render(scene, lights=lights, spp=16, method=method)
        steps.update()
        images[method], heat[method] = img, stats.shaded_per_pixel
        disp = to_display(img)
        write(folder / f"cornell_{method}.png", disp)
        write(folder / f"cornell_{method}.exr", img)
        notes[method] = f"{psnr(ref, disp):.1f} dB"
        rows.append({"what": f"Cornell box, {method}, 16 spp", "file": str(folder / f"cornell_{method}.png"),
                     "PSNR dB": f"{psnr(ref, disp):.2f}", "SSIM": f"{ssim(ref, disp):.4f}",
                     "FLIP": f"{flip(ref, disp):.4f}", "shaded %": f"{100 * stats.shaded_fraction:.1f}"})
    steps.close()
    strip = comparison_strip(images, truth, heat, spp=16, crop=CROP, scale=2, notes=notes,
                             title=f"Cornell box {SIZE[0]}x{SIZE[1]}, 16 spp, 16 lights: crop x{2}, "
                                   "PSNR against 64-spp SSAA")
    write(folder / "cornell_strip.png", strip)
    rows.append({"what": "labelled strip: columns = methods (PSNR); rows = render crop, error map (0..0.1), "
                         "shaded samples per pixel (0..16)", "file": str(folder / "cornell_strip.png")})
    return rows
