"""Adaptive supersampling vs SSAA, single sample, MSAA-style and FXAA: quality, shaded samples, stage times.

One run (``python benchmarks/aa.py``; ``--quick`` for a small smoke run):

- scenes: the built-in Cornell box (checker floor, glossy blocks) and the textured Spot
  (``../shared/data/scenes/textured/spot``), lights from ``jaxrtg.aa.light_grid``;
- 16 spp (rotated grid) at 640x480 and 1280x720;
- quality (PSNR, SSIM, FLIP on display-encoded images) against a 64-spp SSAA ground truth of the
  same size, with 64 lights (the ground truth depends on the lights);
- light counts (the shading-cost knob): Cornell box 8, 64, 256 at 640x480; Spot 64 at 640x480;
  both 64 at 1280x720 (a sparse grid so the run stays within minutes);
- times per stage from ``RenderStats.timings``: medians of ``--repeat`` (default 3) calls after a
  first, compiling call (its extra time is reported as "compile").

Writes benchmarks/results/aa.md/.json, aa_strip_*.png (crops per method, error maps, heat maps)
and aa_shading.png (shading time vs lights).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.harness import RESULTS, SHARED_DATA, Report, progress  # noqa: E402

METHODS = ("ssaa", "adaptive", "msaa", "single", "fxaa")
COLUMNS = ["scene", "size", "lights", "method", "shaded %", "shaded/px", "PSNR dB", "SSIM", "FLIP",
           "raster s", "classify s", "schedule s", "shade s", "resolve s", "post s", "total s", "compile s"]


def scenes(width, height):
    from jaxrtg.aa import light_grid
    from jaxrtg.scene import cornell_box, load

    cornell = cornell_box(floor_texture="checker", specular_blocks=True, width=width, height=height)
    d = SHARED_DATA / "scenes" / "textured" / "spot"
    spot = load(d / "spot_triangulated.obj", texture=d / "spot_texture.png", width=width, height=height)
    return {"cornell": (cornell, lambda n: light_grid(cornell, n, spread=0.6)),
            "spot": (spot, lambda n: light_grid(spot, n, height=1.6, spread=1.5))}


def run_method(scene, lights, method, repeat):
    """(image, stats with per-stage medians, median total seconds, compile seconds).

    The first call compiles; then ``repeat`` timed calls, each stage's time the median over them."""
    import dataclasses
    import statistics

    from jaxrtg.aa import render

    t0 = time.perf_counter()
    render(scene, lights=lights, spp=16, method=method)
    first = time.perf_counter() - t0
    totals, runs = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        img, stats = render(scene, lights=lights, spp=16, method=method)
        totals.append(time.perf_counter() - t0)
        runs.append(stats.timings)
    medians = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
    total = statistics.median(totals)
    return img, dataclasses.replace(stats, timings=medians), total, max(0.0, first - total)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes and few lights (smoke run)")
    ap.add_argument("--repeat", type=int, default=3, help="timed calls per configuration (medians)")
    args = ap.parse_args(argv)

    from jaxrtg.aa import render
    from jaxrtg.aa.figures import comparison_strip
    from jaxrtg.image import flip, psnr, ssim, to_display, write

    if args.quick:
        plan = [((160, 120), "cornell", (8, 64), True), ((160, 120), "spot", (64,), True)]
    else:
        plan = [((640, 480), "cornell", (8, 64, 256), True), ((640, 480), "spot", (64,), True),
                ((1280, 720), "cornell", (64,), True), ((1280, 720), "spot", (64,), True)]
    report = Report("aa" if not args.quick else "aa_quick",
                    "Adaptive supersampling vs SSAA / single / MSAA / FXAA (16 spp)", COLUMNS)
    strips, shading = [], {}
    for (w, h), name, light_counts, quality in progress(plan, "configs"):
        scene, make_lights = scenes(w, h)[name]
        for n in light_counts:
            lights = make_lights(n)
            truth = None
            if quality and n == 64:
                t0 = time.perf_counter()
                truth, _ = render(scene, lights=lights, spp=64, method="ssaa")
                report.note(f"{name} {w}x{h}: 64-spp SSAA ground truth with 64 lights took "
                            f"{time.perf_counter() - t0:.1f} s (compile included)")
                ref = to_display(truth)
            images, heat = {}, {}
            for method in METHODS:
                img, stats, total, compile_s = run_method(scene, lights, method, args.repeat)
                images[method], heat[method] = img, stats.shaded_per_pixel
                row = {"scene": name, "size": f"{w}x{h}", "lights": n, "method": method,
                       "shaded %": 100 * stats.shaded_fraction, "shaded/px": stats.shaded_samples / (w * h),
                       "PSNR dB": "", "SSIM": "", "FLIP": "", "total s": total, "compile s": compile_s}
                for stage in ("raster", "classify", "schedule", "shade", "resolve", "post"):
                    row[f"{stage} s"] = stats.timings.get(stage, "")
                if truth is not None:
                    test = to_display(img)
                    row.update({"PSNR dB": psnr(ref, test), "SSIM": ssim(ref, test), "FLIP": flip(ref, test)})
                report.add(**row)
                shading.setdefault((name, f"{w}x{h}"), {}).setdefault(method, {})[n] = stats.timings["shade"]
            if truth is not None:
                hh, ww = truth.shape[:2]
                # Cornell: floor checker, short block and wall edges; Spot: head and texture.
                crop = (hh * 9 // 16, hh * 13 // 16, ww * 7 // 16, ww * 12 // 16) if name == "cornell" else \
                       (hh // 4, hh // 4 + hh // 3, ww // 3, ww // 3 + ww // 3)
                strip = comparison_strip(images, truth, heat, spp=16, crop=crop, scale=2)
                path = RESULTS / f"{report.name}_strip_{name}.png"
                RESULTS.mkdir(parents=True, exist_ok=True)
                write(path, strip)
                strips.append(path)
    _targets(report)
    report.note("Strips (aa_strip_*.png): columns " + ", ".join(METHODS) + "; rows: crop of the render, "
                "error map vs the 64-spp ground truth (mean abs. display error, 0..0.1), shaded samples "
                "per pixel (0..16).")
    report.note("Quality is measured against 64-spp SSAA renders of the same size with 64 lights (the "
                "8- and 256-light rows report shaded fractions and times only). Times: per-stage medians of "
                f"{args.repeat} calls of render() after a compiling first call, on a 2-core CPU; 'compile' is "
                "the first call's extra time over the median.")
    report.note("Cut from the full 8..256 x scenes x sizes grid to keep the run within minutes: lights 8 and "
                "256 only on the Cornell box at 640x480; Spot and 1280x720 at 64 lights.")
    fig = _plot(shading)
    report.write(plots=[("shading", fig)] if fig is not None else None)
    return 0


def _targets(report):
    """Notes checking the issue's targets on the rows just measured."""
    rows = report.rows
    for (scene, size, n) in sorted({(r["scene"], r["size"], r["lights"]) for r in rows}):
        by = {r["method"]: r for r in rows if (r["scene"], r["size"], r["lights"]) == (scene, size, n)}
        a, s = by["adaptive"], by["ssaa"]
        ratio = s["shade s"] / max(a["shade s"], 1e-9)
        text = f"{scene} {size}, {n} lights: adaptive shades {a['shaded %']:.1f} % of samples; shading time " \
               f"{ratio:.1f}x lower than SSAA"
        if a["PSNR dB"] != "":
            text += (f"; PSNR {a['PSNR dB']:.2f} vs SSAA {s['PSNR dB']:.2f} dB (gap {s['PSNR dB'] - a['PSNR dB']:.2f}), "
                     f"FLIP gap {a['FLIP'] - s['FLIP']:.4f}, +{a['PSNR dB'] - by['single']['PSNR dB']:.1f} dB over "
                     f"single, +{a['PSNR dB'] - by['fxaa']['PSNR dB']:.1f} dB over FXAA")
        report.note(text)


def _plot(shading):
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    fig, ax = plt.subplots(figsize=(6, 4))
    for (scene, size), per_method in shading.items():
        for method, pts in per_method.items():
            if len(pts) > 1:
                xs = sorted(pts)
                ax.plot(xs, [pts[x] for x in xs], marker="o", label=f"{scene} {size} {method}")
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xlabel("lights")
    ax.set_ylabel("shade stage (s)")
    ax.set_title("Shading time vs number of lights (16 spp)")
    ax.legend(fontsize=7)
    return fig


if __name__ == "__main__":
    raise SystemExit(main())
