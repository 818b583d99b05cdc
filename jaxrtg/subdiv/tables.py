"""Basis function tables: the weights of a patch's control points at its dyadic points.

A table is built by impulse response of the canonical local patch (:func:`patches.local_faces`):
the patch is subdivided ``level - 1`` times with the scheme's own rules (:func:`rules.loop_step`,
composed as sparse matrices, which is the same as subdividing one unit impulse per control
point), optionally pushed to the limit with the limit masks, and read at the points of the
centre triangle. Why the local patch suffices: a point inside the centre triangle at any level
depends only on the centre triangle's corners and the edges leaving them, and those see their
complete neighbourhood in the patch; the patch's outer rim, whose rules are wrong, never reaches
the centre.

Tables are cached in memory by (options, level, key) and, when a ``cache_dir`` is given, on disk
as ``.npz`` files named by a hash of the same.
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from jaxrtg.subdiv.patches import local_faces
from jaxrtg.subdiv.rules import limit_stencil, loop_step
from jaxrtg.subdiv.stencil import readonly


def dyadic_points(n: int) -> np.ndarray:
    """(P, 2) int32 points (i, j) of a triangle split in ``n`` segments per edge: the point is
    ``c0 + i/n (c1 - c0) + j/n (c2 - c0)``; order i-major, P = (n+1)(n+2)/2."""
    return np.array([(i, j) for i in range(n + 1) for j in range(n + 1 - i)], np.int32).reshape(-1, 2)


def dyadic_triangles(n: int) -> np.ndarray:
    """(n*n, 3) int32 triangles over :func:`dyadic_points` (row indices), oriented like
    (c0, c1, c2)."""
    pts = dyadic_points(n)
    index = {tuple(p): k for k, p in enumerate(pts.tolist())}
    tris = []
    for i in range(n):
        for j in range(n - i):
            tris.append((index[(i, j)], index[(i + 1, j)], index[(i, j + 1)]))
            if i + j < n - 1:
                tris.append((index[(i + 1, j)], index[(i + 1, j + 1)], index[(i, j + 1)]))
    return np.array(tris, np.int32)


@dataclasses.dataclass(frozen=True, eq=False)
class BasisTable:
    """Basis functions of one configuration at one level (frozen; checks its invariants).

    Attributes:
        key: (W,) int64 the configuration key (canonical local topology).
        faces: (m, 3) int64 the canonical local patch (centre triangle = local (0, 1, 2)).
        points: (P, 2) int32 dyadic points (i, j) on the centre triangle, n = 2**(level-1).
        weights: (P, S) float64, every row sums to 1: point p = weights[p] @ controls.
        tangent_u, tangent_v: (P, S) float64 limit tangent tables (rows sum to 0), or None.
        level: total level L; limit: whether weights are limit positions.

    Example:
        >>> from jaxrtg.subdiv.patches import build_patches
        >>> from jaxrtg.subdiv.rules import loop_step
        >>> from jaxrtg.mesh import icosahedron
        >>> s = loop_step(icosahedron().faces, 12)
        >>> p = build_patches(s.faces, 42, 20)
        >>> t = build_table(p.keys[0], level=3)
        >>> t.weights.shape[0], bool(abs(t.weights.sum(1) - 1).max() < 1e-12)
        (15, True)
    """

    key: np.ndarray
    faces: np.ndarray
    points: np.ndarray
    weights: np.ndarray
    tangent_u: np.ndarray | None
    tangent_v: np.ndarray | None
    level: int
    limit: bool

    def __post_init__(self):
        for name in ("key", "faces", "points", "weights", "tangent_u", "tangent_v"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, readonly(getattr(self, name)))
        n = 2 ** (self.level - 1)
        P = (n + 1) * (n + 2) // 2
        S = int(self.faces.max()) + 1
        if self.weights.shape != (P, S) or self.points.shape != (P, 2):
            raise AssertionError(f"table shape {self.weights.shape} != ({P}, {S})")
        err = np.abs(self.weights.sum(1) - 1.0).max()
        if err > 1e-12:
            raise AssertionError(f"basis table rows do not sum to 1 (worst {err:.3e})")
        for t in (self.tangent_u, self.tangent_v):
            if t is not None and (t.shape != (P, S) or np.abs(t.sum(1)).max() > 1e-9):
                raise AssertionError("tangent table rows do not sum to 0")

    @property
    def nbytes(self) -> int:
        """Bytes of the float32 tables the evaluation uses."""
        count = 1 + (self.tangent_u is not None) + (self.tangent_v is not None)
        return int(self.weights.size * 4 * count)

    def rows(self, ij) -> np.ndarray:
        """Row indices of points (i, j) (array (K, 2))."""
        n = 2 ** (self.level - 1)
        ij = np.asarray(ij, np.int64).reshape(-1, 2)
        i, j = ij[:, 0], ij[:, 1]
        return (i * (n + 1) - i * (i - 1) // 2 + j).astype(np.int64)


def build_table(key, *, level: int, beta: str = "warren", boundary: str = "edge",
                limit: bool = False, tangents: bool = False) -> BasisTable:
    """Build the basis function table of configuration ``key`` by impulse response."""
    key = np.asarray(key, np.int64)
    faces = local_faces(key)
    S = int(faces.max()) + 1
    n = 2 ** (level - 1)
    M = sp.identity(S, format="csr")
    F = faces
    # Corner coordinates of the faces covering the centre triangle, in units of 1/2**k.
    region = np.array([0])
    coords = np.array([[[0, 0], [1, 0], [0, 1]]], np.int64)
    nv = S
    for _ in range(level - 1):
        step = loop_step(F, nv, beta=beta, boundary=boundary)
        M = step.stencil.to_scipy() @ M
        nf = len(F)
        a, b, c = coords[:, 0] * 2, coords[:, 1] * 2, coords[:, 2] * 2
        ab, bc, ca = (a + b) // 2, (b + c) // 2, (c + a) // 2
        region = np.concatenate([region + k * nf for k in range(4)])
        coords = np.concatenate([np.stack(t, 1) for t in ((a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca))])
        F = step.faces.astype(np.int64)
        nv = step.stencil.num_rows
    pts = dyadic_points(n)
    lookup = np.full((n + 1, n + 1), -1, np.int64)
    lookup[coords[..., 0].ravel(), coords[..., 1].ravel()] = F[region].ravel()
    verts = lookup[pts[:, 0], pts[:, 1]]
    if np.any(verts < 0):
        raise AssertionError("dyadic point not found in the subdivided patch")
    tu = tv = None
    if limit or tangents:
        ls = limit_stencil(F, beta=beta, boundary=boundary, num_vertices=nv, rows=verts)
        W = (ls.position.to_scipy() @ M).toarray() if limit else M[verts].toarray()
        if tangents:
            tu = (ls.tangent_u.to_scipy() @ M).toarray()
            tv = (ls.tangent_v.to_scipy() @ M).toarray()
    else:
        W = M[verts].toarray()
    return BasisTable(key=key, faces=faces, points=pts, weights=W, tangent_u=tu, tangent_v=tv,
                      level=int(level), limit=bool(limit))


_MEMORY: dict[tuple, BasisTable] = {}


def table(key, *, level: int, beta: str, boundary: str, limit: bool, tangents: bool,
          cache_dir: str | Path | None = None) -> BasisTable:
    """:func:`build_table` through the in-memory cache and the optional on-disk cache."""
    key = np.asarray(key, np.int64)
    ident = (beta, boundary, bool(limit), bool(tangents), int(level), key.tobytes())
    hit = _MEMORY.get(ident)
    if hit is not None:
        return hit
    path = None
    if cache_dir is not None:
        digest = hashlib.sha1(repr(ident[:5]).encode() + ident[5]).hexdigest()[:20]
        path = Path(cache_dir) / f"loop_{digest}.npz"
        if path.exists():
            z = np.load(path)
            t = BasisTable(key=z["key"], faces=z["faces"], points=z["points"], weights=z["weights"],
                           tangent_u=z["tangent_u"] if tangents else None,
                           tangent_v=z["tangent_v"] if tangents else None,
                           level=int(level), limit=bool(limit))
            if np.array_equal(t.key, key):
                _MEMORY[ident] = t
                return t
    t = build_table(key, level=level, beta=beta, boundary=boundary, limit=limit, tangents=tangents)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        extra = {"tangent_u": t.tangent_u, "tangent_v": t.tangent_v} if tangents else {}
        np.savez(path, key=t.key, faces=t.faces, points=t.points, weights=t.weights, **extra)
    _MEMORY[ident] = t
    return t
