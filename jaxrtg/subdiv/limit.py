"""Limit positions and limit tangents of a level's vertices, as stencil tables (OpenSubdiv's masks).

The mask of a vertex follows its rule at that level (:mod:`jaxrtg.subdiv.refine`), as
``Far::PrimvarRefiner::Limit`` does, so a semi-sharp feature that has not decayed yet is treated
as sharp:

- smooth or dart: catmark 4/9 v + 1/9 per neighbour + 1/36 per face-opposite vertex at valence 4,
  else ``f = 1/(n (n + 5))``, ``e = 4 f``, ``v = 1 - n (e + f)`` (valence 2: the vertex itself);
  loop ``e = 1 / (n + 3 / (8 beta))``, ``v = 1 - n e``;
- crease: 2/3 v + 1/6 per crease neighbour; corner: the vertex; bilinear: the vertex.

Tangents (used for exact limit normals, ``normals="limit"``) follow ``Sdc::Scheme``'s tangent
masks: ``cross(t1, t2)`` points to the side the faces' counter-clockwise order points to. The
tangent masks need each vertex's edges and faces in counter-clockwise order; they are built by a
walk per vertex, so only for the vertices asked for.
"""

from __future__ import annotations

import math

import numpy as np

from jaxrtg.subdiv.refine import CORNER, CREASE, DART, Level, Rules, _beta, _rule, _vertex_edges
from jaxrtg.subdiv.stencil import Stencil


def vertex_rules(level: Level) -> np.ndarray:
    """(V,) int8 rule of every vertex (0 smooth, 1 dart, 2 crease, 3 corner; unused: corner)."""
    off, e, _, _ = _vertex_edges(level)
    owner = np.repeat(np.arange(level.num_vertices), np.diff(off))
    sharp = np.bincount(owner, weights=level.edge_sharpness[e] > 0, minlength=level.num_vertices)
    rule = _rule(level.vertex_sharpness, sharp.astype(np.int64))
    rule[np.diff(off) == 0] = CORNER
    return rule


def limit_positions(level: Level, rows: np.ndarray, rules: Rules) -> Stencil:
    """(R, V) stencil of the limit positions of vertices ``rows``."""
    rows = np.asarray(rows, np.int64)
    V = level.num_vertices
    rule = vertex_rules(level)
    off, e, other, _ = _vertex_edges(level)
    face, _, _ = level.corner_arrays()
    nfaces = np.bincount(level.corners, minlength=V)
    R = len(rows)
    where = np.full(V, -1, np.int64)
    where[rows] = np.arange(R)
    r_rule = rule[rows]
    n = nfaces[rows].astype(np.float64)
    smooth = r_rule <= DART
    if rules.scheme == "bilinear":
        smooth[:] = False
        r_rule = np.full(R, CORNER)
    if rules.scheme == "catmark":
        smooth &= n != 2
    with np.errstate(divide="ignore", invalid="ignore"):
        if rules.scheme == "loop":
            ew = np.where(n == 6, 1.0 / 12.0, 1.0 / (n + 3.0 / (8.0 * _beta(n, rules.beta))))
            fw = np.zeros(R)
            vw = np.where(n == 6, 0.5, 1.0 - ew * n)
        else:
            fw = np.where(n == 4, 1.0 / 36.0, 1.0 / (n * (n + 5.0)))
            ew = np.where(n == 4, 1.0 / 9.0, 4.0 * fw)
            vw = np.where(n == 4, 4.0 / 9.0, 1.0 - n * (ew + fw))
    self_w = np.where(smooth, vw, np.where(r_rule == CREASE, 2.0 / 3.0, 1.0))
    rr, cc, ww = [np.arange(R)], [rows], [self_w]
    owner = np.repeat(np.arange(V), np.diff(off))
    sel = where[owner] >= 0
    r_of = where[owner[sel]]
    on_sharp = level.edge_sharpness[e[sel]] > 0
    edge_w = np.where(smooth[r_of], ew[r_of], np.where((r_rule[r_of] == CREASE) & on_sharp, 1.0 / 6.0, 0.0))
    rr.append(r_of)
    cc.append(other[sel])
    ww.append(edge_w)
    if rules.scheme == "catmark":
        cs = np.flatnonzero(where[level.corners] >= 0)
        r_c = where[level.corners[cs]]
        size = level.face_sizes[face[cs]]
        local = cs - level.offsets[face[cs]]
        opp = level.corners[level.offsets[face[cs]] + (local + 2) % size]
        rr.append(r_c)
        cc.append(opp)
        ww.append(np.where(smooth[r_c], fw[r_c], 0.0))
    return Stencil.from_triplets(np.concatenate(rr), np.concatenate(cc), np.concatenate(ww),
                                 num_rows=R, num_controls=V)


def _stars(level: Level, rows: np.ndarray):
    """Per row vertex: (edge neighbours CCW, faces CCW (corner ids), closed flag); face i lies
    between edge i and edge i + 1, and an open star starts at a boundary edge."""
    face, nxt, prv = level.corner_arrays()
    out = {}
    at = {}
    wanted = set(rows.tolist())
    for c in range(len(level.corners)):
        v = int(level.corners[c])
        if v in wanted:
            out[(v, int(level.corners[nxt[c]]))] = c
            at.setdefault(v, []).append(c)
    stars = []
    for v in rows.tolist():
        cs = at.get(v, [])
        if not cs:
            stars.append(([], [], True))
            continue
        # A corner whose (v, next) edge has no face before it (no half-edge v -> that next's
        # predecessor... i.e. no face holds the half-edge v -> next going the other way round).
        prev_of = {int(level.corners[prv[c]]): c for c in cs}   # face across (v, p) CCW
        start = next((c for c in cs if int(level.corners[nxt[c]]) not in prev_of), None)
        closed = start is None
        start = cs[0] if closed else start
        nbrs, faces_ = [], []
        c = start
        for _ in range(len(cs)):
            nbrs.append(int(level.corners[nxt[c]]))
            faces_.append(c)
            p = int(level.corners[prv[c]])
            c2 = out.get((v, p))
            if c2 is None:              # open: the last edge (v, p) ends the star
                nbrs.append(p)
                break
            if c2 == start:
                break
            c = c2
        stars.append((nbrs, faces_, closed))
    return stars


def limit_tangents(level: Level, rows: np.ndarray, rules: Rules) -> tuple[Stencil, Stencil]:
    """(R, V) stencils of the two limit tangents of vertices ``rows`` (rows sum to 0)."""
    rows = np.asarray(rows, np.int64)
    V = level.num_vertices
    rule = vertex_rules(level)
    es = level.edge_sharpness
    ekey = level.edges[:, 0] * V + level.edges[:, 1]
    face, _, _ = level.corner_arrays()
    r1, c1, w1, r2, c2, w2 = [], [], [], [], [], []
    for r, (v, (nbrs, corners, closed)) in enumerate(zip(rows.tolist(), _stars(level, rows))):
        if not nbrs:
            continue
        lo, hi = np.minimum(v, nbrs), np.maximum(v, nbrs)
        eids = np.searchsorted(ekey, np.asarray(lo, np.int64) * V + hi)
        sharp = es[eids] > 0
        opp = []
        for c in corners:
            f = face[c]
            size = level.offsets[f + 1] - level.offsets[f]
            opp.append(int(level.corners[level.offsets[f] + (c - level.offsets[f] + 2) % size]))
        t1, t2, tv1, tv2 = _tangent_masks(rules, int(rule[v]), len(nbrs), len(corners), sharp)
        for lst_r, lst_c, lst_w, te, tvv in ((r1, c1, w1, t1, tv1), (r2, c2, w2, t2, tv2)):
            ew, fw = te
            lst_r += [r] * (1 + len(nbrs) + len(fw))
            lst_c += [v] + list(nbrs) + opp[:len(fw)]
            lst_w += [tvv] + list(ew) + list(fw)
    R = len(rows)

    def make(r, c, w):
        r, c, w = np.asarray(r, np.int64), np.asarray(c, np.int64), np.asarray(w, np.float64)
        resid = np.bincount(r, weights=w, minlength=R)      # masks sum to 0 up to rounding
        return Stencil.from_triplets(np.concatenate([r, np.arange(R)]), np.concatenate([c, rows]),
                                     np.concatenate([w, -resid]), num_rows=R, num_controls=V,
                                     row_sum=0.0)

    return make(r1, c1, w1), make(r2, c2, w2)


def _tangent_masks(rules: Rules, rule: int, ne: int, nf: int, sharp: np.ndarray):
    """((edge weights (ne,), face weights (nf,)) for t1, the same for t2, vertex weights)."""
    scheme = rules.scheme
    e1, e2, f1, f2 = np.zeros(ne), np.zeros(ne), np.zeros(nf), np.zeros(nf)
    if scheme == "bilinear" or rule == CORNER or (rule <= DART and scheme == "catmark" and nf == 2):
        s = 3.0 if scheme == "loop" else 1.0
        e1[0], e2[min(1, ne - 1)] = s, s
        return (e1, f1 * 0), (e2, f2 * 0), -s, -s
    if rule <= DART:
        n = nf
        if scheme == "loop":
            a = 2.0 * math.pi / n
            e1[:] = np.cos(a * np.arange(n))
            e2[:] = np.sin(a * np.arange(n))
            return (e1, np.zeros(0)), (e2, np.zeros(0)), 0.0, 0.0
        if n == 4:
            e1[:], f1[:] = [4, 0, -4, 0], [1, -1, -1, 1]
            e2[:], f2[:] = [0, 4, 0, -4], [1, 1, -1, -1]
        else:
            th = 2.0 * math.pi / n
            lam = 5.0 / 16.0 + (math.cos(th) + math.cos(th * 0.5) * math.sqrt(2.0 * (9.0 + math.cos(th)))) / 16.0
            fs = 1.0 / (4.0 * lam - 1.0)
            i = np.arange(n)
            e1[:] = 4.0 * np.cos(i * th)
            f1[:] = fs * (np.cos(i * th) + np.cos((i + 1) * th))
            e2[:], f2[:] = np.roll(e1, 1), np.roll(f1, 1)
        return (e1, f1), (e2, f2), 0.0, 0.0
    # Crease: between the first and last sharp edge of the counter-clockwise order.
    idx = np.flatnonzero(sharp)
    c0, c1 = int(idx[0]), int(idx[-1])
    k_int = c1 - c0 - 1
    if scheme == "loop":
        e1[c0], e1[c1] = 1.5, -1.5
        if k_int == 2:
            r3 = 1.73205080756887729352
            v2 = -r3
            e2[c0] = e2[c1] = -r3 * 0.5
            e2[c0 + 1] = e2[c0 + 2] = r3
        elif k_int > 2:
            th = math.pi / (k_int + 1)
            v2 = 0.0
            e2[c0] = e2[c1] = -3.0 * math.sin(th)
            coeff = -3.0 * 2.0 * (math.cos(th) - 1.0)
            for i in range(1, k_int + 1):
                e2[c0 + i] = coeff * math.sin(i * th)
        elif k_int == 1:
            v2 = -3.0
            e2[c0 + 1] = 3.0
        else:
            v2 = -6.0
            e2[c0] = e2[c1] = 3.0
        return (e1, np.zeros(0)), (e2, np.zeros(0)), 0.0, v2
    e1[c0], e1[c1] = 0.5, -0.5
    if k_int == 1:
        v2 = -4.0 / 6.0
        e2[c0], e2[c0 + 1], e2[c1] = -1.0 / 6.0, 4.0 / 6.0, -1.0 / 6.0
        f2[c0], f2[c0 + 1] = 1.0 / 6.0, 1.0 / 6.0
    elif k_int > 1:
        k = float(k_int + 1)
        th = math.pi / k
        ct, st = math.cos(th), math.sin(th)
        den = 1.0 / (k * (3.0 + ct))
        R = (ct + 1.0) / st
        v2 = 4.0 * R * (ct - 1.0) * den
        e2[c0] = e2[c1] = -R * (1.0 + 2.0 * ct) * den
        f2[c0] = st * den
        for i in range(1, int(k)):
            e2[c0 + i] = 4.0 * math.sin(i * th) * den
            f2[c0 + i] = (math.sin(i * th) + math.sin((i + 1) * th)) * den
    else:
        v2 = -6.0
        e2[c0] = e2[c1] = 3.0
    return (e1, f1), (e2, f2), 0.0, v2
