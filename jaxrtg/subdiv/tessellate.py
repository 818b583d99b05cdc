"""Host part of adaptive tessellation: per-edge dyadic levels -> crack-free triangles over the
plan's uniform output vertices (see :mod:`jaxrtg.subdiv.adaptive`).

A coarse face is split at the largest level of its sides; each side's points are snapped,
monotonically along the side, to the side's own level (:func:`template`, one cached table of
triangles per level pattern), so the two faces of an edge put the same vertices on it.
"""

from __future__ import annotations

import numpy as np

from jaxrtg.subdiv.layout import Plan
from jaxrtg.subdiv.tables import dyadic_faces, dyadic_points, point_rows
from jaxrtg.subdiv.weld import point_classes

_TEMPLATES: dict[tuple, np.ndarray] = {}


def _snap(t: np.ndarray, q: int) -> np.ndarray:
    """Side parameter t (fine units) snapped to a multiple of q (half-way points go down)."""
    return t if q == 1 else q * ((t + q // 2 - 1) // q)


def template(d: int, steps: int, face_level: int, side_levels: tuple) -> np.ndarray:
    """(T, 3) int64 triangles over the table rows (``dyadic_points(2**steps, d)``) of a face at
    ``face_level`` with its sides snapped to ``side_levels`` (levels counted from the coarse
    mesh, 0..steps; canonical corner order); degenerate triangles dropped. Cached."""
    key = (d, steps, face_level, tuple(side_levels))
    hit = _TEMPLATES.get(key)
    if hit is not None:
        return hit
    nf, r = 2 ** face_level, 2 ** (steps - face_level)
    pts = dyadic_points(nf, d).astype(np.int64)
    kind, par = point_classes(nf, d)
    ij = pts.copy()
    for s, ls in enumerate(side_levels):
        sel = kind == d + s
        t = _snap(par[sel], 2 ** (face_level - ls))
        if d == 4:
            ij[sel] = np.stack([(t, 0 * t), (nf + 0 * t, t), (nf - t, nf + 0 * t), (0 * t, nf - t)][s], 1)
        else:
            ij[sel] = np.stack([(t, 0 * t), (nf - t, t), (0 * t, nf - t)][s], 1)
    rows = point_rows(ij * r, 2 ** steps, d)
    f = dyadic_faces(nf, d)
    tri = f if d == 3 else np.concatenate([f[:, [0, 1, 2]], f[:, [0, 2, 3]]])
    t = rows[tri]
    keep = (t[:, 0] != t[:, 1]) & (t[:, 1] != t[:, 2]) & (t[:, 2] != t[:, 0])
    out = t[keep]
    out.setflags(write=False)
    _TEMPLATES[key] = out
    return out


def _canonical_sides(plan: Plan) -> np.ndarray:
    """(F_k, d) coarse edge of canonical side s of every face."""
    d = plan.face_size
    k = (plan.patches.rotation.astype(np.int64)[:, None] + np.arange(d)[None, :]) % d
    return np.take_along_axis(plan.coarse_side_edge.astype(np.int64), k, 1)


def uniform_owners(plan: Plan) -> np.ndarray:
    """(N,) the coarse face whose table row gives each uniform output vertex in ``evaluate``:
    a coarse vertex's first live face holding it (``weld.vertex_stage``), a group vertex's
    patch (output id ``offset + r * len(patches) + j`` is patch ``j``, row ``rows[r]``)."""
    own = np.full(plan.num_vertices, -1, np.int64)
    live = np.flatnonzero(~plan.coarse_hole)
    first = np.full(int(plan.coarse_faces.max()) + 1, len(plan.coarse_faces), np.int64)
    d = plan.face_size
    np.minimum.at(first, plan.coarse_faces[live].ravel(), np.repeat(live, d))
    own[:len(plan.vertices)] = first[plan.vertices]
    for g in plan.groups:
        n = len(g.patches)
        own[g.offset:g.offset + len(g.rows) * n] = np.tile(g.patches, len(g.rows))
    return own


def tessellate(plan: Plan, levels):
    """Host part: (triangles (M, 3) over compacted vertices, uniform vertex id, owner face and
    table row of every compacted vertex, coarse face of every triangle) for per-edge ``levels``
    (E_k,) in [k, plan.level]."""
    d, k = plan.face_size, plan.initial_steps
    steps = plan.level - k
    lev = np.asarray(levels, np.int64) - k
    live = np.flatnonzero(~plan.coarse_hole)
    sides = lev[_canonical_sides(plan)[live]]                 # (F, d) side levels
    face_level = sides.max(1)
    base = steps + 1
    code = face_level * base ** d + (sides * base ** np.arange(d)[None, :]).sum(1)
    tris, tri_face, tri_rows = [], [], []
    for c in np.unique(code):
        fs = live[code == c]
        s = sides[np.searchsorted(live, fs[0])]
        t = template(d, steps, int(s.max()), tuple(int(x) for x in s))
        tris.append(plan.weld[fs][:, t].reshape(-1, 3))
        tri_face.append(np.repeat(fs, len(t)))
        tri_rows.append(np.broadcast_to(t[None], (len(fs),) + t.shape).reshape(-1, 3))
    tris, tri_face, tri_rows = np.concatenate(tris), np.concatenate(tri_face), np.concatenate(tri_rows)
    # Compact the used uniform vertices with a bitmap (linear time, no sort). A vertex's (face,
    # table row) is its occurrence in the face that evaluates it in ``evaluate`` (its owner,
    # always among the occurrences): on a sharp crease the faces' one-sided limit normals
    # differ, and any other occurrence would give a normal unequal to the uniform one.
    flat = tris.ravel()
    at = np.full(plan.num_vertices, -1, np.int64)
    at[flat] = np.arange(len(flat))
    ids = np.flatnonzero(at >= 0)
    owned = np.flatnonzero(np.repeat(tri_face, 3) == uniform_owners(plan)[flat])
    at[flat[owned]] = owned
    compact = np.zeros(plan.num_vertices, np.int32)
    compact[ids] = np.arange(len(ids), dtype=np.int32)
    first = at[ids]
    return (compact[tris], ids, np.repeat(tri_face, 3)[first], tri_rows.ravel()[first],
            tri_face.astype(np.int32))
