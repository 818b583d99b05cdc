"""Demo part: adaptive tessellation of the BigGuy quad mesh from a close-up camera.

Writes ``subdiv_adaptive.png``: the adaptive mesh (``edge_pixels=4``) with every triangle
coloured by its level and its edges drawn, the uniform level-4 mesh from the same camera, and
the shaded adaptive surface; the legend gives the colour of each level, the titles the triangle
counts. Reads ``../shared/data/meshes`` (skipped with a note when missing).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxrtg.demos.subdiv import figure, quad_edges, shade

ORDER = 33
SIZE = 340
DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "meshes"
LEVEL = 4
EDGE_PIXELS = 4.0


def run(out: Path) -> list[dict]:
    import matplotlib

    import jaxrtg
    from jaxrtg.scene import Camera

    if not DATA.exists():
        return [{"what": f"subdiv adaptive: skipped, {DATA} missing", "file": ""}]
    m = jaxrtg.mesh.load(DATA / "quad" / "bigguy.obj")
    V = np.asarray(m.vertices, np.float32)
    c = V.mean(0)
    r = float(np.ptp(V, axis=0).max())
    cam = Camera.look_at(c + np.array([0.61 * r, -0.93 * r, 0.47 * r]), c + np.array([0.05 * r, 0, 0.15 * r]),
                         [0, 0, 1], 45.0, SIZE, SIZE)
    p = jaxrtg.subdiv.plan(m, level=LEVEL, scheme="catmark")
    t = jaxrtg.subdiv.adaptive(p, V, camera=cam, edge_pixels=EDGE_PIXELS)
    k = p.initial_steps
    side = t.levels[p.coarse_side_edge]                      # (F_k, 4) side levels
    tri_level = side.max(1)[t.coarse_face]
    cmap = matplotlib.colormaps["viridis"]
    colour = {lv: np.asarray(cmap((lv - k) / max(LEVEL - k, 1)))[:3] for lv in range(k, LEVEL + 1)}
    cols = np.stack([colour[int(lv)] for lv in tri_level]) ** 2.2   # sRGB colours to linear
    a = shade(np.asarray(t.positions), None, t.faces, cam, colours=cols, edge_mask=np.ones(t.faces.shape, bool))
    u = jaxrtg.subdiv.evaluate(p, V)
    b = shade(np.asarray(u.positions), None, p.triangles, cam, edge_mask=quad_edges(len(p.faces)))
    s = shade(np.asarray(t.positions), np.asarray(t.normals), t.faces, cam)
    path = figure([a, b, s], [f"adaptive, edge_pixels={EDGE_PIXELS:g} ({len(t.faces):,} triangles)",
                              f"uniform level {LEVEL} ({2 * len(p.faces):,} triangles)",
                              "adaptive, shaded (subdivision-shading normals)"],
                  Path(out) / "subdiv_adaptive.png",
                  suptitle="Adaptive Catmull-Clark tessellation from the camera (BigGuy, levels "
                           f"{int(t.levels.min())}-{int(t.levels.max())})",
                  legend=[(f"level {lv}", colour[lv]) for lv in range(k, LEVEL + 1)],
                  footnote="each triangle coloured by its face's level; each edge split until its "
                           f"segments project to at most {EDGE_PIXELS:g} pixels")
    return [{"what": f"adaptive tessellation by level: {len(t.faces)} triangles vs {2 * len(p.faces)} "
                     f"uniform at level {LEVEL}", "file": str(path)}]
