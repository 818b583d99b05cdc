"""Surfels sampled uniformly by area on triangle meshes (trees from the shared scenes)."""

from __future__ import annotations

import jax
import numpy as np

from jaxrtg.errors import InputError

__all__ = ["surfels_from_mesh"]


def surfels_from_mesh(vertices, faces, count: int | None = None, *, spacing: float | None = None,
                      key=None, seed: int = 0):
    """Sample surfels uniformly by area on a triangle mesh.

    Args:
        vertices: (V, 3) float positions.
        faces: (F, 3) int triangles (polygons must be triangulated first).
        count: number of surfels, or None with ``spacing`` (mean distance between surfels:
            count = total area / spacing**2).
        key: a ``jax.random`` key or None to use ``seed`` (sampling runs on the host in NumPy).
        seed: the NumPy generator's seed when ``key`` is None.

    Returns:
        (points (M, 3) float64 on the triangles, normals (M, 3) float64 unit normals of their
        triangles (by the faces' winding), areas (M,) float64 equal, summing to the mesh area
        (scene units squared), face (M,) int32: the index into ``faces`` of the triangle each
        surfel was sampled on, to look up its material, albedo or emission).

    Example:
        >>> import numpy as np
        >>> p, n, a, face = surfels_from_mesh(np.eye(3), [[0, 1, 2]], 4)
        >>> p.shape, face.tolist(), round(float(a.sum()), 4)
        ((4, 3), [0, 0, 0, 0], 0.866)
    """
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] == 0:
        raise InputError(f"vertices must have shape (V, 3) with V > 0, got {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3 or f.shape[0] == 0:
        raise InputError(f"faces must have shape (F, 3) triangles with F > 0, got {f.shape}")
    if not np.isfinite(v).all():
        raise InputError("vertices has NaN or infinite values")
    if f.min() < 0 or f.max() >= v.shape[0]:
        raise InputError(f"faces index vertices out of range [0, {v.shape[0]})")
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    cr = np.cross(b - a, c - a)
    tri_area = 0.5 * np.linalg.norm(cr, axis=1)
    total = tri_area.sum()
    if total <= 0:
        raise InputError("mesh has zero total area")
    if count is None:
        if spacing is None or spacing <= 0:
            raise InputError("give count > 0 or spacing > 0")
        count = max(1, int(round(total / spacing**2)))
    if int(count) < 1:
        raise InputError(f"count must be >= 1, got {count}")
    count = int(count)
    if key is not None:
        seed = int(jax.random.randint(key, (), 0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    face = rng.choice(f.shape[0], size=count, p=tri_area / total)
    u, w = rng.random(count), rng.random(count)
    flip = u + w > 1
    u, w = np.where(flip, 1 - u, u), np.where(flip, 1 - w, w)
    pts = a[face] + u[:, None] * (b - a)[face] + w[:, None] * (c - a)[face]
    nrm = cr[face] / np.maximum(2 * tri_area[face], 1e-300)[:, None]
    keep = tri_area[face] > 0
    return (pts[keep], nrm[keep], np.full(int(keep.sum()), total / count),
            face[keep].astype(np.int32))
