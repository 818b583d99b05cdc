"""Demo part: ManyLoDs cuts of a few views of the Cornell box, each cut node splatted as a disc
with the rasterizer's point splat and coloured by its tree level (fine = yellow, coarse = blue):
nodes get coarser with distance, and the two tau values show the threshold at work."""

from __future__ import annotations

from pathlib import Path

import numpy as np

ORDER = 40
RES = 160
SURFELS = 1 << 16


def _level_colours(levels, lo, hi):
    import matplotlib

    t = (levels - lo) / max(hi - lo, 1)
    return matplotlib.colormaps["viridis"](t)[:, :3]


def render_cut(tree, views, c, k, resolution, levels=(0, 30)):
    """(R, R, 3) picture of view k's cut: every emitted node a disc of its projected radius."""
    from jaxrtg.raster import splat_points

    o = np.asarray(c.offsets)
    nodes = np.asarray(c.node)[o[k]:o[k + 1]]
    center = np.asarray(tree.center)[nodes]
    radius = np.asarray(tree.radius)[nodes]
    p, d = views.positions[k], views.directions[k]
    right = np.cross(d, views.up[k])
    right /= np.linalg.norm(right)
    up = np.cross(right, d)
    w = center - p
    z = w @ d
    keep = z > 1e-6
    w, z, nodes, radius = w[keep], z[keep], nodes[keep], radius[keep]
    th = np.tan(np.radians(views.fov_y_deg) / 2)
    half = resolution / 2
    x = (w @ right) / z / th * half + half
    y = half - (w @ up) / z / th * half
    # projected radius in pixels, widened a little: random surfel discs leave gaps otherwise
    rho = 1.6 * radius / z / th * half
    g = np.linspace(-1, 1, 5)
    ox, oy = np.meshgrid(g, g)
    disc = ox**2 + oy**2 <= 1
    ox, oy = ox[disc], oy[disc]
    px = (x[:, None] + rho[:, None] * ox[None]).ravel()
    py = (y[:, None] + rho[:, None] * oy[None]).ravel()
    depth = np.repeat(z, ox.size)
    ok = (px >= 0) & (px < resolution) & (py >= 0) & (py < resolution)
    pts = np.stack([px[ok], py[ok]], 1).astype(np.float32)
    owner = np.repeat(np.arange(nodes.size), ox.size)[ok]
    _, ids = splat_points(pts, depth[ok].astype(np.float32), np.zeros(pts.shape[0], np.int32), 1,
                          resolution, return_ids=True)
    ids = np.asarray(ids)[0]
    img = np.zeros((resolution, resolution, 3), np.float32)
    hit = ids >= 0
    lv = tree.level[nodes[owner[ids[hit]]]]
    img[hit] = _level_colours(lv, *levels)
    return img


def run(out: Path) -> list[dict]:
    from tqdm import tqdm

    import jaxrtg.lod as lod
    from jaxrtg.image import write
    from jaxrtg.lod.scenes import surfels_of

    folder = out / "lod"
    folder.mkdir(parents=True, exist_ok=True)
    p, n, a, v = surfels_of("cornell", SURFELS, seed=1)
    tree = lod.build_tree(p, n, a)
    lo, hi = v.min(0), v.max(0)
    mid = (lo + hi) / 2
    eye = np.array([mid[0], mid[1], lo[2] + 0.05 * (hi[2] - lo[2])])
    targets = [mid, [lo[0], mid[1], hi[2]], [hi[0], lo[1], hi[2]], [mid[0], hi[1], hi[2]]]
    dirs = np.asarray(targets, float) - eye
    views = lod.Views(np.tile(eye, (4, 1)), dirs, RES, kind="pinhole", fov_y_deg=70)
    rows, panels = [], []
    cuts = {tau: lod.cut(tree, views, tau) for tau in tqdm((1.0, 4.0), desc="lod cuts",
                                                          leave=False)}
    used = np.concatenate([tree.level[np.asarray(c.node)] for c in cuts.values()])
    levels = (int(used.min()), int(used.max()))
    for tau, c in cuts.items():
        strip = np.concatenate([render_cut(tree, views, c, k, RES, levels) for k in range(4)],
                               axis=1)
        panels.append(strip)
        counts = np.asarray(c.count)
        rows.append({"what": f"Cornell box, {SURFELS} surfels, 4 pinhole views, tau={tau}: cut "
                             f"nodes by level", "file": str(folder / f"cuts_tau{tau:g}.png"),
                     "nodes per view": " / ".join(str(x) for x in counts),
                     "tests": c.stats["tests"], "passes": c.stats["passes"]})
        write(folder / f"cuts_tau{tau:g}.png", strip)
    write(folder / "cuts.png", np.concatenate(panels, axis=0))
    rows.append({"what": f"both: tau=1 (top), tau=4 (bottom); colour = tree level {levels[0]} "
                         f"(blue, coarse) to {levels[1]} (yellow, fine)",
                 "file": str(folder / "cuts.png")})
    return rows
