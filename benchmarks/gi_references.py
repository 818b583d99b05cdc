"""Mitsuba 3 references for the GI tests: the GI Cornell box, path traced, committed as EXRs.

Renders ``jaxrtg.gi.gi_cornell_box()`` (the point light at (278, 400, 279.5), no lamp quad) with
Mitsuba's ``path`` integrator, a box pixel filter and diffuse BSDFs, at 64^2 and 128^2:

- ``direct``: ``max_depth=2`` (camera ray + one shadow ray: direct light only);
- ``bounce1``: ``max_depth=3`` minus ``max_depth=2`` with the same seed. The path tracer draws
  the same numbers for the first vertex in both runs, so the subtraction is exact and adds no
  noise (checked: the two direct parts agree to float rounding);

two seeds each, ``--spp`` samples per pixel (default 4096). It writes
``benchmarks/references/gi/cornell_{W}_{kind}_seed{s}.exr`` (RGB float32 linear radiance) and
``benchmarks/references/gi/references.json`` (spp, seeds, variant, wall time, and the measured
seed-to-seed noise: relative difference of the image means and RMS of 8x8-block means
relative to the image mean, per kind and size, divided by sqrt(2) to give one render's noise).

Tests read the committed files: ``make test`` needs no Mitsuba. To re-render (needs the
``references`` extra, and Debian's ``libllvm19`` for the fast ``llvm_ad_rgb`` variant; without
it ``--variant scalar_rgb`` works, 2-3x slower), under the team lock:

    flock /work/locks/heavy -c '.venv/bin/python benchmarks/gi_references.py'
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent / "references" / "gi"


def mitsuba_scene(mi, scene, width: int, height: int, max_depth: int, folder: Path) -> dict:
    """A Mitsuba scene dict equivalent to a diffuse jaxrtg ``Scene`` lit by point lights, seen
    through its default camera (one OBJ per material, flat face normals, one-sided diffuse)."""
    cam = scene.camera
    eye = np.asarray(cam.eye, np.float64)
    fwd = np.asarray(cam.forward, np.float64)
    up = np.asarray(cam.up, np.float64)
    fov = float(np.degrees(2 * np.arctan(float(cam.tan_half_fov))))
    d = {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": max_depth},
        "sensor": {
            "type": "perspective", "fov": fov, "fov_axis": "y",
            "near_clip": float(cam.near), "far_clip": float(cam.far),
            "to_world": mi.ScalarTransform4f().look_at(origin=eye.tolist(),
                                                       target=(eye + fwd).tolist(),
                                                       up=up.tolist()),
            "film": {"type": "hdrfilm", "width": width, "height": height,
                     "rfilter": {"type": "box"}, "pixel_format": "rgb",
                     "component_format": "float32"},
            "sampler": {"type": "independent"},
        },
    }
    for i, light in enumerate(scene.lights):
        d[f"light{i}"] = {"type": "point", "position": np.asarray(light.position).tolist(),
                          "intensity": {"type": "rgb",
                                        "value": (light.intensity * light.color).tolist()}}
    for m, mat in enumerate(scene.materials):
        faces = scene.faces[scene.face_material == m]
        if not len(faces):
            continue
        path = folder / f"material{m}.obj"
        corners = scene.vertices[faces.reshape(-1)]
        lines = [f"v {float(x)!r} {float(y)!r} {float(z)!r}" for x, y, z in corners]
        lines += [f"f {3 * k + 1} {3 * k + 2} {3 * k + 3}" for k in range(len(faces))]
        path.write_text("\n".join(lines) + "\n")
        d[f"mesh{m}"] = {"type": "obj", "filename": str(path), "face_normals": True,
                         "bsdf": {"type": "diffuse",
                                  "reflectance": {"type": "rgb",
                                                  "value": np.asarray(mat.diffuse).tolist()}}}
    return d


def render(mi, scene, size: int, max_depth: int, spp: int, seed: int, folder: Path) -> np.ndarray:
    s = mi.load_dict(mitsuba_scene(mi, scene, size, size, max_depth, folder))
    img = mi.render(s, spp=spp, seed=seed)
    return np.asarray(img, np.float32)[..., :3]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spp", type=int, default=4096)
    ap.add_argument("--sizes", type=int, nargs="+", default=[64, 128])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--variant", default="llvm_ad_rgb")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)

    import mitsuba as mi

    from jaxrtg.gi import block_rms, gi_cornell_box
    from jaxrtg.image import write

    mi.set_variant(args.variant)
    args.out.mkdir(parents=True, exist_ok=True)
    meta = {"renderer": f"mitsuba {mi.__version__} {args.variant}, path integrator, box filter, "
                        "independent sampler", "spp": args.spp, "seeds": args.seeds,
            "scene": "jaxrtg.gi.gi_cornell_box()", "images": {}, "noise": {}, "seconds": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for size in args.sizes:
            scene = gi_cornell_box(width=size, height=size)
            imgs = {"direct": [], "bounce1": []}
            for seed in args.seeds:
                t0 = time.perf_counter()
                d2 = render(mi, scene, size, 2, args.spp, seed, Path(tmp))
                d3 = render(mi, scene, size, 3, args.spp, seed, Path(tmp))
                meta["seconds"][f"{size}_seed{seed}"] = round(time.perf_counter() - t0, 1)
                imgs["direct"].append(d2)
                imgs["bounce1"].append(d3 - d2)
                for kind, img in (("direct", d2), ("bounce1", d3 - d2)):
                    name = f"cornell_{size}_{kind}_seed{seed}.exr"
                    write(args.out / name, img)
                    meta["images"][name] = {"mean": img.reshape(-1, 3).mean(0).tolist()}
                print(f"{size}^2 seed {seed}: {meta['seconds'][f'{size}_seed{seed}']} s",
                      flush=True)
            for kind, (a, b) in imgs.items():
                if len(imgs[kind]) < 2:
                    continue
                ma, mb = a.reshape(-1, 3).mean(0), b.reshape(-1, 3).mean(0)
                meta["noise"][f"{size}_{kind}"] = {
                    "mean_rel_per_channel": (np.abs(ma - mb) / (ma + mb) * 2 / np.sqrt(2)).tolist(),
                    "block8_rms_rel": block_rms(a, b) / np.sqrt(2),
                    "pixel_rms_rel": float(np.sqrt(np.mean((a - b) ** 2)) / np.mean(b)
                                           / np.sqrt(2)),
                }
    (args.out / "references.json").write_text(json.dumps(meta, indent=1) + "\n")
    print(json.dumps(meta["noise"], indent=1))


if __name__ == "__main__":
    main()
