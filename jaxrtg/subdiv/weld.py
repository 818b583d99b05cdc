"""Welding: which patch evaluates each output vertex, and where it lies on the control mesh.

Every dyadic point of every coarse face gets a **global key**: the coarse vertex for the
corners, (coarse edge, position along the edge from its lower-numbered end) for side points,
and (face, point) for interior points. Points with equal keys are one output vertex. Each key
has exactly one **owner** among the faces that are not holes, chosen so that the patches of one
configuration share one owned-point pattern (two near boundaries and holes):

- a quad (natural corner order: the child of an old vertex first) owns its sides 0 and 1, and
  its side 3 when no output face lies across it (boundary or hole); side 2 is its sibling's;
- a loop corner triangle owns its side 0, and its side 2 when no output face lies across it;
  side 1 belongs to the centre triangle, which owns its three sides.

The coarse vertices' own points are taken out of the patches (:func:`vertex_stage`): an owner's
table row, restricted to the vertex's star (the vertices of its incident faces), becomes a short
stencil evaluated like the initial steps. No patch then evaluates a corner, so the groups are few.
"""

from __future__ import annotations

import numpy as np

from jaxrtg.subdiv.stencil import Stencil
from jaxrtg.subdiv.tables import dyadic_points


def point_classes(n: int, d: int) -> tuple[np.ndarray, np.ndarray]:
    """(kind (P,), param (P,)) of every dyadic point: kind 0..d-1 corner c, d..2d-1 interior of
    side s (corner s -> s+1), -1 inside; param the position along the side from corner s."""
    pts = dyadic_points(n, d).astype(np.int64)
    i, j = pts[:, 0], pts[:, 1]
    kind = np.full(len(pts), -1)
    par = np.zeros(len(pts), np.int64)
    if d == 4:
        sides = [(j == 0, i), (i == n, j), (j == n, n - i), (i == 0, n - j)]
        corners = [(0, 0), (n, 0), (n, n), (0, n)]
    else:
        sides = [(j == 0, i), (i + j == n, j), (i == 0, n - j)]
        corners = [(0, 0), (n, 0), (0, n)]
    for s, (on, t) in enumerate(sides):
        sel = on & (t > 0) & (t < n)
        kind[sel] = d + s
        par[sel] = t[sel]
    for c, (ci, cj) in enumerate(corners):
        kind[(i == ci) & (j == cj)] = c
    return kind, par


def point_keys(faces: np.ndarray, side_edge: np.ndarray, edges: np.ndarray, rotation: np.ndarray,
               n: int, num_vertices: int) -> np.ndarray:
    """(F, P) int64 global key of every dyadic point (points in the canonical corner order
    given by ``rotation``)."""
    F = np.asarray(faces, np.int64)
    nf, d = F.shape
    kind, par = point_classes(n, d)
    k = (rotation.astype(np.int64)[:, None] + np.arange(d)[None, :]) % d
    C = np.take_along_axis(F, k, 1)                                    # canonical corners
    eid = np.take_along_axis(side_edge.reshape(nf, d), k, 1)           # canonical side s
    E = len(edges)
    key = np.zeros((nf, len(kind)), np.int64)
    for c in range(d):
        key[:, kind == c] = C[:, [c]]
    for s in range(d):
        cols = kind == d + s
        if cols.any():
            forward = (C[:, s] < C[:, (s + 1) % d])[:, None]
            q = np.where(forward, par[cols][None, :], n - par[cols][None, :])
            key[:, cols] = num_vertices + eid[:, [s]] * (n - 1) + (q - 1)
    inside = kind < 0
    m = int(inside.sum())
    key[:, inside] = num_vertices + E * (n - 1) + np.arange(nf)[:, None] * m + np.arange(m)[None, :]
    return key


def side_owners(faces: np.ndarray, side_edge: np.ndarray, hole: np.ndarray, *,
                natural: int) -> np.ndarray:
    """(F, d) bool: the natural sides each face evaluates (see the module docstring)."""
    nf, d = np.shape(faces)
    se = side_edge.reshape(nf, d)
    out_faces = np.bincount(se[~hole].ravel(), minlength=int(se.max()) + 1)
    open_side = out_faces[se] < 2          # no other output face across the side
    own = np.zeros((nf, d), bool)
    if d == 4:
        own[:, 0] = own[:, 1] = True
        own[:, 3] = open_side[:, 3]
    else:
        corner_tri = np.arange(nf) < natural
        own[corner_tri, 0] = True
        own[corner_tri, 2] = open_side[corner_tri, 2]
        own[~corner_tri] = True
    return own


def canonical_owned(own_side: np.ndarray, rotation: np.ndarray, n: int, hole: np.ndarray) -> np.ndarray:
    """(F, P) owned points in the canonical (rotated) frame from natural-side ownership."""
    nf, d = own_side.shape
    kind, _ = point_classes(n, d)
    k = (rotation.astype(np.int64)[:, None] + np.arange(d)[None, :]) % d
    side = np.take_along_axis(own_side, k, 1)
    own = np.zeros((nf, len(kind)), bool)
    own[:, kind < 0] = True
    for s in range(d):
        own[:, kind == d + s] = side[:, [s]]
    own[hole] = False
    return own


def check_owners(key: np.ndarray, own: np.ndarray, hole: np.ndarray, corner_cols: np.ndarray) -> None:
    """Every non-corner point of an output face has exactly one owner."""
    live = ~hole
    cols = np.setdiff1d(np.arange(key.shape[1]), corner_cols)
    k = key[live][:, cols]
    owners = np.bincount(key[own], minlength=key.max() + 1)
    if np.any(owners[k.ravel()] != 1):
        raise AssertionError("welding: a tessellation point has no owner or several")


def vertex_stage(faces, hole, patches, tables, corner_rows, num_vertices: int):
    """Stencils of the coarse vertices' output points from an owner's table rows.

    Every stencil runs over the vertex's star (the vertices of its incident faces: the support
    of a vertex point at any level and of its limit masks), so the output order of the coarse
    vertices is the same whatever the options: the vertices some output face uses, sorted by
    star size, then by id.

    Returns (vertex ids (n,) in output order, position Stencil (n rows over coarse vertices),
    tangent Stencils (two) or None, owner face (n,), owner corner point row (n,)).
    """
    F = np.asarray(faces, np.int64)
    nf, d = F.shape
    V = int(num_vertices)
    live = np.flatnonzero(~hole)
    # Owner: the first output face (and its canonical corner) holding the vertex.
    rot = patches.rotation.astype(np.int64)
    cf = np.repeat(live, d)
    cslot = np.tile(np.arange(d), len(live))
    nat = (rot[cf] + cslot) % d
    cv = F[cf, nat]
    order = np.lexsort((cslot, cf, cv))
    first = np.ones(len(order), bool)
    first[1:] = cv[order][1:] != cv[order][:-1]
    verts, owner, slot = cv[order][first], cf[order][first], cslot[order][first]
    # Stars: all vertices of all faces (holes included) around each vertex.
    pk = np.unique(np.repeat(F, d, axis=1).ravel() * V + np.tile(F, (1, d)).ravel())
    s_off = np.concatenate([[0], np.cumsum(np.bincount(pk // V, minlength=V))])
    star = pk % V
    size = np.diff(s_off)[verts]
    out_order = np.lexsort((verts, size))
    verts, owner, slot = verts[out_order], owner[out_order], slot[out_order]
    k = 1 if tables[0].tangent_u is None else 3
    n = len(verts)
    cfg = patches.config[owner].astype(np.int64)
    Smax = max(t.weights.shape[1] for t in tables)
    W = np.zeros((k, n, Smax))
    for c in np.unique(cfg):                       # each owner's table row at its corner
        sel = np.flatnonzero(cfg == c)
        tab = tables[c]
        S = tab.weights.shape[1]
        r = corner_rows[slot[sel]]
        for j, t in enumerate([tab.weights, tab.tangent_u, tab.tangent_v][:k]):
            W[j, sel, :S] = t[r]
    ctrl = patches.controls[owner, :Smax]          # (n, Smax), -1 padded
    # Every (row, star vertex) pair gets the weight of that vertex in the owner's row, or 0.
    sizes = np.diff(s_off)[verts]
    row_of = np.repeat(np.arange(n), sizes)
    start = np.repeat(s_off[verts], sizes)
    cols = star[start + np.arange(len(row_of)) - np.repeat(np.cumsum(sizes) - sizes, sizes)]
    have = ctrl >= 0
    ck = (np.arange(n)[:, None] * V + ctrl)[have]
    order = np.argsort(ck)
    at = np.minimum(np.searchsorted(ck[order], row_of * V + cols), len(ck) - 1)
    found = ck[order][at] == row_of * V + cols
    flat = np.flatnonzero(have.ravel())[order][at]          # index into (n, Smax)
    vals = np.where(found[None, :], W.reshape(k, -1)[:, flat], 0.0)
    # The rows' weights outside the star must vanish (a vertex point depends on its star only).
    in_star = np.zeros(n * Smax, bool)
    in_star[flat[found]] = True
    if np.any(W.reshape(k, -1)[:, ~in_star] != 0):
        raise AssertionError("coarse vertex: table row reaches outside its star")
    rows_r = [row_of] * k
    rows_c = [cols] * k
    rows_w = [vals[j] for j in range(k)]
    nrow = n

    def make(j, row_sum):
        return Stencil.from_triplets(rows_r[j], rows_c[j], rows_w[j], num_rows=nrow,
                                     num_controls=V, row_sum=row_sum, keep_zeros=True)

    pos = make(0, 1.0)
    tan = (make(1, 0.0), make(2, 0.0)) if k == 3 else None
    return verts, pos, tan, owner, corner_rows[slot]
