"""Demo part: rasterize built-in geometry and write n.l-shaded PNGs.

- a triangulated torus (smooth normals interpolated per sample), 640x360, 16 rotated-grid
  samples per pixel, resolved by a box filter;
- the Cornell box's deferred G-buffer (:func:`jaxrtg.raster.gbuffer`), shaded with its point
  light: albedo * max(n.l, 0) / d^2, plus the lamp's emission.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

ORDER = 20


def _resolve(samples):
    return np.asarray(samples).mean(axis=2)  # (H, W, S, C) -> (H, W, C): box filter


def _titled(img, title: str, draw_text) -> np.ndarray:
    """The image under a white title bar naming what it shows (one line per ``\\n``)."""
    lines = title.split("\n")
    bar = np.ones((8 + 18 * len(lines), img.shape[1], 3), np.float32)
    for k, line in enumerate(lines):
        bar = draw_text(bar, 6, 18 * (k + 1), line, size=14)
    return np.concatenate([bar, np.asarray(img, np.float32)], axis=0)


def run(out: Path) -> list[dict]:
    from tqdm import tqdm

    import jaxrtg
    from jaxrtg.aa.figures import draw_text
    from jaxrtg.image import to_display, write
    from jaxrtg.raster import gbuffer, interpolate, rasterize
    from jaxrtg.scene import Camera, cornell_box

    out = Path(out)
    rows = []
    steps = tqdm(total=2, desc="raster demo", leave=False)
    # Torus: smooth normals from the tube's centre circle, two directional lights.
    m = jaxrtg.mesh.torus(64, 32, quads=False)
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    ring = v * [1.0, 1.0, 0.0]
    ring /= np.linalg.norm(ring, axis=1, keepdims=True)
    normals = v - ring
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    cam = Camera.look_at([0.4, -3.0, 2.1], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 45.0, 640, 360)
    t0 = time.perf_counter()
    g = rasterize(v, f, cam, spp=16, pattern="rotated")
    n = np.array(interpolate(g, f, normals))
    t_raster = time.perf_counter() - t0
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    key = np.array([0.5, -0.6, 0.8]) / np.linalg.norm([0.5, -0.6, 0.8])
    fill = np.array([-0.7, -0.2, 0.3]) / np.linalg.norm([-0.7, -0.2, 0.3])
    hit = (np.asarray(g.tri_id) >= 0)[..., None]
    shade = (np.array([0.9, 0.55, 0.3]) * np.clip(n @ key, 0, None)[..., None]
             + np.array([0.15, 0.25, 0.45]) * np.clip(n @ fill, 0, None)[..., None])
    img = _resolve(np.where(hit, shade, np.array([0.02, 0.02, 0.03])))
    path = out / "raster_torus.png"
    write(path, _titled(to_display(img), f"jaxrtg.raster.rasterize: torus, {len(f)} triangles, 640x360,\n"
                        "16 rotated-grid samples/px, n.l shading (2 directional lights)", draw_text))
    rows.append({"what": f"torus, {len(f)} triangles, 640x360x16 rotated-grid samples, n.l shading "
                         f"(rasterize + interpolate {t_raster:.2f} s incl. compile)", "file": str(path)})
    steps.update()
    # Cornell box: deferred G-buffer and its point light.
    scene = cornell_box(width=320, height=320)
    t0 = time.perf_counter()
    gb = gbuffer(scene, spp=16)
    t_gbuf = time.perf_counter() - t0
    table = scene.material_table()
    mat = np.asarray(gb.material_id)
    hit = mat >= 0
    albedo = np.where(hit[..., None], table["diffuse"][np.maximum(mat, 0)], 0.0)
    emission = np.where(hit[..., None], table["emission"][np.maximum(mat, 0)], 0.0)
    light = scene.lights[0]
    to_light = np.asarray(light.position, np.float64) - np.asarray(gb.position, np.float64)
    d2 = np.maximum(np.sum(to_light**2, axis=-1, keepdims=True), 1e-6)
    cos = np.clip(np.sum(np.asarray(gb.normal) * to_light, axis=-1, keepdims=True) / np.sqrt(d2), 0, None)
    radiance = albedo / np.pi * np.asarray(light.color) * light.intensity * cos / d2 + emission
    img = _resolve(np.where(hit[..., None], radiance, 0.0))
    path = out / "raster_cornell_box.png"
    write(path, _titled(to_display(img, exposure=0.6), "jaxrtg.raster.gbuffer: Cornell box,\n"
                        "320x320, 16 spp; albedo n.l/d^2 + emission", draw_text))
    rows.append({"what": f"Cornell box deferred G-buffer 320x320x16 (gbuffer {t_gbuf:.2f} s incl. compile), "
                         "direct light n.l/d^2 without shadows", "file": str(path)})
    steps.update()
    steps.close()
    return rows
