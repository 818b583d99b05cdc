"""One subdivision step of a tagged polygon mesh, as a stencil table (OpenSubdiv's rules).

A :class:`Level` is a polygon mesh with sharpness: every edge and vertex carries a float32
sharpness (0 smooth, 10 or more infinitely sharp, in between semi-sharp), boundary edges are
infinitely sharp. :func:`refine` computes the next level's topology and sharpness and the
stencil table of its vertices over this level's, vectorized over all vertices at once. It is
used for the initial steps on the whole control mesh and, on the canonical local patches, to
build the basis function tables by impulse response (:mod:`jaxrtg.subdiv.tables`).

The rules are OpenSubdiv 3.5's (``Sdc::Scheme``, ``Sdc::Crease``, ``Vtr::Refinement``):

- **rule of a vertex**: corner if its own sharpness is > 0 or more than two incident edges are
  sharp; else smooth, dart or crease for 0, 1 or 2 sharp edges;
- **face point** (catmark, bilinear): the average of the face's vertices;
- **edge point**: smooth mask (catmark: 1/4 each end + 1/4 each new face point; loop: 3/8 each
  end + 1/8 each opposite vertex), crease mask (1/2, 1/2) for a sharp edge whose two children
  stay sharp, and for a sharp edge whose sharpness decays to 0 in this step the blend
  ``s * crease + (1 - s) * smooth`` with ``s`` the edge's sharpness (not clamped, as OpenSubdiv);
- **vertex point**: the mask of the vertex's rule (smooth: catmark (n-2)/n v + 1/n^2 per
  neighbour and per new face point; loop (1 - n beta) v + beta per neighbour; crease: 3/4 v +
  1/8 per crease neighbour; corner: v); when the rule changes in this step (a semi-sharp
  feature decays) the parent and child masks are blended by OpenSubdiv's fractional weight;
- **sharpness**: uniform creasing subtracts 1 (values <= 1 become 0); Chaikin creasing gives
  each child edge 3/4 of its parent's sharpness plus 1/4 of the mean of the other semi-sharp
  edges at its end vertex, minus 1. Sharpness arithmetic is float32, as in OpenSubdiv;
- bilinear: face points, edge midpoints, vertices kept.

Child numbering (the same as OpenSubdiv's uniform refinement): vertex-children first (vertex
``v`` -> ``v``), then face points (``V + f``, catmark and bilinear), then edge points. Child faces:
catmark and bilinear face ``f``'s corner ``c`` (global corner id) becomes quad ``c`` =
(v_i, edge point of side i, face point, edge point of side i - 1); loop corner ``c`` becomes
triangle ``c`` = (v_i, edge point of side i, edge point of side i - 1) and face ``f`` the centre
triangle ``C + f`` (C corners).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.sparse as sp

from jaxrtg.subdiv.stencil import Stencil, readonly

INFINITE = np.float32(10.0)
SCHEMES = ("loop", "catmark", "bilinear")
CREASE_METHODS = ("uniform", "chaikin")
BETAS = ("warren", "loop")

SMOOTH, DART, CREASE, CORNER = 0, 1, 2, 3


@dataclasses.dataclass(frozen=True, eq=False)
class Rules:
    """The options a refinement step needs (frozen; see :func:`jaxrtg.subdiv.plan`)."""

    scheme: str = "catmark"
    crease_method: str = "uniform"
    smooth_triangles: bool = False
    beta: str = "loop"

    def __post_init__(self):
        if self.scheme not in SCHEMES or self.crease_method not in CREASE_METHODS \
                or self.beta not in BETAS:
            raise AssertionError(f"bad refinement rules {self!r}")


@dataclasses.dataclass(frozen=True, eq=False)
class Level:
    """A polygon mesh with sharpness tags (host, NumPy; frozen, checks itself).

    Attributes:
        num_vertices: V.
        corners: (C,) int64 vertex of every face corner, faces contiguous, counter-clockwise.
        offsets: (F + 1,) int64 first corner of every face.
        edges: (E, 2) int64 endpoints ``v0 < v1``, sorted.
        side_edge: (C,) int64 edge of the side from corner ``c`` to the face's next corner.
        edge_faces: (E,) int64 number of faces on each edge (1 on the boundary).
        edge_sharpness: (E,) float32, boundary edges 10 (infinitely sharp).
        vertex_sharpness: (V,) float32.
        hole: (F,) bool faces that are not part of the surface (they still shape it).
    """

    num_vertices: int
    corners: np.ndarray
    offsets: np.ndarray
    edges: np.ndarray
    side_edge: np.ndarray
    edge_faces: np.ndarray
    edge_sharpness: np.ndarray
    vertex_sharpness: np.ndarray
    hole: np.ndarray

    def __post_init__(self):
        for name, dt in (("corners", np.int64), ("offsets", np.int64), ("edges", np.int64),
                         ("side_edge", np.int64), ("edge_faces", np.int64),
                         ("edge_sharpness", np.float32), ("vertex_sharpness", np.float32),
                         ("hole", bool)):
            object.__setattr__(self, name, readonly(getattr(self, name), dt))
        F, E = len(self.offsets) - 1, len(self.edges)
        if self.offsets[0] != 0 or self.offsets[-1] != len(self.corners) or len(self.side_edge) \
                != len(self.corners) or self.edge_sharpness.shape != (E,) or self.hole.shape \
                != (F,) or self.vertex_sharpness.shape != (self.num_vertices,):
            raise AssertionError("inconsistent level arrays")
        if len(self.corners) and (self.corners.min() < 0 or self.corners.max() >= self.num_vertices):
            raise AssertionError("level corner index out of range")

    @property
    def num_faces(self) -> int:
        return int(len(self.offsets) - 1)

    @property
    def face_sizes(self) -> np.ndarray:
        return np.diff(self.offsets)

    def corner_arrays(self):
        """(face (C,), next corner (C,), previous corner (C,)) int64 per corner."""
        size = np.diff(self.offsets)
        face = np.repeat(np.arange(len(size)), size)
        local = np.arange(len(self.corners)) - self.offsets[face]
        nxt = self.offsets[face] + (local + 1) % size[face]
        prv = self.offsets[face] + (local - 1) % size[face]
        return face, nxt, prv

    def dense_faces(self) -> np.ndarray:
        """(F, d) int64 faces when all have size d."""
        d = int(self.face_sizes[0])
        if np.any(self.face_sizes != d):
            raise AssertionError("faces of different sizes")
        return self.corners.reshape(-1, d)


def level_from_faces(corners, offsets, num_vertices: int, *, edge_sharpness=None,
                     vertex_sharpness=None, hole=None) -> Level:
    """A :class:`Level` from face corners; ``edge_sharpness(edges (E, 2)) -> (E,)`` assigns the
    tagged sharpness (default smooth); boundary edges become infinitely sharp."""
    corners = np.asarray(corners, np.int64)
    offsets = np.asarray(offsets, np.int64)
    nv = int(num_vertices)
    size = np.diff(offsets)
    face = np.repeat(np.arange(len(size)), size)
    local = np.arange(len(corners)) - offsets[face]
    nxt = corners[offsets[face] + (local + 1) % size[face]]
    lo, hi = np.minimum(corners, nxt), np.maximum(corners, nxt)
    keys, side_edge = np.unique(lo * max(nv, 1) + hi, return_inverse=True)
    edges = np.stack([keys // max(nv, 1), keys % max(nv, 1)], 1)
    count = np.bincount(side_edge.reshape(-1), minlength=len(keys))
    es = np.zeros(len(keys), np.float32) if edge_sharpness is None \
        else np.asarray(edge_sharpness(edges), np.float32)
    es = np.where(count == 1, INFINITE, es)
    vs = np.zeros(nv, np.float32) if vertex_sharpness is None else np.asarray(vertex_sharpness, np.float32)
    return Level(num_vertices=nv, corners=corners, offsets=offsets, edges=edges,
                 side_edge=side_edge.reshape(-1), edge_faces=count, edge_sharpness=es,
                 vertex_sharpness=vs, hole=np.zeros(len(size), bool) if hole is None else hole)


def decrement(s: np.ndarray) -> np.ndarray:
    """Uniform sharpness subdivision (float32): 0 stays 0, >= 10 stays 10, > 1 loses 1, else 0."""
    s = np.asarray(s, np.float32)
    return np.where(s >= INFINITE, INFINITE, np.where(s > 1, s - np.float32(1), np.float32(0)))


def _vertex_edges(level: Level):
    """CSR of (vertex, incident edge, other end) in edge-id order: (offsets, edge, other, end)
    with ``end`` the vertex's index (0 or 1) in the edge."""
    ev = level.edges
    v = ev.T.reshape(-1)                       # end 0 of every edge, then end 1
    e = np.tile(np.arange(len(ev)), 2)
    end = np.repeat([0, 1], len(ev))
    order = np.lexsort((e, v))
    off = np.concatenate([[0], np.cumsum(np.bincount(v, minlength=level.num_vertices))])
    return off, e[order], ev[e[order], 1 - end[order]], end[order]


def _child_edge_sharpness(level: Level, rules: Rules, vtx) -> np.ndarray:
    """(E, 2) float32 sharpness of the child of edge e at its end j."""
    s = level.edge_sharpness
    out = np.repeat(decrement(s)[:, None], 2, axis=1)
    if rules.crease_method == "uniform":
        return out
    off, e, _, end = vtx
    semi = (s > 0) & (s < INFINITE)
    owner = np.repeat(np.arange(level.num_vertices), np.diff(off))
    total = np.zeros(level.num_vertices, np.float32)
    np.add.at(total, owner[semi[e]], s[e[semi[e]]])            # float32, in vertex-edge order
    count = np.bincount(owner[semi[e]], minlength=level.num_vertices)
    valence = np.diff(off)
    pv = owner                                                 # the end vertex of each child
    pe = e
    ps = s[pe]
    n = count[pv]
    with np.errstate(divide="ignore", invalid="ignore"):
        avg = (total[pv] - ps) / np.maximum(n - 1, 1).astype(np.float32)
    cha = np.float32(0.75) * ps + np.float32(0.25) * avg.astype(np.float32)
    cha = np.where(n > 1, cha, ps).astype(np.float32) - np.float32(1)
    cha = np.where(cha > 0, cha, np.float32(0))
    val = np.where(valence[pv] < 2, decrement(ps), np.where(ps <= 0, np.float32(0),
                   np.where(ps >= INFINITE, INFINITE, cha)))
    out[pe, end] = val
    return out.astype(np.float32)


def _rule(vertex_sharpness: np.ndarray, sharp_edges: np.ndarray) -> np.ndarray:
    return np.where((vertex_sharpness > 0) | (sharp_edges > 2), CORNER,
                    np.minimum(sharp_edges, 2)).astype(np.int8)


def _beta(n: np.ndarray, beta: str) -> np.ndarray:
    """Loop's neighbour weight for valence n (float64), OpenSubdiv's order of operations."""
    n = np.asarray(n, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        if beta == "warren":
            return np.where(n == 3, 3.0 / 16.0, 3.0 / (8.0 * n))
        inv = 1.0 / n
        b = 0.25 * np.cos(np.pi * 2.0 * inv) + 0.375
        return np.where(n == 6, 0.0625, (0.625 - b * b) * inv)


def refine(level: Level, rules: Rules) -> tuple[Level, Stencil]:
    """One uniform subdivision step: (child level, stencil of its vertices over ``level``'s).

    Example:
        >>> lev = level_from_faces([0, 1, 2, 3], [0, 4], 4)        # one quad, all boundary
        >>> child, stencil = refine(lev, Rules(scheme="catmark"))
        >>> child.num_faces, stencil.num_rows, stencil.to_scipy()[4].toarray().tolist()
        (4, 9, [[0.25, 0.25, 0.25, 0.25]])
    """
    V, F, E = level.num_vertices, level.num_faces, len(level.edges)
    scheme = rules.scheme
    loop = scheme == "loop"
    face, nxt, prv = level.corner_arrays()
    size = level.face_sizes
    vtx = _vertex_edges(level)
    v_off, v_edge, v_other, v_end = vtx
    valence = np.diff(v_off)
    owner = np.repeat(np.arange(V), valence)
    nfaces = np.bincount(level.corners, minlength=V)
    es, vs = level.edge_sharpness, level.vertex_sharpness
    ces = _child_edge_sharpness(level, rules, vtx)                 # (E, 2)
    cvs = decrement(vs)
    n_sharp_p = np.bincount(owner, weights=es[v_edge] > 0, minlength=V).astype(np.int64)
    child_sharp_at = ces[v_edge, v_end] > 0                         # per (vertex, edge)
    n_sharp_c = np.bincount(owner, weights=child_sharp_at, minlength=V).astype(np.int64)
    rule_p, rule_c = _rule(vs, n_sharp_p), _rule(cvs, n_sharp_c)
    rule_p[valence == 0] = CORNER              # unused vertices stay where they are
    rule_c[valence == 0] = CORNER
    fp0 = V                                   # first face point (catmark / bilinear)
    ep0 = V if loop else V + F                # first edge point
    nchild = ep0 + E
    rows, cols, wts = [], [], []               # columns < V: parent vertices; V + f: face points

    def add(r, c, w):
        rows.append(np.asarray(r, np.int64).ravel())
        cols.append(np.asarray(c, np.int64).ravel())
        wts.append(np.broadcast_to(np.asarray(w, np.float64), np.shape(r)).ravel())

    # Face points.
    if not loop:
        add(fp0 + face, level.corners, 1.0 / size[face])

    # Edge points. Sides of each edge (its corners), for the face weights.
    er = ep0 + np.arange(E)
    if scheme == "bilinear":
        add(np.repeat(er, 2), level.edges.ravel(), 0.5)
    else:
        side_face = face
        pr = es > 0
        c_sharp = (ces > 0).sum(1)
        crease = pr & (c_sharp == 2)
        blend = np.where(pr & ~crease, es.astype(np.float64), 0.0)   # parent sharpness, unclamped
        if loop:
            vw_s, fw_s = np.full(E, 0.375), np.full(E, 0.125)
        else:
            vw_s, fw_s = np.full(E, 0.25), np.full(E, 0.25)
            if rules.smooth_triangles:
                # Hbr's/OpenSubdiv's "smooth triangle" edge weights next to triangles.
                order = np.argsort(level.side_edge, kind="stable")
                start = np.concatenate([[0], np.cumsum(level.edge_faces)[:-1]])
                two = level.edge_faces == 2
                f0 = side_face[order[start]]
                f1 = side_face[order[np.where(two, start + 1, start)]]
                w0 = np.where(size[f0] == 3, 0.470, 0.25)
                w1 = np.where(size[f1] == 3, 0.470, 0.25)
                use = two & ((size[f0] == 3) | (size[f1] == 3))
                fw_t = 0.5 * (w0 + w1)
                vw_s = np.where(use, 0.5 * (1.0 - 2.0 * fw_t), vw_s)
                fw_s = np.where(use, fw_t, fw_s)
        vw = np.where(crease, 0.5, blend * 0.5 + (1.0 - blend) * vw_s)
        fw = np.where(crease, 0.0, (1.0 - blend) * fw_s)
        add(np.repeat(er, 2), level.edges.ravel(), np.repeat(vw, 2))
        se = level.side_edge
        if loop:
            add(er[se], level.corners[prv], fw[se])        # the vertex opposite the side
        else:
            add(er[se], fp0 + face, fw[se])                # the new face point of each side's face

    # Vertex points: parent mask, child mask, fractional weight.
    vr = np.arange(V)
    if scheme == "bilinear":
        add(vr, vr, 1.0)
    else:
        n = valence.astype(np.float64)
        trans = (rule_p >= CREASE) & (rule_c != rule_p)
        pw = np.ones(V)
        if trans.any():
            pw[trans] = _fractional_weight(level, rules, vtx, ces, cvs)[trans]
        cw = 1.0 - pw

        def mask(rule, sharp_at, coeff):
            smooth = rule <= DART
            with np.errstate(divide="ignore", invalid="ignore"):
                if loop:
                    b = _beta(nfaces, rules.beta)
                    self_s, edge_s, face_s = 1.0 - b * n, b, np.zeros(V)
                else:
                    self_s, edge_s = (n - 2.0) / n, 1.0 / (n * n)
                    face_s = edge_s
            self_w = np.where(smooth, self_s, np.where(rule == CREASE, 0.75, 1.0))
            add(vr, vr, coeff * self_w)
            on = smooth[owner] | ((rule[owner] == CREASE) & sharp_at)
            ew = np.where(smooth[owner], np.broadcast_to(edge_s, (V,))[owner], 0.125)
            add(vr[owner][on], v_other[on], (coeff[owner] * ew)[on])
            if not loop:
                fc = smooth[level.corners]
                add(level.corners[fc], fp0 + face[fc], (coeff * face_s)[level.corners[fc]])

        mask(rule_p, es[v_edge] > 0, pw)
        if trans.any():
            mask(np.where(trans, rule_c, rule_p), child_sharp_at, np.where(trans, cw, 0.0))

    A = sp.csr_matrix((np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(nchild, V + (0 if loop else F)))
    if loop:
        S = A
    else:
        fmat = A[fp0:fp0 + F, :V]
        S = A[:, :V] + A[:, V:] @ fmat
    stencil = Stencil.from_scipy(S)
    return _child_level(level, rules, ces, cvs, face), stencil


def _fractional_weight(level: Level, rules: Rules, vtx, ces, cvs) -> np.ndarray:
    """(V,) OpenSubdiv's ``Crease::ComputeFractionalWeightAtVertex`` (float32 sums), as float64."""
    off, e, _, end = vtx
    V = level.num_vertices
    owner = np.repeat(np.arange(V), np.diff(off))
    ps = level.edge_sharpness[e]
    pv, cv = level.vertex_sharpness, cvs
    vterm = (pv > 0) & (cv <= 0)
    if rules.crease_method == "uniform":
        edge_t = (ps > 0) & (ps <= 1)
    else:
        edge_t = (ps > 0) & (ces[e, end] <= 0)
    total = np.where(vterm, pv, np.float32(0)).astype(np.float32)
    np.add.at(total, owner[edge_t], ps[edge_t])                   # float32, vertex first
    count = vterm.astype(np.int64) + np.bincount(owner[edge_t], minlength=V)
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.where(count > 0, total / np.maximum(count, 1).astype(np.float32), np.float32(0))
    return np.minimum(w.astype(np.float32), np.float32(1)).astype(np.float64)


def _child_level(level: Level, rules: Rules, ces, cvs, face) -> Level:
    V, F, C = level.num_vertices, level.num_faces, len(level.corners)
    loop = rules.scheme == "loop"
    local = np.arange(C) - level.offsets[face]
    size = level.face_sizes
    prev_side = level.offsets[face] + (local - 1) % size[face]
    ep0 = V if loop else V + F
    e_here = ep0 + level.side_edge
    e_prev = ep0 + level.side_edge[prev_side]
    if loop:
        corner_tris = np.stack([level.corners, e_here, e_prev], 1)
        sides = level.side_edge.reshape(-1, 3)
        centre = ep0 + sides
        faces = np.concatenate([corner_tris, centre])
        hole = np.concatenate([level.hole[face], level.hole])
        d = 3
    else:
        faces = np.stack([level.corners, e_here, V + face, e_prev], 1)
        hole = level.hole[face]
        d = 4
    nchild = ep0 + len(level.edges)
    ev = level.edges
    # Sharpness of the children of parent edges, keyed by (parent end vertex, edge point).
    ends = ev.T.reshape(-1)
    epts = np.tile(ep0 + np.arange(len(ev)), 2)
    child_keys = np.minimum(ends, epts) * nchild + np.maximum(ends, epts)
    child_vals = np.concatenate([ces[:, 0], ces[:, 1]])

    def sharpness(edges):
        keys = edges[:, 0] * nchild + edges[:, 1]
        order = np.argsort(child_keys)
        pos = np.searchsorted(child_keys[order], keys)
        pos = np.minimum(pos, len(order) - 1)
        hit = child_keys[order][pos] == keys
        return np.where(hit, child_vals[order][pos], np.float32(0))

    vsharp = np.zeros(nchild, np.float32)
    vsharp[:V] = cvs
    return level_from_faces(faces.reshape(-1), np.arange(0, len(faces) * d + 1, d), nchild,
                            edge_sharpness=sharpness, vertex_sharpness=vsharp, hole=hole)
