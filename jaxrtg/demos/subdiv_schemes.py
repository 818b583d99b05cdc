"""Demo part: Catmull-Clark with basis function tables, and OpenSubdiv's crease tags.

Writes ``subdiv_catmark.png`` (the BigGuy quad control mesh and Catmull-Clark levels 1-3, the
quads' edges drawn on the coarse levels) and ``subdiv_creases.png`` (OpenSubdiv regression
shapes with infinitely sharp and semi-sharp creases and corners: each control cage's tagged
edges in red and tagged corners as red dots over the level-3 surface, the sharpness in the
title). Reads ``../shared/data/meshes`` (skipped with a note when missing).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxrtg.demos.subdiv import camera_for, figure, quad_edges, shade

ORDER = 32
SIZE = 300
DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "meshes"
CREASES = [("catmark_cube_creases2", "Catmull-Clark cube, creases"),
           ("catmark_cube_corner3", "Catmull-Clark cube, a corner"),
           ("catmark_chaikin1", "Catmull-Clark, Chaikin creasing"),
           ("loop_icos_semisharp", "Loop icosahedra, creases and corners")]


def _overlay(img: np.ndarray, cam, points: np.ndarray, segments: np.ndarray, dots: np.ndarray) -> np.ndarray:
    """The tagged edges (red segments) and corners (red dots) of the control cage, projected."""
    xy, depth = cam.project(np.asarray(points, np.float32))
    xy = np.asarray(xy, np.float64)
    out = np.array(img, np.float64, copy=True)
    H, W = out.shape[:2]
    red = np.array([0.85, 0.1, 0.1])
    for a, b in segments:
        for t in np.linspace(0, 1, 200):
            x, y = (1 - t) * xy[a] + t * xy[b]
            if 0 <= x < W - 1 and 0 <= y < H - 1:
                out[int(y):int(y) + 2, int(x):int(x) + 2] = red
    for v in dots:
        x, y = xy[v]
        if 2 <= x < W - 3 and 2 <= y < H - 3:
            out[int(y) - 2:int(y) + 3, int(x) - 2:int(x) + 3] = red
    return out


def catmark_levels(out: Path) -> Path:
    import jaxrtg

    m = jaxrtg.mesh.load(DATA / "quad" / "bigguy.obj")
    V = np.asarray(m.vertices, np.float32)
    cam = camera_for(V, [0.3, -1.0, 0.35], SIZE, zoom=0.8)
    panels = [shade(V, None, jaxrtg.mesh.Mesh(vertices=V, faces=m.faces).triangulated().faces, cam,
                    edge_mask=quad_edges(len(m.faces)))]
    titles = [f"control mesh ({len(m.faces):,} quads)"]
    for level in (1, 2, 3):
        p = jaxrtg.subdiv.plan(m, level=level, scheme="catmark")
        r = jaxrtg.subdiv.evaluate(p, V)
        panels.append(shade(np.asarray(r.positions), np.asarray(r.normals), p.triangles, cam,
                            edge_mask=quad_edges(len(p.faces)) if level < 3 else None))
        titles.append(f"Catmull-Clark level {level} ({len(p.faces):,} quads)")
    return figure(panels, titles, Path(out) / "subdiv_catmark.png",
                  suptitle="Catmull-Clark with basis function tables (BigGuy quad mesh)",
                  footnote="subdivision-shading normals; black lines: the quads' edges (levels 0-2)")


def _count(n: int, what: str) -> str:
    return f"{n} {what}{'' if n == 1 else 's'}"


def creases(out: Path) -> Path:
    import jaxrtg

    panels, titles = [], []
    for name, label in CREASES:
        m = jaxrtg.mesh.load(DATA / "creases" / "opensubdiv" / f"{name}.obj")
        scheme = "loop" if name.startswith("loop") else "catmark"
        p = jaxrtg.subdiv.plan(m, level=3, scheme=scheme, **({"beta": "loop"} if scheme == "loop" else {}))
        r = jaxrtg.subdiv.evaluate(p, np.asarray(m.vertices, np.float32))
        cam = camera_for(m.vertices, [1.0, -1.3, 0.9], SIZE, zoom=0.8)   # the whole cage in view
        img = shade(np.asarray(r.positions), np.asarray(r.normals), p.triangles, cam)
        sharp = m.crease_sharpness
        img = _overlay(img, cam, m.vertices, m.creases, m.corners)
        panels.append(img)
        s = sorted({float(x) for x in np.concatenate([sharp, m.corner_sharpness])})
        titles.append(f"{label}\n({name})\n{_count(len(m.creases), 'crease edge')}, "
                      f"{_count(len(m.corners), 'corner')}\nsharpness {', '.join(f'{x:g}' for x in s)}")
    return figure(panels, titles, Path(out) / "subdiv_creases.png",
                  suptitle="OpenSubdiv crease and corner tags, level 3 (equal to OpenSubdiv 3.5)",
                  footnote="red: the control cage's tagged crease edges and corner vertices; "
                           "sharpness >= 10 is infinitely sharp")


def run(out: Path) -> list[dict]:
    if not DATA.exists():
        return [{"what": f"subdiv schemes: skipped, {DATA} missing", "file": ""}]
    a = catmark_levels(out)
    b = creases(out)
    return [{"what": "Catmull-Clark BigGuy, control mesh and levels 1-3", "file": str(a)},
            {"what": "crease, corner and semi-sharp tags (OpenSubdiv shapes), level 3", "file": str(b)}]
