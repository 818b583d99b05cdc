"""Surfels and views for scenes: shared by the CLI, the demo and the benchmark."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.lod.surfels import surfels_from_mesh
from jaxrtg.lod.views import Views

__all__ = ["scene_triangles", "random_views"]


def scene_triangles(source: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V,3), triangles (F,3)) of a built-in scene (``"cornell"``) or a file: OBJ
    scenes through :func:`jaxrtg.scene.load`, other meshes through :func:`jaxrtg.mesh.load`."""
    if str(source) == "cornell":
        from jaxrtg.scene import cornell_box

        sc = cornell_box()
        return np.asarray(sc.vertices, np.float64), np.asarray(sc.faces)
    path = Path(source)
    if not path.exists():
        raise InputError(f"scene file not found: {path}")
    if path.suffix.lower() == ".obj":
        from jaxrtg.scene import load

        sc = load(path)
        return np.asarray(sc.vertices, np.float64), np.asarray(sc.faces)
    from jaxrtg.mesh import load

    mesh = load(path).triangulated()
    return np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces)


def random_views(vertices, count: int, resolution: int, *, seed: int = 0, kind="hemisphere",
                 shrink: float = 0.8, fov_y_deg: float = 60.0) -> Views:
    """``count`` views at random positions inside the (shrunk) bounding box of ``vertices``,
    looking in random directions."""
    if int(count) < 1:
        raise InputError(f"the number of views must be >= 1, got {count}")
    rng = np.random.default_rng(seed)
    lo, hi = np.min(vertices, 0), np.max(vertices, 0)
    mid, half = (lo + hi) / 2, (hi - lo) / 2 * shrink
    pos = mid + half * rng.uniform(-1, 1, (int(count), 3))
    return Views(pos, rng.normal(size=(int(count), 3)), resolution, kind=kind, fov_y_deg=fov_y_deg)


def surfels_of(source, count: int, *, seed: int = 0):
    """(points, normals, areas, vertices) of ``count`` surfels sampled on a scene."""
    v, f = scene_triangles(source)
    p, n, a, _ = surfels_from_mesh(v, f, count, seed=seed)
    return p, n, a, v
