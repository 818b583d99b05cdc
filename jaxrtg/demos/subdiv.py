"""Demo part: Loop subdivision of the built-in irregular mesh with basis function tables.

Writes ``subdiv_levels.png`` (control mesh and levels 1-3 side by side, rasterized with
``jaxrtg.raster`` and shaded with the subdivision-shading normals), ``subdiv_level3.obj`` (the
level-3 mesh with normals) and reports the plan's configurations and table sizes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

ORDER = 30
SIZE = 200
LEVELS = (0, 1, 2, 3)


def _shade(positions, normals, faces, cam, light_dir, spp: int = 4) -> np.ndarray:
    """(H, W, 3) linear radiance: ambient + Lambert + a Blinn-Phong highlight, box-resolved."""
    import jaxrtg

    g = jaxrtg.raster.rasterize(positions, faces, cam, spp=spp)
    hit = np.asarray(g.tri_id) >= 0
    N = np.asarray(jaxrtg.raster.interpolate(g, faces, normals), np.float64)
    N /= np.maximum(np.linalg.norm(N, axis=-1, keepdims=True), 1e-12)
    eye = np.asarray(cam.eye, np.float64)
    P = np.asarray(jaxrtg.raster.interpolate(g, faces, positions), np.float64)
    Vd = eye - P
    Vd /= np.maximum(np.linalg.norm(Vd, axis=-1, keepdims=True), 1e-12)
    H = light_dir + Vd
    H /= np.maximum(np.linalg.norm(H, axis=-1, keepdims=True), 1e-12)
    ndl = np.clip(N @ light_dir, 0, None)
    spec = np.clip(np.sum(N * H, -1), 0, None) ** 80 * (ndl > 0)
    c = 0.05 + ndl[..., None] * np.array([0.35, 0.5, 0.7]) + 0.5 * spec[..., None]
    return np.where(hit[..., None], c, 0.02).mean(axis=2)


def run(out: Path) -> list[dict]:
    import jax.numpy as jnp

    import jaxrtg
    from jaxrtg.scene import Camera

    m = jaxrtg.mesh.irregular()
    V = np.asarray(m.vertices, np.float32)
    centre = V.mean(0)
    radius = float(np.linalg.norm(V - centre, axis=1).max())
    cam = Camera.look_at(centre + radius * np.array([0.9, -1.6, 1.9]), centre, [0, 0, 1], 40.0, SIZE, SIZE)
    light = np.array([0.4, -0.5, 0.77])
    light /= np.linalg.norm(light)
    panels, rows = [], []
    for level in LEVELS:
        if level == 0:
            P, F = V, np.asarray(m.faces)
            fn = np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
            N = np.zeros_like(P)
            np.add.at(N, F.ravel(), np.repeat(fn, 3, axis=0))
        else:
            plan = jaxrtg.subdiv.plan(m.faces, level=level)
            res = jaxrtg.subdiv.evaluate(plan, jnp.asarray(V))
            P, N, F = np.asarray(res.positions), np.asarray(res.normals), np.asarray(plan.faces)
            stats = plan.table_stats()
            rows.append({"what": f"irregular mesh, Loop level {level}: {len(F)} triangles, "
                                 f"{stats['configurations']} configurations, "
                                 f"{stats['table_bytes'] / 1024:.1f} KB tables", "file": ""})
            if level == LEVELS[-1]:
                obj = Path(out) / f"subdiv_level{level}.obj"
                jaxrtg.mesh.save(obj, jaxrtg.mesh.Mesh(vertices=P.astype(np.float64), faces=F,
                                                       normals=N.astype(np.float64), name="irregular_loop"))
                rows[-1]["file"] = str(obj)
        panels.append(jaxrtg.image.to_srgb(np.clip(_shade(P, N, F, cam, light), 0, 1)))
    gap = np.ones((SIZE, 3, 3))
    img = panels[0]
    for p in panels[1:]:
        img = np.concatenate([img, gap, p], axis=1)
    path = Path(out) / "subdiv_levels.png"
    jaxrtg.image.write(path, np.asarray(img))
    rows.insert(0, {"what": "control mesh and Loop levels " + ", ".join(map(str, LEVELS[1:])) +
                            " (BFT, subdivision shading)", "file": str(path)})
    return rows
