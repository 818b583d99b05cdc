"""``jaxrtg gi``: instant radiosity of the GI Cornell box (or a scene file) with ISMs or exact
visibility; writes direct / indirect / image (EXR and PNG) and stats.json."""

from __future__ import annotations


def _size(text: str) -> tuple[int, int]:
    import argparse

    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must be WxH (e.g. 128x128), got {text!r}") from None
    if w < 1 or h < 1:
        raise argparse.ArgumentTypeError(f"size must be positive, got {text!r}")
    return w, h


def register(sub) -> None:
    p = sub.add_parser("gi", help="instant radiosity with imperfect shadow maps (jaxrtg.gi)")
    p.add_argument("scene", nargs="?", default="cornell",
                   help="OBJ scene with point lights (jaxrtg.scene.load) or 'cornell' (the GI "
                        "Cornell box, default)")
    p.add_argument("--vpls", type=int, default=1024, help="VPLs (default 1024)")
    p.add_argument("--visibility", choices=("ism", "exact"), default="ism")
    p.add_argument("--size", type=_size, default=(128, 128), help="WxH (default 128x128)")
    p.add_argument("--ism-resolution", type=int, default=32)
    p.add_argument("--points", choices=("cut", "uniform"), default="cut")
    p.add_argument("--tau", type=float, default=1.0)
    p.add_argument("--surfels", type=int, default=1 << 18)
    p.add_argument("--spp", type=int, default=1)
    p.add_argument("--frames", type=int, default=1,
                   help="dynamic frames: the light moves 2 mm down per frame (lod.update)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="out/gi", help="output folder (default out/gi)")
    p.set_defaults(func=run)


def run(args) -> int:
    import dataclasses
    import json
    from pathlib import Path

    import numpy as np
    from tqdm import tqdm

    import jaxrtg.gi as gi
    from jaxrtg.image import to_display, write
    from jaxrtg.scene import load

    w, h = args.size
    if args.scene == "cornell":
        scene = gi.gi_cornell_box(width=w, height=h)
    else:
        scene = load(args.scene)
        scene = scene.replace(camera=dataclasses.replace(scene.camera, width=w, height=h))
    renderer = gi.Renderer(vpls=args.vpls, visibility=args.visibility,
                           ism_resolution=args.ism_resolution, points=args.points, tau=args.tau,
                           surfels=args.surfels, spp=args.spp, seed=args.seed)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    state, frames = None, []
    bar = tqdm(total=args.frames, desc="gi", unit="frame")
    for f in range(args.frames):
        light = scene.lights[0]
        moved = scene.replace(lights=(type(light)(light.position - [0.0, 2.0 * f, 0.0],
                                                  light.color, light.intensity),)
                              + scene.lights[1:])
        result, state = renderer.frame(moved, state=state,
                                       progress=lambda stage: bar.set_postfix_str(stage))
        bar.update(1)
        frames.append(result.stats)
    bar.close()
    for name in ("direct", "indirect", "image"):
        img = getattr(result, name)
        write(out / f"{name}.exr", img)
        write(out / f"{name}.png", to_display(img))
    stats = [{k: v for k, v in s.items()} for s in frames]
    (out / "stats.json").write_text(json.dumps(stats, indent=1, default=float) + "\n")
    last = frames[-1]
    print(f"{args.frames} frame(s) of {scene.name}, {w}x{h}, {args.vpls} VPLs, "
          f"visibility={args.visibility}; last frame {sum(last['ms'].values()):.0f} ms:")
    print("  " + ", ".join(f"{k} {v:.1f}" for k, v in last["ms"].items()))
    print(f"  mean radiance direct {np.mean(result.direct):.4g}, indirect "
          f"{np.mean(result.indirect):.4g}; wrote {out}/image.png")
    return 0
