"""``jaxrtg aa``: render a scene with one anti-aliasing method; write the image, an error map
against an SSAA reference and a heat map of shaded samples per pixel."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


def _count(minimum: int):
    """argparse type: an integer >= ``minimum``."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        return value
    return parse


def register(sub) -> None:
    p = sub.add_parser("aa", help="render with an anti-aliasing method (ssaa, single, msaa, fxaa, adaptive)",
                       description="Render a scene file (OBJ+MTL) or the built-in Cornell box with one "
                                   "anti-aliasing method. Writes <out>/<name>_<method>.exr and .png (the "
                                   "image), <name>_<method>_heat.png (shaded samples per pixel, 0..spp), "
                                   "<name>_<method>_error.png (error against an SSAA reference, 0..0.1) and "
                                   "<name>_<method>.json (shaded fraction, per-stage seconds, cluster "
                                   "histogram, PSNR/SSIM/FLIP against the reference). Each render stage "
                                   "writes one line to stderr as it runs, ended with its seconds (a first "
                                   "call compiles every stage).")
    p.add_argument("scene", nargs="?", default="cornell",
                   help="an .obj file, or 'cornell' (built-in box with a checker floor; default)")
    p.add_argument("--texture", default=None, help="texture bound to untextured materials (e.g. Spot's PNG)")
    p.add_argument("--method", default="adaptive", choices=["ssaa", "single", "msaa", "fxaa", "adaptive"],
                   help="anti-aliasing method (see docs/antialiasing.md)")
    p.add_argument("--spp", type=_count(1), default=16, help="samples per pixel")
    p.add_argument("--pattern", default="rotated", choices=["rotated", "grid", "halton"],
                   help="sample pattern of the supersampled G-buffer")
    p.add_argument("--model", default="blinn_phong", choices=["blinn_phong", "ggx"], help="shading model")
    p.add_argument("--lights", type=_count(0), default=0,
                   help="use a grid of N point lights (jaxrtg.aa.light_grid) instead of the scene's own "
                        "(0: the scene's own, 16 for a scene without lights; default 0)")
    p.add_argument("--width", type=_count(1), default=320, help="image width in pixels")
    p.add_argument("--height", type=_count(1), default=240, help="image height in pixels")
    p.add_argument("--reference-spp", type=_count(0), default=64,
                   help="spp of the SSAA reference for the error map (0: no reference)")
    p.add_argument("--exposure", type=float, default=1.0, help="display exposure for the PNG")
    p.add_argument("--out", default="out/aa", help="output folder (created if missing)")
    for name in ("depth_tol", "normal_tol_deg", "specular_tol", "texture_tol", "light_tol"):
        p.add_argument(f"--{name.replace('_', '-')}", dest=name, type=float, default=None,
                       help=f"classifier threshold {name} (default: jaxrtg.aa.DEFAULTS)")
    p.set_defaults(func=run)


def load_scene(spec: str, *, texture=None, width: int, height: int):
    """The built-in Cornell box (``"cornell"``) or an OBJ scene file, at the given image size."""
    from jaxrtg.errors import InputError
    from jaxrtg.scene import cornell_box, load

    if spec == "cornell":
        return cornell_box(floor_texture="checker", specular_blocks=True, width=width, height=height)
    if not spec.lower().endswith(".obj"):
        raise InputError(f"scene must be 'cornell' or an .obj file, got {spec!r}")
    return load(spec, texture=texture, width=width, height=height)


def scene_lights(scene, count: int):
    """The scene's own lights, a grid of ``count`` lights, or (for a scene without lights) 16."""
    from jaxrtg.aa import light_grid

    if count <= 0 and scene.lights:
        return None
    inside = scene.name == "cornell_box"
    return light_grid(scene, count if count > 0 else 16, height=0.8 if inside else 1.6,
                      spread=0.6 if inside else 1.5)


def _output_folder(path: str) -> Path:
    """The output folder, created; InputError naming it when it cannot be made or written to."""
    from jaxrtg.errors import InputError

    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".jaxrtg_write_test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise InputError(f"cannot write to the output folder {str(out)!r}: {e.strerror or e}") from None
    return out


class StageLog:
    """``render(progress=...)`` for the command line: one stderr line per stage, ``<what>: <stage> ...``
    written as the stage starts (so a long first call, which compiles every stage, shows what
    runs) and ended with the stage's seconds when the next one starts or :meth:`done` is called."""

    def __init__(self, what: str, stream=None):
        self.what, self.stream = what, stream if stream is not None else sys.stderr
        self.stage, self.t0 = None, 0.0

    def _end(self) -> None:
        if self.stage is not None:
            print(f" {time.perf_counter() - self.t0:.2f} s", file=self.stream, flush=True)
            self.stage = None

    def __call__(self, stage: str) -> None:
        self._end()
        self.stage, self.t0 = stage, time.perf_counter()
        print(f"{self.what}: {stage} ...", end="", file=self.stream, flush=True)

    def done(self) -> None:
        self._end()


def run(args) -> int:
    from jaxrtg.aa import render
    from jaxrtg.image import colormap, error_map, flip, psnr, ssim, to_display, write

    out = _output_folder(args.out)  # before any work: a bad folder fails in a second, not after the render
    scene = load_scene(args.scene, texture=args.texture, width=args.width, height=args.height)
    lights = scene_lights(scene, args.lights)
    thresholds = {k: getattr(args, k) for k in ("depth_tol", "normal_tol_deg", "specular_tol", "texture_tol",
                                                "light_tol") if getattr(args, k) is not None}
    log = StageLog(f"{args.method} {args.spp} spp")
    try:
        img, stats = render(scene, lights=lights, spp=args.spp, method=args.method, pattern=args.pattern,
                            model=args.model, progress=log, **thresholds)
    finally:
        log.done()
    base = out / f"{Path(args.scene).stem}_{args.method}"
    write(base.with_suffix(".exr"), img)
    write(base.with_suffix(".png"), to_display(img, exposure=args.exposure))
    write(Path(f"{base}_heat.png"), colormap(stats.shaded_per_pixel, vmin=0, vmax=args.spp))
    summary = {"scene": args.scene, "method": args.method, "spp": args.spp, "width": args.width,
               "height": args.height, "shaded_samples": stats.shaded_samples,
               "shaded_fraction": stats.shaded_fraction,
               "shaded_per_pixel": stats.shaded_samples / (args.width * args.height),
               "timings_s": stats.timings, "cluster_histogram": stats.cluster_histogram.tolist()}
    if args.reference_spp > 0:
        log = StageLog(f"reference ssaa {args.reference_spp} spp")
        try:
            ref, _ = render(scene, lights=lights, spp=args.reference_spp, method="ssaa", model=args.model,
                            progress=log)
        finally:
            log.done()
        a, b = to_display(ref, exposure=args.exposure), to_display(img, exposure=args.exposure)
        write(Path(f"{base}_error.png"), error_map(a, b, vmax=0.1))
        summary.update(reference_spp=args.reference_spp, psnr=psnr(a, b), ssim=ssim(a, b), flip=flip(a, b))
    Path(f"{base}.json").write_text(json.dumps(summary, indent=1, default=float))
    for k, v in summary.items():
        print(f"{k:18s} {v}")
    print(f"wrote {base}.exr/.png, {base}_heat.png" + (f", {base}_error.png" if args.reference_spp > 0 else ""))
    return 0
