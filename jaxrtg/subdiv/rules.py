"""Loop's rules as stencil tables: one subdivision step, and the limit position/tangent masks.

Everything here works on faces alone (topology) and returns :class:`~jaxrtg.subdiv.stencil.Stencil`
tables; the plan uses :func:`loop_step` for the initial step M0 -> M1 and, on the canonical local
patches, to build the basis function tables by impulse response.

Rules (the same as ``reference/subdiv.py``, written independently there):

- interior edge point: 3/8 (a + b) + 1/8 (c + d); boundary edge point: 1/2 (a + b);
- interior vertex of valence n: (1 - n beta) v + beta * sum of neighbours, ``beta="warren"``
  (3/16 for n = 3, else 3/(8n); libigl) or ``"loop"`` (Loop's original; OpenSubdiv);
- boundary vertex: 3/4 v + 1/8 (b0 + b1); ``boundary="corner"`` pins boundary vertices with two
  neighbours (a single face).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.mesh.topology import edges as mesh_edges
from jaxrtg.subdiv.stencil import Stencil, readonly

BETAS = ("warren", "loop")
BOUNDARIES = ("edge", "corner")


def beta_weight(n, beta: str = "warren"):
    """Neighbour weight of the interior vertex rule for valence ``n`` (scalar or array)."""
    n = np.asarray(n, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        if beta == "warren":
            return np.where(n == 3, 3.0 / 16.0, 3.0 / (8.0 * n))
        if beta == "loop":
            return (5.0 / 8.0 - (3.0 / 8.0 + np.cos(2.0 * np.pi / n) / 4.0) ** 2) / n
    raise InputError(f"beta must be one of {BETAS}, got {beta!r}")


@dataclasses.dataclass(frozen=True, eq=False)
class Step:
    """One Loop step of a triangle mesh, as topology.

    Attributes:
        stencil: (V + E rows) -> V columns: rows ``0..V-1`` are the vertex points, row ``V + e``
            the point on edge ``e``.
        faces: (4F, 3) int32 new faces: block ``k in 0..2`` holds the corner triangles
            ``(f[k], e_k, e_{k-1})``, block 3 the centre triangles ``(e_0, e_1, e_2)``, where
            ``e_i`` is the point on side ``f[i] -> f[i+1]``; face ``t`` lies in input face
            ``t % F``.
        edges: (E, 2) int32 the input edges (``v0 < v1``), edge point ``e`` is new vertex ``V + e``.
        edge_boundary: (E,) bool.
        face_edges: (F, 3) int32 edge of face side i.
    """

    stencil: Stencil
    faces: np.ndarray
    edges: np.ndarray
    edge_boundary: np.ndarray
    face_edges: np.ndarray


def loop_step(faces, num_vertices: int, *, beta: str = "warren", boundary: str = "edge") -> Step:
    """One Loop step as a stencil table (vectorized NumPy; topology only).

    Works on any triangle mesh with edges of one or two faces, including the canonical local
    patches, whose outer vertices may have unusual neighbourhoods: a vertex on a number of
    boundary edges other than 2 keeps its position (such vertices never influence the patch's
    centre, see :mod:`jaxrtg.subdiv.tables`).

    Args:
        faces: (F, 3) int triangles.
        num_vertices: V.
        beta: ``"warren"`` or ``"loop"``.
        boundary: ``"edge"`` or ``"corner"``.

    Returns:
        :class:`Step`.

    Example:
        >>> s = loop_step([[0, 1, 2]], 3)
        >>> s.stencil.num_rows, s.faces.shape
        (6, (4, 3))
    """
    F = np.asarray(faces, np.int64)
    nv, nf = int(num_vertices), len(F)
    e = mesh_edges(F.astype(np.int32))
    ev, ef, fe = e.vertices.astype(np.int64), e.faces.astype(np.int64), e.face_edges.astype(np.int64)
    ne = len(ev)
    bnd = e.boundary

    # Edge points.
    interior = ~bnd
    opp0 = F[ef[:, 0]].sum(1) - ev.sum(1)
    opp1 = np.where(interior, F[np.maximum(ef[:, 1], 0)].sum(1) - ev.sum(1), 0)
    er = nv + np.arange(ne)
    rows = [np.repeat(er, 2), er[interior], er[interior]]
    cols = [ev.ravel(), opp0[interior], opp1[interior]]
    w_end = np.where(bnd, 0.5, 0.375)
    wts = [np.repeat(w_end, 2), np.full(interior.sum(), 0.125), np.full(interior.sum(), 0.125)]

    # Vertex points.
    valence = np.bincount(ev.ravel(), minlength=nv)
    bcount = np.bincount(ev[bnd].ravel(), minlength=nv)
    is_b = bcount > 0
    pinned = (bcount > 0) & (bcount != 2)  # only outer vertices of local patches
    if boundary == "corner":
        pinned |= is_b & (valence == 2)
    elif boundary != "edge":
        raise InputError(f"boundary must be one of {BOUNDARIES}, got {boundary!r}")
    smooth_b = is_b & ~pinned
    inner = (valence > 0) & ~is_b
    b = beta_weight(np.maximum(valence, 1), beta)
    self_w = np.where(inner, 1.0 - valence * b, np.where(smooth_b, 0.75, 1.0))
    rows.append(np.arange(nv))
    cols.append(np.arange(nv))
    wts.append(self_w)
    src = np.concatenate([ev[:, 0], ev[:, 1]])
    dst = np.concatenate([ev[:, 1], ev[:, 0]])
    eb = np.concatenate([bnd, bnd])
    keep = inner[src]
    rows += [src[keep]]
    cols += [dst[keep]]
    wts += [b[src[keep]]]
    keep = smooth_b[src] & eb
    rows += [src[keep]]
    cols += [dst[keep]]
    wts += [np.full(keep.sum(), 0.125)]

    stencil = Stencil.from_triplets(np.concatenate(rows), np.concatenate(cols), np.concatenate(wts),
                                    num_rows=nv + ne, num_controls=nv)
    en = nv + fe
    faces1 = np.concatenate([
        np.stack([F[:, 0], en[:, 0], en[:, 2]], 1),
        np.stack([F[:, 1], en[:, 1], en[:, 0]], 1),
        np.stack([F[:, 2], en[:, 2], en[:, 1]], 1),
        np.stack([en[:, 0], en[:, 1], en[:, 2]], 1),
    ])
    return Step(stencil=stencil, faces=readonly(faces1, np.int32), edges=readonly(ev, np.int32),
                edge_boundary=readonly(bnd), face_edges=readonly(fe, np.int32))


@dataclasses.dataclass(frozen=True, eq=False)
class LimitStencil:
    """Limit masks of some vertices of a Loop mesh.

    Attributes:
        rows: (R,) int32 the vertices the masks are for.
        position: limit positions (rows sum to 1).
        tangent_u, tangent_v: limit tangents (rows sum to 0); ``cross(tangent_u, tangent_v)``
            points to the side the faces' counter-clockwise order points to.
    """

    rows: np.ndarray
    position: Stencil
    tangent_u: Stencil
    tangent_v: Stencil


def _ccw_rings(faces: np.ndarray, which: np.ndarray):
    """CCW neighbour list and closed flag of each vertex in ``which`` (boundary rings start and
    end on the boundary). A Python walk over a half-edge dictionary: local patches may hold
    non-manifold outer vertices, which a global one-ring builder rightly refuses."""
    nxt: dict[tuple[int, int], int] = {}
    out: dict[int, list[int]] = {}
    for a, b, c in np.asarray(faces).tolist():
        for v, p, q in ((a, b, c), (b, c, a), (c, a, b)):
            nxt[(v, p)] = q
            out.setdefault(v, []).append(p)
    rings = []
    for v in which.tolist():
        starts = out.get(v, [])
        if not starts:
            rings.append(([], True))
            continue
        start = next((a for a in starts if (a, v) not in nxt), None)
        closed = start is None
        start = starts[0] if closed else start
        ring, a = [start], start
        while (v, a) in nxt:
            a = nxt[(v, a)]
            if a == start or len(ring) > len(starts) + 1:
                break
            ring.append(a)
        rings.append((ring, closed))
    return rings


def limit_stencil(faces, *, beta: str = "warren", boundary: str = "edge", num_vertices=None,
                  rows=None) -> LimitStencil:
    """Loop limit positions and tangents of the vertices of a triangle mesh, as stencil tables.

    Interior vertex of valence n, CCW ring v_0..v_{n-1}: position (1 - n chi) v + chi sum v_i,
    chi = 1 / (n + 3 / (8 beta)); tangents sum cos(2 pi i/n) v_i and sum sin(2 pi i/n) v_i.
    Boundary vertex, ring v_0..v_k: 2/3 v + 1/6 (v_0 + v_k); tangent along v_0 - v_k; tangent
    across (Hoppe et al. 1994) into the surface: k = 1: v_0 + v_1 - 2v; k = 2: v_1 - v; k >= 3:
    -(sin t (v_0 + v_k) + (2 cos t - 2) sum_{0<i<k} sin(i t) v_i), t = pi/k. A pinned corner
    (``boundary="corner"``) stays put; its tangents are the chords v_0 - v and v_1 - v.

    Args:
        faces: (F, 3) int consistently oriented triangles (e.g. ``plan.m1_faces`` for QAS).
        beta, boundary: the scheme's options.
        num_vertices: V (default ``faces.max() + 1``).
        rows: vertices to build masks for (default all).

    Returns:
        :class:`LimitStencil`.

    Example:
        >>> from jaxrtg.mesh import octahedron
        >>> m = octahedron()
        >>> ls = limit_stencil(m.faces)
        >>> ls.position.apply(m.vertices).shape
        (6, 3)
    """
    F = np.asarray(faces, np.int64)
    nv = int(F.max()) + 1 if num_vertices is None else int(num_vertices)
    rows = np.arange(nv) if rows is None else np.asarray(rows, np.int64)
    pr, pc, pw, ur, uc, uw, vr, vc, vw = ([] for _ in range(9))
    for r, (v, (ring, closed)) in enumerate(zip(rows.tolist(), _ccw_rings(F, rows))):
        if not ring:
            pr.append(r); pc.append(v); pw.append(1.0)
            continue
        ring = np.asarray(ring)
        if closed:
            n = len(ring)
            chi = 1.0 / (n + 3.0 / (8.0 * float(beta_weight(n, beta))))
            ang = 2 * np.pi * np.arange(n) / n
            pos = [(v, 1 - n * chi)] + [(int(u), chi) for u in ring]
            tu = list(zip(ring.tolist(), np.cos(ang)))
            tv = list(zip(ring.tolist(), np.sin(ang)))
        else:
            k = len(ring) - 1
            if boundary == "corner" and k == 1:
                pos = [(v, 1.0)]
                tu = [(int(ring[0]), 1.0), (v, -1.0)]
                tv = [(int(ring[1]), 1.0), (v, -1.0)]
            else:
                pos = [(v, 2.0 / 3.0), (int(ring[0]), 1.0 / 6.0), (int(ring[-1]), 1.0 / 6.0)]
                tu = [(int(ring[0]), 1.0), (int(ring[-1]), -1.0)]
                if k == 1:
                    tv = [(int(ring[0]), 1.0), (int(ring[1]), 1.0), (v, -2.0)]
                elif k == 2:
                    tv = [(int(ring[1]), 1.0), (v, -1.0)]
                else:
                    t = math.pi / k
                    s = math.sin(t)
                    c = 2 * math.cos(t) - 2
                    tv = [(int(ring[0]), -s), (int(ring[-1]), -s)]
                    tv += [(int(u), -c * math.sin(i * t)) for i, u in enumerate(ring[1:-1], 1)]
                    # The mask sums to zero analytically; put the rounding residue on v.
                    tv.append((v, -sum(w for _, w in tv)))
        for lst_r, lst_c, lst_w, taps in ((pr, pc, pw, pos), (ur, uc, uw, tu), (vr, vc, vw, tv)):
            for col, w in taps:
                lst_r.append(r); lst_c.append(col); lst_w.append(w)
    R = len(rows)

    def make(r, c, w, total):
        return Stencil.from_triplets(np.asarray(r, np.int64), np.asarray(c, np.int64),
                                     np.asarray(w, np.float64), num_rows=R, num_controls=nv,
                                     row_sum=total)

    # Tangent rows of the cosine/sine masks sum to zero only up to rounding: recentre them.
    def tangent(r, c, w):
        r, c, w = np.asarray(r, np.int64), np.asarray(c, np.int64), np.asarray(w, np.float64)
        resid = np.bincount(r, weights=w, minlength=R)
        r = np.concatenate([r, np.arange(R)])
        c = np.concatenate([c, rows])
        w = np.concatenate([w, -resid])
        return make(r, c, w, 0.0)

    return LimitStencil(rows=readonly(rows, np.int32), position=make(pr, pc, pw, 1.0),
                        tangent_u=tangent(ur, uc, uw), tangent_v=tangent(vr, vc, vw))
