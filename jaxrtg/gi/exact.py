"""Exact ray casting through Embree (``embreex``): the ground-truth visibility of ``gi``.

Host code (NumPy in, NumPy out, no jit): ``render(..., visibility="exact")`` and the NumPy twin
``reference/gi.py`` both cast their shadow rays here. ``embreex`` is an optional dependency
(extras ``test`` and ``bench``); without it :class:`RayCaster` raises :class:`InputError` saying
how to install it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxrtg.errors import InputError

__all__ = ["RayCaster"]

#: rays per Embree call: bounds the temporary float32 copies (~100 MB)
_BATCH = 1 << 22


def _embree():
    try:
        from embreex.mesh_construction import TriangleMesh
        from embreex.rtcore_scene import EmbreeScene
    except ImportError as e:  # pragma: no cover - the test extra installs it
        raise InputError("exact visibility needs embreex: pip install 'jaxrtg[test]' "
                         f"(or pip install embreex); import failed: {e}") from None
    return EmbreeScene, TriangleMesh


@dataclasses.dataclass(frozen=True, eq=False)
class RayCaster:
    """An Embree BVH over a triangle soup, built once.

    Args:
        vertices: (V, 3) float world positions.
        faces: (F, 3) int triangles.
        eps: ray offset in world units; default 1e-5 of the bounding box diagonal. Shadow rays
            start ``eps`` past their origin and stop ``eps`` short of their target, so a
            receiver does not shadow itself and the target's own surface does not count.

    Example:
        >>> rc = RayCaster(scene.vertices, scene.faces)                       # doctest: +SKIP
        >>> rc.visible(points, np.tile(light_position, (len(points), 1)))     # doctest: +SKIP
    """

    vertices: np.ndarray
    faces: np.ndarray
    eps: float | None = None
    _scene: object = dataclasses.field(init=False, repr=False)

    def __post_init__(self):
        v = np.asarray(self.vertices, np.float64)
        f = np.asarray(self.faces, np.int32)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
            raise InputError(f"RayCaster needs (V, 3) vertices and (F>0, 3) faces, got "
                             f"{v.shape} and {f.shape}")
        EmbreeScene, TriangleMesh = _embree()
        scene = EmbreeScene()
        TriangleMesh(scene, v.astype(np.float32), f)
        eps = 1e-5 * float(np.linalg.norm(v.max(0) - v.min(0))) if self.eps is None else self.eps
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)
        object.__setattr__(self, "eps", float(eps))
        object.__setattr__(self, "_scene", scene)

    def visible(self, origins, targets) -> np.ndarray:
        """(N,) bool: no triangle crosses the open segment from ``origins[i]`` to ``targets[i]``
        (both (N, 3); the ends trimmed by ``eps``)."""
        o = np.asarray(origins, np.float64).reshape(-1, 3)
        t = np.asarray(targets, np.float64).reshape(-1, 3)
        out = np.ones(len(o), bool)
        for s in range(0, len(o), _BATCH):
            d = t[s:s + _BATCH] - o[s:s + _BATCH]
            dist = np.linalg.norm(d, axis=1)
            ok = dist > 2 * self.eps
            d = d / np.where(ok, dist, 1.0)[:, None]
            start = (o[s:s + _BATCH] + self.eps * d).astype(np.float32)
            tfar = np.where(ok, dist - 2 * self.eps, 0.0).astype(np.float32)
            hit = self._scene.run(start, d.astype(np.float32), query="OCCLUDED", dists=tfar)
            out[s:s + _BATCH] = (np.asarray(hit) == -1) | ~ok
        return out

    def intersect(self, origins, directions):
        """First hits of rays (N, 3) origins, unit (N, 3) directions: (face (N,) int32, -1 on a
        miss; distance t (N,) float64, inf on a miss; barycentrics (N, 2) of vertices 1 and 2
        of the face)."""
        o = np.asarray(origins, np.float32).reshape(-1, 3)
        d = np.asarray(directions, np.float32).reshape(-1, 3)
        face = np.empty(len(o), np.int32)
        t = np.empty(len(o))
        uv = np.empty((len(o), 2))
        for s in range(0, len(o), _BATCH):
            r = self._scene.run(o[s:s + _BATCH], d[s:s + _BATCH], output=True)
            prim = np.asarray(r["primID"], np.int32)
            face[s:s + _BATCH] = prim
            t[s:s + _BATCH] = np.where(prim >= 0, r["tfar"], np.inf)
            uv[s:s + _BATCH] = np.stack([r["u"], r["v"]], axis=1)
        return face, t, uv
