"""Basis function tables: the weights of a patch's control points at its dyadic points.

A table is built by impulse response of the canonical local patch
(:func:`~jaxrtg.subdiv.patches.local_mesh`, tags included): the patch is refined ``steps`` times
with the scheme's own rules (:func:`~jaxrtg.subdiv.refine.refine`, composed as sparse matrices,
which is the same as subdividing one unit impulse per control point), optionally pushed to the
limit with the limit masks, and read at the points of the centre face. Why the local patch
suffices: a point inside the centre face at any level depends only on the centre's corners and
the edges and faces around them, which see their complete neighbourhood in the patch (the rules
of :mod:`~jaxrtg.subdiv.refine` read a vertex's own edges and faces only; Chaikin creasing reads
the edges at the far end of an edge too, which is why the plan runs its initial steps until
Chaikin's semi-sharp creases have decayed); the rim's wrong rules never reach the centre.

All the configurations a plan needs are refined together, as one disjoint mesh. Tables are
cached in memory by (rules, steps, limit, tangents, key) and, with a ``cache_dir``, on disk as
``.npz`` files named by a hash of the same.
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from jaxrtg.subdiv.limit import limit_positions, limit_tangents
from jaxrtg.subdiv.patches import local_mesh
from jaxrtg.subdiv.refine import Rules, level_from_faces, refine
from jaxrtg.subdiv.stencil import readonly


def dyadic_points(n: int, d: int) -> np.ndarray:
    """(P, 2) int32 points (i, j) of a face split in ``n`` segments per side, i-major.

    Triangles (d = 3): ``c0 + i/n (c1 - c0) + j/n (c2 - c0)``, i + j <= n,
    P = (n+1)(n+2)/2. Quads (d = 4): ``(1-u)(1-v) c0 + u (1-v) c1 + u v c2 + (1-u) v c3`` at
    u = i/n, v = j/n, P = (n+1)^2.
    """
    if d == 4:
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        return np.stack([i.ravel(), j.ravel()], 1).astype(np.int32)
    return np.array([(i, j) for i in range(n + 1) for j in range(n + 1 - i)], np.int32).reshape(-1, 2)


def point_rows(ij, n: int, d: int) -> np.ndarray:
    """Row indices in :func:`dyadic_points` of points (i, j) (array (K, 2))."""
    ij = np.asarray(ij, np.int64).reshape(-1, 2)
    i, j = ij[:, 0], ij[:, 1]
    if d == 4:
        return i * (n + 1) + j
    return i * (n + 1) - i * (i - 1) // 2 + j


def dyadic_faces(n: int, d: int) -> np.ndarray:
    """(n^2, d) int32 faces over :func:`dyadic_points` (row indices), oriented like the face:
    triangles for d = 3, quads for d = 4."""
    if d == 4:
        i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        i, j = i.ravel(), j.ravel()
        q = np.stack([point_rows(np.stack(c, 1), n, 4)
                      for c in ((i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1))], 1)
        return q.astype(np.int32)
    tris = []
    for i in range(n):
        for j in range(n - i):
            r = point_rows([(i, j), (i + 1, j), (i, j + 1)], n, 3)
            tris.append(r)
            if i + j < n - 1:
                tris.append(point_rows([(i + 1, j), (i + 1, j + 1), (i, j + 1)], n, 3))
    return np.array(tris, np.int32).reshape(-1, 3)


@dataclasses.dataclass(frozen=True, eq=False)
class BasisTable:
    """Basis functions of one configuration (frozen; checks its invariants).

    Attributes:
        key: (W,) int64 the configuration key (canonical local topology and tags).
        faces: (m, d) int64 the canonical local patch (centre face = local (0, 1, ..., d-1)).
        points: (P, 2) int32 dyadic points (i, j) on the centre face (:func:`dyadic_points`).
        weights: (P, S) float64, every row sums to 1: point p = weights[p] @ controls.
        tangent_u, tangent_v: (P, S) float64 limit tangent tables (rows sum to 0), or None.
        segments: n, the centre face's side is split in n = 2**steps segments.
        limit: whether weights are limit positions.

    Example:
        >>> import jaxrtg
        >>> p = jaxrtg.subdiv.plan(jaxrtg.mesh.cube(quads=True), level=3, scheme="catmark")
        >>> t = p.tables[0]     # a quad next to a valence-3 corner: 2 * 3 + 8 control points
        >>> t.weights.shape, t.segments, bool(abs(t.weights.sum(1) - 1).max() < 1e-12)
        ((25, 14), 4, True)
    """

    key: np.ndarray
    faces: np.ndarray
    points: np.ndarray
    weights: np.ndarray
    tangent_u: np.ndarray | None
    tangent_v: np.ndarray | None
    segments: int
    limit: bool

    def __post_init__(self):
        for name in ("key", "faces", "points", "weights", "tangent_u", "tangent_v"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, readonly(getattr(self, name)))
        d = self.faces.shape[1]
        P = len(dyadic_points(self.segments, d))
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
        return point_rows(ij, self.segments, self.faces.shape[1])


def _children(level, tf: np.ndarray, tco: np.ndarray, d: int, loop: bool):
    """Child faces of tracked faces ``tf`` and their corner coordinates (doubled units)."""
    a = tco * 2
    mids = (a + np.roll(a, -1, axis=1)) // 2                  # mid of side i (corner i -> i+1)
    base = level.offsets[tf]
    kids, coords = [], []
    for i in range(d):
        kids.append(base + i)
        if d == 4:
            centre = a.sum(1) // 4
            coords.append(np.stack([a[:, i], mids[:, i], centre, mids[:, (i - 1) % 4]], 1))
        else:
            coords.append(np.stack([a[:, i], mids[:, i], mids[:, (i - 1) % 3]], 1))
    if loop:
        kids.append(len(level.corners) + tf)
        coords.append(np.stack([mids[:, 0], mids[:, 1], mids[:, 2]], 1))
    return np.concatenate(kids), np.concatenate(coords)


def build_tables(keys, *, d: int, tagged: bool, rules: Rules, steps: int, limit: bool,
                 tangents: bool) -> list[BasisTable]:
    """Tables of configurations ``keys`` (refined together as one disjoint mesh)."""
    n = 2 ** steps
    locs = [local_mesh(np.asarray(k, np.int64), d, tagged) for k in keys]
    sizes = np.array([int(f.max()) + 1 for f, _, _ in locs])
    col0 = np.concatenate([[0], np.cumsum(sizes)])
    face0 = np.concatenate([[0], np.cumsum([len(f) for f, _, _ in locs])])
    faces = np.concatenate([f + col0[i] for i, (f, _, _) in enumerate(locs)])
    nv = int(col0[-1])
    edge_fn = vsharp = None
    if tagged:
        es = np.concatenate([e for _, e, _ in locs])
        a, b = faces, np.roll(faces, -1, axis=1)
        ekey = (np.minimum(a, b) * nv + np.maximum(a, b)).ravel()
        kk, first = np.unique(ekey, return_index=True)
        ev = es.ravel()[first]

        edge_fn = lambda edges: ev[np.searchsorted(kk, edges[:, 0] * nv + edges[:, 1])]  # noqa: E731

        vsharp = np.zeros(nv, np.float32)
        vsharp[faces.ravel()] = np.concatenate([v for _, _, v in locs]).ravel()
    level = level_from_faces(faces.ravel(), np.arange(0, faces.size + 1, d), nv,
                             edge_sharpness=edge_fn, vertex_sharpness=vsharp)
    base = np.array([[0, 0], [1, 0], [1, 1], [0, 1]] if d == 4 else [[0, 0], [1, 0], [0, 1]], np.int64)
    tf = face0[:-1].astype(np.int64)
    tcfg = np.arange(len(keys))
    tco = np.broadcast_to(base, (len(keys), d, 2)).copy()
    loop = rules.scheme == "loop"
    M = None
    for _ in range(steps):
        child, st = refine(level, rules)
        tf, tco = _children(level, tf, tco, d, loop)
        tcfg = np.tile(tcfg, d + loop)
        M = st.to_scipy() if M is None else (st.to_scipy() @ M).tocsr()
        level = child
    if M is None:
        M = sp.identity(nv, format="csr")
    verts = level.corners[level.offsets[tf][:, None] + np.arange(d)[None, :]]
    lut = np.full((len(keys), n + 1, n + 1), -1, np.int64)
    lut[np.repeat(tcfg, d), tco[..., 0].ravel(), tco[..., 1].ravel()] = verts.ravel()
    pts = dyadic_points(n, d)
    rows = lut[:, pts[:, 0], pts[:, 1]]                         # (configs, P)
    if np.any(rows < 0):
        raise AssertionError("dyadic point not found in the refined patch")
    flat = rows.ravel()
    W = (limit_positions(level, flat, rules).to_scipy() @ M).tocsr() if limit else M[flat]
    T = None
    if tangents:
        T = [(t.to_scipy() @ M).tocsr() for t in limit_tangents(level, flat, rules)]
    P = len(pts)
    out = []
    for c, key in enumerate(keys):
        sl = slice(c * P, (c + 1) * P)
        cols = slice(int(col0[c]), int(col0[c + 1]))
        tu, tv = (None, None) if T is None else (T[0][sl][:, cols].toarray(), T[1][sl][:, cols].toarray())
        out.append(BasisTable(key=np.asarray(key, np.int64), faces=locs[c][0], points=pts,
                              weights=W[sl][:, cols].toarray(), tangent_u=tu, tangent_v=tv,
                              segments=n, limit=bool(limit)))
    return out


_MEMORY: dict[tuple, BasisTable] = {}


def tables(keys, *, d: int, tagged: bool, rules: Rules, steps: int, limit: bool, tangents: bool,
           cache_dir: str | Path | None = None) -> tuple[BasisTable, ...]:
    """:func:`build_tables` through the in-memory cache and the optional on-disk cache."""
    head = (rules.scheme, rules.crease_method, rules.beta, int(steps), bool(limit),
            bool(tangents), d, bool(tagged))
    found: dict[int, BasisTable] = {}
    missing = []
    paths = {}
    for i, key in enumerate(keys):
        key = np.asarray(key, np.int64)
        ident = head + (key.tobytes(),)
        hit = _MEMORY.get(ident)
        if cache_dir is not None:
            digest = hashlib.sha1(repr(head).encode() + ident[-1]).hexdigest()[:24]
            path = Path(cache_dir) / f"{rules.scheme}_{digest}.npz"
            paths[i] = path
            if hit is None and path.exists():
                z = np.load(path)
                if np.array_equal(z["key"], key):
                    hit = BasisTable(key=z["key"], faces=z["faces"], points=z["points"],
                                     weights=z["weights"],
                                     tangent_u=z["tangent_u"] if tangents else None,
                                     tangent_v=z["tangent_v"] if tangents else None,
                                     segments=2 ** steps, limit=bool(limit))
                    _MEMORY[ident] = hit
        if hit is None:
            missing.append(i)
        else:
            found[i] = hit
    if missing:
        built = build_tables([keys[i] for i in missing], d=d, tagged=tagged, rules=rules,
                             steps=steps, limit=limit, tangents=tangents)
        for i, t in zip(missing, built):
            found[i] = t
            _MEMORY[head + (t.key.tobytes(),)] = t
    for i, path in paths.items():
        if not path.exists():
            t = found[i]
            path.parent.mkdir(parents=True, exist_ok=True)
            extra = {"tangent_u": t.tangent_u, "tangent_v": t.tangent_v} if tangents else {}
            np.savez(path, key=t.key, faces=t.faces, points=t.points, weights=t.weights, **extra)
    if len(_MEMORY) > 4096:
        _MEMORY.clear()
    return tuple(found[i] for i in range(len(keys)))
