"""Demo part: ManyLoDs cuts of the Cornell box seen from a near and a far view.

Every node of a view's cut is drawn as a disc (1.5 times its bounding sphere, the sphere the
criterion tests: surfels are placed at random, and discs of their own size would leave gaps),
nearest disc in front, coloured by its level in the tree (0 = the root): the near view's cut
reaches the leaves, the far view's stays coarser, and a larger tau (second row) cuts higher in
the tree. ``out/lod/cuts.png`` labels each panel and carries the colour legend.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

ORDER = 40
RES = 320
SURFELS = 1 << 16
TAUS = (4.0, 16.0)
FOV = 40.0
#: Disc radius over the node's bounding sphere radius.
WIDEN = 1.5


def _views(lod):
    """The near view (inside the box, facing the blocks) and the far view (the published
    camera's eye, 800 units in front of the open side, looking in), pinhole."""
    eyes = np.array([[278.0, 250.0, 20.0], [278.0, 273.0, -800.0]])
    targets = np.array([[278.0, 150.0, 400.0], [278.0, 273.0, 280.0]])
    return lod.Views(eyes, targets - eyes, RES, kind="pinhole", fov_y_deg=FOV,
                     up=[0.0, 1.0, 0.0])


def _disc_samples(x, y, rho):
    """Sample points (xs, ys, owner) covering screen discs of centres (x, y) and radii rho (px),
    about two samples per pixel side."""
    side = np.clip(np.ceil(2 * rho / 0.5).astype(int) + 1, 1, 257)
    xs, ys, owner = [], [], []
    for s in np.unique(side):
        idx = np.flatnonzero(side == s)
        g = np.linspace(-1, 1, s) if s > 1 else np.zeros(1)
        ox, oy = np.meshgrid(g, g)
        inside = ox**2 + oy**2 <= 1 + 1e-9
        ox, oy = ox[inside], oy[inside]
        xs.append((x[idx, None] + rho[idx, None] * ox).ravel())
        ys.append((y[idx, None] + rho[idx, None] * oy).ravel())
        owner.append(np.repeat(idx, ox.size))
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(owner)


def render_levels(tree, views, c, k: int) -> np.ndarray:
    """(R, R) int: the tree level of the nearest cut node of view k drawn at each pixel as a disc
    of :data:`WIDEN` times its bounding sphere (-1: no node)."""
    from jaxrtg.raster import splat_points

    R = views.resolution
    o = np.asarray(c.offsets)
    nodes = np.asarray(c.node)[o[k]:o[k + 1]]
    center = np.asarray(tree.center, np.float64)[nodes]
    radius = WIDEN * np.asarray(tree.radius, np.float64)[nodes]
    p, d, upv = views.positions[k], views.directions[k], views.up[k]
    right = np.cross(d, upv)
    right /= np.linalg.norm(right)
    up = np.cross(right, d)
    w = center - p
    z = w @ d
    keep = z > 1e-6
    w, z, nodes, radius = w[keep], z[keep], nodes[keep], radius[keep]
    f = (R / 2) / np.tan(np.radians(views.fov_y_deg) / 2)
    x = (w @ right) / z * f + R / 2
    y = R / 2 - (w @ up) / z * f
    xs, ys, owner = _disc_samples(x, y, radius / z * f)
    ok = (xs >= 0) & (xs < R) & (ys >= 0) & (ys < R)
    pts = np.stack([xs[ok], ys[ok]], 1).astype(np.float32)
    owner = owner[ok]
    _, ids = splat_points(pts, z[owner].astype(np.float32), np.zeros(pts.shape[0], np.int32), 1,
                          R, return_ids=True)
    ids = np.asarray(ids)[0]
    out = np.full((R, R), -1, np.int64)
    hit = ids >= 0
    out[hit] = tree.level[nodes[owner[ids[hit]]]]
    return out


def figure(panels, levels, path: Path) -> None:
    """The labelled figure: ``panels`` {(row title, column title): (level image, caption)}."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import BoundaryNorm, ListedColormap

    lo, hi = levels
    cmap = ListedColormap(matplotlib.colormaps["viridis"](np.linspace(0, 1, hi - lo + 1)))
    cmap.set_bad("white")
    norm = BoundaryNorm(np.arange(lo - 0.5, hi + 1.5), cmap.N)
    rows = list(dict.fromkeys(r for r, _ in panels))
    cols = list(dict.fromkeys(c for _, c in panels))
    fig, axes = plt.subplots(len(rows), len(cols), figsize=(4.2 * len(cols) + 1.2,
                                                              4.4 * len(rows)), squeeze=False)
    for (r, c), (img, caption) in panels.items():
        ax = axes[rows.index(r), cols.index(c)]
        im = ax.imshow(np.ma.masked_less(img, 0), cmap=cmap, norm=norm, interpolation="nearest")
        ax.set_title(f"{c}, {r}\n{caption}", fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    step = max(1, (hi - lo) // 12)
    bar = fig.colorbar(im, ax=axes, shrink=0.8, ticks=np.arange(lo, hi + 1, step))
    bar.set_label("tree level of the cut node (0 = root; higher = finer)")
    fig.suptitle(f"ManyLoDs cuts of the Cornell box ({SURFELS} surfels), {RES}x{RES} pinhole "
                 f"views ({FOV:g} deg)\neach cut node drawn as a disc ({WIDEN:g}x its bounding "
                 f"sphere), nearest in front, coloured by its tree level", fontsize=10)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(out: Path) -> list[dict]:
    from tqdm import tqdm

    import jaxrtg.lod as lod
    from jaxrtg.lod.scenes import surfels_of

    folder = out / "lod"
    folder.mkdir(parents=True, exist_ok=True)
    p, n, a, _ = surfels_of("cornell", SURFELS, seed=1)
    tree = lod.build_tree(p, n, a)
    views = _views(lod)
    cuts = {tau: lod.cut(tree, views, tau) for tau in tqdm(TAUS, desc="lod cuts", leave=False)}
    names = ("near view (eye just inside the box)", "far view (eye 800 in front of the box)")
    panels, rows = {}, []
    for tau, c in cuts.items():
        counts = np.asarray(c.count)
        for k, name in enumerate(names):
            img = render_levels(tree, views, c, k)
            o = np.asarray(c.offsets)
            nodes = np.asarray(c.node)[o[k]:o[k + 1]]
            lv = tree.level[nodes]
            panels[(f"tau = {tau:g} px", name)] = (
                img, f"{counts[k]} nodes ({tree.is_leaf[nodes].mean():.0%} leaves), levels "
                     f"{lv.min()}-{lv.max()}")
        rows.append({"what": f"Cornell box, {SURFELS} surfels, near and far pinhole view, "
                             f"tau={tau:g}: cut nodes per view", "file": str(folder / "cuts.png"),
                     "nodes per view": " / ".join(str(x) for x in counts),
                     "tests": c.stats["tests"], "passes": c.stats["passes"]})
    used = [img[img >= 0] for img, _ in panels.values()]
    levels = (int(min(u.min() for u in used)), int(max(u.max() for u in used)))
    figure(panels, levels, folder / "cuts.png")
    return rows
