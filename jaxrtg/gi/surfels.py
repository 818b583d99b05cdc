"""Surfels with albedo: the point set that ISMs splat and ``lod`` builds its tree over."""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.gi.materials import albedo_at, albedo_table

__all__ = ["Surfels", "surfels", "surfel_tree", "face_allocation"]


@dataclasses.dataclass(frozen=True)
class Surfels:
    """M surface samples of a scene (NumPy, host).

    Attributes:
        position: (M, 3) float32 world positions (scene units).
        normal: (M, 3) float32 unit geometric normals of their faces.
        area: (M,) float32 area each stands for (its face's area / the face's count); the sum is
            the scene's area.
        albedo: (M, 3) float32 diffuse albedo (texture looked up at the sample's uv).
        face: (M,) int32 face of each surfel.
        bary: (M, 2) float32 barycentrics of vertices 1 and 2 in that face (to move surfels
            with their faces: see :meth:`moved`).
    """

    position: np.ndarray
    normal: np.ndarray
    area: np.ndarray
    albedo: np.ndarray
    face: np.ndarray
    bary: np.ndarray

    def __post_init__(self):
        m = len(self.face)
        for name, width in (("position", 3), ("normal", 3), ("albedo", 3), ("bary", 2)):
            if np.shape(getattr(self, name)) != (m, width):
                raise InputError(f"Surfels.{name} must be ({m}, {width}), got "
                                 f"{np.shape(getattr(self, name))}")
        if np.shape(self.area) != (m,):
            raise InputError(f"Surfels.area must be ({m},), got {np.shape(self.area)}")

    def __len__(self) -> int:
        return int(self.face.shape[0])

    def moved(self, vertices, faces) -> "Surfels":
        """The same surfels on a moved copy of their mesh (same faces, new ``vertices``):
        positions from the barycentrics, normals and areas from the new faces."""
        pos, nrm, area = _place(np.asarray(vertices, np.float64), np.asarray(faces), self.face,
                                self.bary.astype(np.float64))
        counts = np.bincount(self.face, minlength=len(faces))
        return dataclasses.replace(self, position=pos, normal=nrm,
                                   area=(area[self.face] / counts[self.face]).astype(np.float32))


def _place(v, f, face, bary):
    tri = v[f[face]]
    pos = tri[:, 0] + bary[:, :1] * (tri[:, 1] - tri[:, 0]) + bary[:, 1:] * (tri[:, 2] - tri[:, 0])
    t = v[f]
    cr = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    length = np.linalg.norm(cr, axis=1)
    nrm = cr[face] / np.maximum(length[face], 1e-300)[:, None]
    return pos.astype(np.float32), nrm.astype(np.float32), 0.5 * length


def face_allocation(areas, n: int) -> np.ndarray:
    """Surfels per face (F,) int64 summing to ``n``, for face ``areas`` (F,): proportional to area by largest
    remainders; when ``n`` >= the number of faces with area > 0, each of them gets at least
    one (taken from the most over-served faces)."""
    a = np.asarray(areas, np.float64)
    positive = a > 0
    quota = n * a / a.sum()
    count = np.floor(quota).astype(np.int64)
    if n >= positive.sum():
        count[positive] = np.maximum(count[positive], 1)
    while count.sum() != n:
        excess = int(count.sum() - n)
        slack = quota - count
        if excess < 0:  # give the largest remainders one more
            count[np.argsort(-slack, kind="stable")[:-excess]] += 1
        else:  # take one from the most over-served faces that keep >= 1
            order = np.argsort(np.where(count > 1, slack, np.inf), kind="stable")[:excess]
            count[order[count[order] > 1]] -= 1
    return count


def surfels(scene, n: int, *, seed: int = 0) -> Surfels:
    """Sample ``n`` surfels on a scene, stratified by area.

    Every face gets its share (:func:`face_allocation`: no face with area > 0 is left empty
    when ``n`` >= the number of faces); within a face, points are a Latin-hypercube
    stratification of the area-preserving square-to-triangle map, so they spread evenly.
    Albedo is the material's diffuse colour times its texture at the point's uv.

    Args:
        scene: a :class:`~jaxrtg.scene.Scene`.
        n: number of surfels (>= 1).
        seed: random seed (NumPy ``default_rng``).

    Returns:
        :class:`Surfels`.

    Example:
        >>> s = surfels(jaxrtg.gi.gi_cornell_box(), 4096, seed=0)      # doctest: +SKIP
        >>> float(s.area.sum())                                          # doctest: +SKIP
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise InputError(f"surfels: n must be an integer >= 1, got {n!r}")
    v, f = scene.vertices, scene.faces
    t = v[f]
    area = 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
    if not area.sum() > 0:
        raise InputError(f"scene {scene.name!r} has zero total area")
    count = face_allocation(area, int(n))
    face = np.repeat(np.arange(len(f), dtype=np.int32), count)
    rng = np.random.default_rng(seed)
    # per face: stratum k of count strata in u1, a random permutation of strata in u2
    start = np.repeat(np.cumsum(count) - count, count)
    k = np.arange(len(face)) - start
    c = count[face]
    u1 = (k + rng.random(len(face))) / c
    u2 = (_permuted_strata(rng, count) + rng.random(len(face))) / c
    r = np.sqrt(u1)
    bary = np.stack([r * (1 - u2), r * u2], axis=1)
    pos, nrm, _ = _place(v, f, face, bary)
    uv = None
    if scene.uv is not None:
        w = np.concatenate([1 - bary.sum(1, keepdims=True), bary], axis=1)
        uv = np.einsum("nk,nkc->nc", w, scene.uv[f[face]])
    table = albedo_table(scene)
    alb = np.asarray(albedo_at(table, scene.face_material[face],
                               np.zeros((len(face), 2)) if uv is None else uv), np.float32)
    return Surfels(position=pos, normal=nrm, area=(area[face] / c).astype(np.float32),
                   albedo=alb, face=face, bary=bary.astype(np.float32))


def _permuted_strata(rng, count) -> np.ndarray:
    """For each face, a random permutation of 0 .. count-1 (concatenated)."""
    key = np.repeat(np.arange(len(count)), count) + rng.random(int(count.sum()))
    order = np.argsort(key, kind="stable")
    start = np.repeat(np.cumsum(count) - count, count)
    out = np.empty(int(count.sum()), np.int64)
    out[order] = np.arange(len(order)) - start
    return out


def surfel_tree(s: Surfels, *, leaf_size: int = 1):
    """The ManyLoDs tree of the surfels ``s`` (``jaxrtg.lod.build_tree`` with their albedo;
    ``leaf_size`` surfels per leaf)."""
    from jaxrtg.lod import build_tree

    return build_tree(s.position, s.normal, s.area, albedo=s.albedo, leaf_size=leaf_size)
