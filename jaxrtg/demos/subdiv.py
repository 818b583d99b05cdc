"""Demo part: Loop subdivision of the built-in irregular mesh with basis function tables.

Writes ``subdiv_levels.png`` (control mesh and levels 1-3 side by side, each panel titled with
its level and triangle count, rasterized with ``jaxrtg.raster`` and shaded with the
subdivision-shading normals, the faces' edges drawn) and ``subdiv_level3.obj`` (the level-3
mesh with normals). The rendering and figure helpers here serve the other subdiv demo parts.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

ORDER = 30
SIZE = 280
LEVELS = (0, 1, 2, 3)


def camera_for(V: np.ndarray, direction, size: int, *, zoom: float = 1.0, up=(0, 0, 1)):
    """A camera looking at the mesh's centre from ``direction`` (world vector)."""
    from jaxrtg.scene import Camera

    V = np.asarray(V, np.float64)
    centre = (V.max(0) + V.min(0)) / 2
    radius = float(np.linalg.norm(V - centre, axis=1).max())
    d = np.asarray(direction, np.float64)
    d /= np.linalg.norm(d)
    return Camera.look_at(centre + 2.6 * radius / zoom * d, centre, up, 40.0, size, size)


def shade(positions, normals, triangles, cam, *, colours=None, edge_mask=None, spp: int = 4,
          light=(0.4, -0.5, 0.77)) -> np.ndarray:
    """(H, W, 3) sRGB-encoded picture: ambient + Lambert + a Blinn-Phong highlight.

    Args:
        positions, normals: (N, 3) per-vertex (normals None: flat face normals).
        triangles: (T, 3) int.
        colours: (T, 3) linear base colour per triangle (default a light blue).
        edge_mask: (T, 3) bool, draw the edge opposite each corner (wireframe), or None.
    """
    import jaxrtg

    import jax

    P = np.asarray(positions, np.float32)
    T = np.asarray(triangles, np.int32)
    try:
        g = jaxrtg.raster.rasterize(P, T, cam, spp=spp)
    except jaxrtg.InputError:
        # Among hundreds of thousands of triangles one may have its plane through the eye,
        # which float32 cannot resolve (docs/raster.md): rasterize that picture in float64.
        with jax.enable_x64(True):
            g = jaxrtg.raster.rasterize(P.astype(np.float64), T, cam, spp=spp)
    tri = np.asarray(g.tri_id)
    hit = tri >= 0
    t = np.maximum(tri, 0)
    if normals is None:
        fn = np.cross(P[T[:, 1]] - P[T[:, 0]], P[T[:, 2]] - P[T[:, 0]]).astype(np.float64)
        N = fn[t]
    else:
        N = np.asarray(jaxrtg.raster.interpolate(g, T, np.asarray(normals, np.float32)), np.float64)
    N /= np.maximum(np.linalg.norm(N, axis=-1, keepdims=True), 1e-12)
    eye = np.asarray(cam.eye, np.float64)
    X = np.asarray(jaxrtg.raster.interpolate(g, T, P), np.float64)
    view = eye - X
    view /= np.maximum(np.linalg.norm(view, axis=-1, keepdims=True), 1e-12)
    N = np.where(np.sum(N * view, -1, keepdims=True) < 0, -N, N)     # two-sided lighting
    L = np.asarray(light, np.float64)
    L /= np.linalg.norm(L)
    H = L + view
    H /= np.maximum(np.linalg.norm(H, axis=-1, keepdims=True), 1e-12)
    ndl = np.clip(N @ L, 0, None)
    spec = np.clip(np.sum(N * H, -1), 0, None) ** 80 * (ndl > 0)
    base = np.array([0.35, 0.5, 0.7]) if colours is None else np.asarray(colours, np.float64)[t]
    c = 0.05 + (0.15 + ndl[..., None]) * base + 0.4 * spec[..., None]
    if edge_mask is not None:
        b = np.asarray(g.bary, np.float64)
        near = (b < 0.035) & np.asarray(edge_mask, bool)[t]
        c = np.where(near.any(-1, keepdims=True), 0.03, c)
    img = np.where(hit[..., None], c, 1.0).mean(axis=2)
    return np.asarray(jaxrtg.image.to_srgb(np.clip(img, 0, 1)))


def quad_edges(n_quads: int) -> np.ndarray:
    """(2 n, 3) edge mask of quads split into (0, 1, 2), (0, 2, 3) (``Plan.triangles``): the
    diagonal 0-2 is not drawn."""
    return np.tile(np.array([[True, False, True], [False, True, True]]), (n_quads, 1))


def figure(panels, titles, path, *, suptitle: str, footnote: str | None = None,
           legend=None) -> Path:
    """Panels side by side with a title each (matplotlib), written to ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = len(panels)
    fig, axes = plt.subplots(1, k, figsize=(3.3 * k, 3.9), squeeze=False)
    for ax, img, title in zip(axes[0], panels, titles):
        ax.imshow(img)
        ax.set_title(title, fontsize=10)
        ax.axis("off")
    fig.suptitle(suptitle, fontsize=12)
    bottom = 0.0
    if legend is not None:
        handles = [matplotlib.patches.Patch(color=c, label=lab) for lab, c in legend]
        fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=9,
                   frameon=False, bbox_to_anchor=(0.5, 0.0))
        bottom += 0.07
    if footnote:
        fig.text(0.5, bottom + 0.01, footnote, ha="center", fontsize=8)
        bottom += 0.05
    fig.tight_layout(rect=(0, bottom, 1, 0.95))
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run(out: Path) -> list[dict]:
    import jax.numpy as jnp

    import jaxrtg

    m = jaxrtg.mesh.irregular()
    V = np.asarray(m.vertices, np.float32)
    cam = camera_for(V, [0.9, -1.6, 1.9], SIZE)
    panels, titles, rows = [], [], []
    for level in LEVELS:
        if level == 0:
            P, N, F = V, None, np.asarray(m.faces)
            titles.append(f"control mesh ({len(F)} triangles)")
        else:
            plan = jaxrtg.subdiv.plan(m.faces, level=level)
            res = jaxrtg.subdiv.evaluate(plan, jnp.asarray(V))
            P, N, F = np.asarray(res.positions), np.asarray(res.normals), np.asarray(plan.faces)
            stats = plan.table_stats()
            titles.append(f"Loop level {level} ({len(F):,} triangles)")
            rows.append({"what": f"irregular mesh, Loop level {level}: {len(F)} triangles, "
                                 f"{stats['configurations']} configurations, "
                                 f"{stats['table_bytes'] / 1024:.1f} KB tables", "file": ""})
            if level == LEVELS[-1]:
                obj = Path(out) / f"subdiv_level{level}.obj"
                jaxrtg.mesh.save(obj, jaxrtg.mesh.Mesh(vertices=P.astype(np.float64), faces=F,
                                                       normals=N.astype(np.float64), name="irregular_loop"))
                rows[-1]["file"] = str(obj)
        panels.append(shade(P, N, F, cam, edge_mask=np.ones(F.shape, bool) if level < 3 else None))
    path = figure(panels, titles, Path(out) / "subdiv_levels.png",
                  suptitle="Loop subdivision with basis function tables (built-in irregular mesh)",
                  footnote="rasterized with jaxrtg.raster, 4 samples per pixel; subdivision-shading "
                           "normals; black lines: the triangles' edges (levels 0-2)")
    rows.insert(0, {"what": "control mesh and Loop levels " + ", ".join(map(str, LEVELS[1:])) +
                            " (BFT, subdivision shading), labelled", "file": str(path)})
    return rows
