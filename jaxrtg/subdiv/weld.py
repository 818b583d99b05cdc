"""Welding: which patch evaluates each output vertex, and where it lies on the input mesh.

Every tessellation point of every M1 triangle gets a **global key**: the M1 vertex for the three
corners, (M1 edge, position along the edge from its lower-numbered end) for edge points, and
(triangle, point) for interior points. Points with equal keys are one output vertex. Each key has
exactly one **owner**: interior points belong to their triangle; centre triangles own their three
sides; a corner triangle (old vertex first) owns its first side, and its last side when that is a
boundary edge; an old vertex belongs to its first corner triangle, an edge vertex to the first
corner triangle that has it as local vertex 1. The plan checks that every key has one owner.

The M1 vertices' own points are then taken out of the patches (:func:`vertex_stage`): their
owners' table rows, restricted to the vertex's one-ring, become short stencils evaluated like the
initial step. No patch then evaluates a corner, so the patches of a configuration share one
owned-row pattern (two near boundaries), and the groups are few.
"""

from __future__ import annotations

import numpy as np

from jaxrtg.subdiv.stencil import readonly


def point_classes(n: int, pts: np.ndarray) -> np.ndarray:
    """(P,) class of each dyadic point (i, j): 0-2 corner c, 3-5 interior of side s (corner s ->
    s+1), -1 interior of the triangle."""
    i, j = pts[:, 0], pts[:, 1]
    kind = np.full(len(pts), -1)
    kind[(j == 0) & (i > 0) & (i < n)] = 3
    kind[(i + j == n) & (j > 0) & (j < n)] = 4
    kind[(i == 0) & (j > 0) & (j < n)] = 5
    kind[(i == 0) & (j == 0)] = 0
    kind[(i == n) & (j == 0)] = 1
    kind[(i == 0) & (j == n)] = 2
    return kind


def _ownership(F1: np.ndarray, nf0: int, eid: np.ndarray, boundary: np.ndarray):
    """Owned corners and sides per M1 triangle in its natural frame, (F1, 3) bool each."""
    t = np.arange(len(F1))
    corner_tri = t // nf0 < 3
    edge_own = np.zeros((len(F1), 3), bool)
    edge_own[~corner_tri] = True
    edge_own[corner_tri, 0] = True
    edge_own[corner_tri, 2] = boundary[eid[corner_tri, 2]]
    corner_own = np.zeros((len(F1), 3), bool)
    for slot in (0, 1):  # old vertex: its first corner triangle; edge vertex: first with it at 1
        verts = F1[corner_tri, slot]
        tris = t[corner_tri]
        order = np.lexsort((tris, verts))
        first = np.ones(len(order), bool)
        first[1:] = verts[order][1:] != verts[order][:-1]
        corner_own[tris[order[first]], slot] = True
    return corner_own, edge_own


def point_keys(F1: np.ndarray, edges, k3: np.ndarray, nf0: int, n: int):
    """Global key and ownership of every tessellation point.

    Args:
        F1: (T, 3) M1 faces in :func:`~jaxrtg.subdiv.rules.loop_step`'s layout.
        edges: :class:`jaxrtg.mesh.Edges` of F1.
        k3: (T, 3) natural corner index of canonical corner 0, 1, 2 of each triangle.
        nf0: number of input faces.
        n: segments per M1 edge.

    Returns:
        key (T, P) int64 and own (T, P) bool, points in :func:`~jaxrtg.subdiv.tables.dyadic_points`
        order.
    """
    from jaxrtg.subdiv.tables import dyadic_points

    pts = dyadic_points(n).astype(np.int64)
    i, j = pts[:, 0], pts[:, 1]
    kind = point_classes(n, pts)
    V1 = int(F1.max()) + 1
    E1 = edges.num_edges
    eid_nat = edges.face_edges.astype(np.int64)
    C = np.take_along_axis(F1, k3, 1)              # canonical corners
    eid = np.take_along_axis(eid_nat, k3, 1)       # canonical side s = C[s] -> C[s+1]
    T, P = len(F1), len(pts)
    interior = kind < 0
    pint = int(interior.sum())
    key = np.zeros((T, P), np.int64)
    for c in range(3):
        key[:, kind == c] = C[:, [c]]
    for s, par in ((0, i), (1, j), (2, n - j)):     # parameter along side s from C[s]
        cols = kind == 3 + s
        if cols.any():
            forward = (C[:, s] < C[:, (s + 1) % 3])[:, None]
            q = np.where(forward, par[cols][None, :], n - par[cols][None, :])
            key[:, cols] = V1 + eid[:, [s]] * (n - 1) + (q - 1)
    key[:, interior] = V1 + E1 * (n - 1) + np.arange(T)[:, None] * pint + np.arange(pint)[None, :]

    c_nat, e_nat = _ownership(F1, nf0, eid_nat, edges.boundary)
    c_own, e_own = np.take_along_axis(c_nat, k3, 1), np.take_along_axis(e_nat, k3, 1)
    own = np.zeros((T, P), bool)
    own[:, interior] = True
    for c in range(3):
        own[:, kind == c] = c_own[:, [c]]
        own[:, kind == 3 + c] = e_own[:, [c]]
    owners = np.bincount(key[own], minlength=key.max() + 1)
    used = np.zeros(key.max() + 1, bool)
    used[key.ravel()] = True
    if np.any(owners[used] != 1):
        raise AssertionError("welding: a tessellation point has no owner or several")
    return key, own


def source_barycentrics(tri: np.ndarray, point: np.ndarray, k3: np.ndarray, nf0: int,
                        pts: np.ndarray) -> np.ndarray:
    """(N, 3) float64 barycentrics, in input face ``tri % nf0``, of point ``point`` of M1
    triangle ``tri`` (canonical frame ``k3[tri]``)."""
    n = int(pts.max())  # the corner (n, 0) is always a point
    eye = np.eye(3)
    nat = np.zeros((4, 3, 3))  # corners of the 4 M1 triangles of a face, natural frame
    for k in range(3):
        nat[k] = [eye[k], (eye[k] + eye[(k + 1) % 3]) / 2, (eye[k] + eye[(k + 2) % 3]) / 2]
    nat[3] = [(eye[0] + eye[1]) / 2, (eye[1] + eye[2]) / 2, (eye[2] + eye[0]) / 2]
    corners = np.take_along_axis(nat[tri // nf0], k3[tri][:, :, None], 1)
    u = pts[point, 0] / n
    v = pts[point, 1] / n
    return (1 - u - v)[:, None] * corners[:, 0] + u[:, None] * corners[:, 1] + v[:, None] * corners[:, 2]


def vertex_stage(key, own, corner_rows, patches, tables, internal, V1, weld_id, edges):
    """Stencils of the M1 vertices' output points, from their owners' table rows.

    Every stencil runs over the vertex and its M1 neighbours (the support of a vertex point at
    any level and of its limit masks), so the output order of the M1 vertices, grouped by tap
    count, is the same whatever the options.

    Returns ((idx (K, n) internal M1 rows, weights (k, K, n)) per tap count K, with k = 1 or 3
    stacked tables), the (triangle, point) of each of these output vertices, and their count
    (the M1 vertices some face uses); fills ``weld_id[v]``.
    """
    tri, slot = np.nonzero(own[:, corner_rows])
    rows = corner_rows[slot]
    verts = key[tri, rows]
    order = np.argsort(verts)
    tri, rows, verts = tri[order], rows[order], verts[order]
    used = np.zeros(V1, bool)
    used[key[:, corner_rows].ravel()] = True       # input vertices no face uses are dropped
    if not np.array_equal(verts, np.flatnonzero(used)):
        raise AssertionError("welding: an M1 vertex has no owner or several")
    ev = edges.vertices.astype(np.int64)
    src = np.concatenate([ev[:, 0], ev[:, 1], np.arange(V1)])
    dst = np.concatenate([ev[:, 1], ev[:, 0], np.arange(V1)])
    o = np.lexsort((dst, src))
    ring_off = np.concatenate([[0], np.cumsum(np.bincount(src, minlength=V1))])
    ring = dst[o]
    k = 1 if tables[0].tangent_u is None else 3
    wts = []
    for v, t, r in zip(verts.tolist(), tri.tolist(), rows.tolist()):
        tab = tables[patches.config[t]]
        S = tab.weights.shape[1]
        w = np.stack([tab.weights[r]] + ([tab.tangent_u[r], tab.tangent_v[r]] if k == 3 else []))
        cols = ring[ring_off[v]:ring_off[v + 1]]
        at = np.searchsorted(cols, patches.controls[t, :S])
        at = np.minimum(at, len(cols) - 1)
        inside = cols[at] == patches.controls[t, :S]
        if np.any(w[:, ~inside] != 0):
            raise AssertionError(f"M1 vertex {v}: table row reaches outside its one-ring")
        wv = np.zeros((k, len(cols)))
        for j in range(k):
            np.add.at(wv[j], at[inside], w[j, inside])   # wrap-around: repeated points merge
        wts.append(wv)
    lens = np.diff(ring_off)[verts]
    taps, out_tri, out_pt = [], [], []
    pos = 0
    for K in np.unique(lens):
        members = np.flatnonzero(lens == K)       # positions in verts
        idx = ring[ring_off[verts[members]][None, :] + np.arange(K)[:, None]]
        taps.append((readonly(internal[idx], np.int32),
                     readonly(np.stack([wts[m] for m in members], 2), np.float64)))
        weld_id[verts[members]] = pos + np.arange(len(members))
        out_tri.append(tri[members])
        out_pt.append(rows[members])
        pos += len(members)
    return tuple(taps), out_tri, out_pt, pos
