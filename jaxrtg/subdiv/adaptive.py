"""Adaptive tessellation: every coarse face at its own dyadic level, crack-free (Pacific Graphics
2010's use of the tables: dyadic coordinates map to table entries).

Each coarse edge e (an edge of the plan's coarse mesh M_k) gets a level ``l_e`` in
``[k, plan.level]``: it is split into ``2**(l_e - k)`` segments. A coarse face is tessellated
at the largest level of its sides, and each side's points are snapped, monotonically along the
side, to the side's own level, so the two faces of an edge put the same vertices on it (no
T-junctions) and no triangle flips. Every output vertex is a dyadic point of the plan's tables,
i.e. one of the uniform output vertices of the plan, evaluated from its table row: the same
value as ``evaluate`` gives at that parameter. Only the vertices the tessellation uses are
evaluated.

Per frame: the criteria (projected edge length in pixels from a :class:`jaxrtg.scene.Camera`,
and a flatness criterion: the distance of each edge's midpoint on the surface from its chord, in
pixels with a camera, else in the vertices' units) give the levels on the host; faces are
bucketed by level pattern (one cached template of table rows per pattern), the used vertices
are compacted, and one jit program gathers their table rows and control points. The program's
shapes are static: the vertex count is padded to a power of two, so a new program is compiled
only when the count crosses one.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.subdiv.evaluate import _coarse, _device, _shading_normals, _unit, check_vertex_frames
from jaxrtg.subdiv.plan import Plan
from jaxrtg.subdiv.tables import dyadic_faces, dyadic_points, point_rows
from jaxrtg.subdiv.weld import point_classes


class Tessellation(NamedTuple):
    """Output of :func:`adaptive`.

    Attributes:
        positions: (N, 3) jax.Array, the vertices' dtype and units.
        normals: (N, 3) jax.Array unit normals (the plan's kind; None for ``normals="none"``).
        faces: (M, 3) int32 NumPy triangles over ``positions``, oriented like the input.
        levels: (E_k,) int32 NumPy level of every coarse edge (``plan.coarse_edges``).
        vertex_ids: (N,) int64 NumPy the uniform output vertex (of ``evaluate(plan, ...)``)
            each vertex equals.
        coarse_face: (M,) int32 NumPy the coarse face (``plan.coarse_faces``) of each triangle;
            its level is the largest of its sides' levels.
    """

    positions: jax.Array
    normals: jax.Array
    faces: np.ndarray
    levels: np.ndarray
    vertex_ids: np.ndarray
    coarse_face: np.ndarray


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
    # Compact the used uniform vertices with a bitmap (linear time, no sort); any occurrence of
    # a vertex gives its (face, table row).
    flat = tris.ravel()
    at = np.full(plan.num_vertices, -1, np.int64)
    at[flat] = np.arange(len(flat))
    ids = np.flatnonzero(at >= 0)
    compact = np.zeros(plan.num_vertices, np.int32)
    compact[ids] = np.arange(len(ids), dtype=np.int32)
    first = at[ids]
    return (compact[tris], ids, np.repeat(tri_face, 3)[first], tri_rows.ravel()[first],
            tri_face.astype(np.int32))


def _tables(plan: Plan):
    """Stacked (configs * P, S, j) weights (j = 1, or 3 with the tangents) and the control
    points (F_k, S) of every face, zero-padded to the largest support."""
    S = max(t.weights.shape[1] for t in plan.tables)
    P = plan.weld.shape[1]
    j = 3 if plan.normals == "limit" else 1
    W = np.zeros((len(plan.tables), P, S, j))
    for c, t in enumerate(plan.tables):
        s = t.weights.shape[1]
        W[c, :, :s, 0] = t.weights
        if j == 3:
            W[c, :, :s, 1], W[c, :, :s, 2] = t.tangent_u, t.tangent_v
    ctrl = plan.patches.controls[:, :S]
    return W.reshape(-1, S, j), ctrl


def _subset(plan: Plan, v, face, row):
    """(positions, normals) (n, 3) of the table rows ``row`` of faces ``face`` (n,)."""
    dev = _device(plan)
    W, ctrl = _tables(plan)
    P = plan.weld.shape[1]
    S, j = W.shape[1], W.shape[2]
    cfg = np.maximum(plan.patches.config, 0).astype(np.int64)
    internal_ctrl = jnp.asarray(dev.internal[np.maximum(ctrl, 0)], jnp.int32)
    flat = jnp.asarray(cfg, jnp.int32)[face] * P + row
    w = jnp.asarray(W.reshape(len(W), S * j), v.dtype)[flat].reshape(-1, S, j)   # (n, S, j)
    idx = internal_ctrl[face]                                                      # (n, S)
    p1, inv_s = _coarse(dev, v)

    def weighted(x, k):
        # One 1-D gather per control point, unrolled: XLA's CPU gather of rows by an (n, S)
        # index array is an order of magnitude slower (measured 185 vs 38 ms at n = 262144).
        acc = None
        for c in range(S):
            term = w[:, c, k][:, None] * x[idx[:, c]]
            acc = term if acc is None else acc + term
        return acc

    if plan.normals == "none":
        return weighted(p1, 0), None
    if plan.normals == "limit":
        o = [weighted(p1, k) for k in range(3)]
        return o[0], _unit(jnp.cross(o[1] * inv_s, o[2] * inv_s))
    o = weighted(jnp.concatenate([p1, _shading_normals(dev, p1, inv_s)], axis=1), 0)
    return o[:, :3], _unit(o[:, 3:])


def _coarse_natural(plan: Plan, v):
    """(V_k, 3) coarse positions in the coarse mesh's own vertex order."""
    dev = _device(plan)
    return _coarse(dev, v)[0][dev.internal]


_subset_jit = jax.jit(_subset, static_argnums=0)
_coarse_jit = jax.jit(_coarse_natural, static_argnums=0)


def evaluate_points(plan: Plan, vertices, face, row):
    """(positions, normals) (n, 3) of table rows ``row`` of coarse faces ``face`` (the uniform
    output vertex ``plan.weld[face, row]``), each from its own table row (a gather per point;
    for a few points, e.g. the edges' midpoints); the count is padded to a power of two for the
    jit program and the padding sliced off."""
    face, row = np.asarray(face, np.int64), np.asarray(row, np.int64)
    n = len(face)
    cap = max(256, 1 << int(np.ceil(np.log2(max(n, 1)))))
    live = int(np.flatnonzero(~plan.coarse_hole)[0])
    pf = np.full(cap, live, np.int32)
    pr = np.zeros(cap, np.int32)
    pf[:n], pr[:n] = face, row
    pos, nrm = _subset_jit(plan, vertices, jnp.asarray(pf), jnp.asarray(pr))
    return pos[:n], None if nrm is None else nrm[:n]


def _grid_rows(plan: Plan, level: int) -> np.ndarray:
    """Table rows of the points of a face's grid at ``level`` (counted from the coarse mesh)."""
    d, steps = plan.face_size, plan.level - plan.initial_steps
    r = 2 ** (steps - level)
    return point_rows(dyadic_points(2 ** level, d).astype(np.int64) * r, 2 ** steps, d)


def _buckets(plan: Plan, v, layout, faces, select):
    """Positions and normals of the selected points of bucketed faces (jit, ``layout`` static).

    ``layout``: ((config, level, capacity), ...); ``faces``: the buckets' faces concatenated,
    each bucket padded to its capacity; ``select``: (m,) rows of the buckets' concatenated
    (points x capacity) outputs. Per bucket one gather of the control points and one matmul
    with the table rows of its level's grid, as in ``evaluate``."""
    dev = _device(plan)
    p1, inv_s = _coarse(dev, v)
    limit = plan.normals == "limit"
    if plan.normals == "shading":
        x_all = jnp.concatenate([p1, _shading_normals(dev, p1, inv_s)], axis=1)
    else:
        x_all = p1
    controls = plan.patches.controls
    outs, start = [], 0
    for cfg, level, cap in layout:
        tab = plan.tables[cfg]
        S = tab.weights.shape[1]
        rows = _grid_rows(plan, level)
        w = tab.weights[rows]
        if limit:
            w = np.concatenate([w, tab.tangent_u[rows], tab.tangent_v[rows]])
        fb = faces[start:start + cap]
        start += cap
        table = jnp.asarray(dev.internal[np.maximum(controls[:, :S], 0)].T, jnp.int32)  # (S, F_k)
        x = x_all[table[:, fb]]                                                 # (S, cap, C)
        o = jnp.dot(jnp.asarray(w, v.dtype), x.reshape(S, -1), precision=jax.lax.Precision.HIGHEST)
        C = x_all.shape[1]
        if limit:
            o = o.reshape(3, -1, C)
            outs.append(jnp.concatenate([o[0], o[1], o[2]], axis=1))           # (P cap, 9)
        else:
            outs.append(o.reshape(-1, C))
    allo = jnp.concatenate(outs)[select]
    if plan.normals == "none":
        return allo, None
    if limit:
        return allo[:, :3], _unit(jnp.cross(allo[:, 3:6] * inv_s, allo[:, 6:9] * inv_s))
    return allo[:, :3], _unit(allo[:, 3:])


_buckets_jit = jax.jit(_buckets, static_argnums=(0, 2))


def evaluate_buckets(plan: Plan, vertices, face_level, face, row):
    """(positions, normals) of uniform vertices given by an owner (face, table row) each, the
    faces evaluated at their own levels (``face_level`` (F_k,), counted from the coarse mesh)
    in (configuration, level) buckets; bucket capacities and the point count are padded to
    powers of two (a new jit program only when one crosses a power of two)."""
    d, steps = plan.face_size, plan.level - plan.initial_steps
    cfg = plan.patches.config.astype(np.int64)
    uf = np.unique(face)
    key = cfg[uf] * (steps + 1) + face_level[uf]
    order = np.argsort(key, kind="stable")
    uf, key = uf[order], key[order]
    bkeys, first, counts = np.unique(key, return_index=True, return_counts=True)
    layout, faces, slot_of = [], [], np.zeros(len(plan.coarse_faces), np.int64)
    out_off, bucket_of = [], np.zeros(len(plan.coarse_faces), np.int64)
    total = 0
    for b, (k, f0, cnt) in enumerate(zip(bkeys, first, counts)):
        c, lv = int(k // (steps + 1)), int(k % (steps + 1))
        cap = 1 << int(np.ceil(np.log2(cnt)))
        members = uf[f0:f0 + cnt]
        padded = np.full(cap, members[0], np.int64)
        padded[:cnt] = members
        layout.append((c, lv, cap))
        faces.append(padded)
        slot_of[members] = np.arange(cnt)
        bucket_of[members] = b
        out_off.append(total)
        total += len(_grid_rows(plan, lv)) * cap
    # Grid row of each point in its face's level grid.
    lv = face_level[face]
    pts = dyadic_points(2 ** steps, d).astype(np.int64)[row]
    r = 2 ** (steps - lv)
    q = point_rows(pts // r[:, None], 2 ** lv, d) if np.all(pts % r[:, None] == 0) else None
    if q is None:
        raise AssertionError("a tessellation point is not on its face's grid")
    b = bucket_of[face]
    caps = np.array([cap for _, _, cap in layout])
    select = np.asarray(out_off)[b] + q * caps[b] + slot_of[face]
    n = len(select)
    m = 1 << int(np.ceil(np.log2(max(n, 1))))
    sel = np.zeros(max(m, 256), np.int32)
    sel[:n] = select
    pos, nrm = _buckets_jit(plan, vertices, tuple(layout), jnp.asarray(np.concatenate(faces), jnp.int32),
                            jnp.asarray(sel))
    return pos[:n], None if nrm is None else nrm[:n]


def _pixels(camera, points: np.ndarray):
    xy, depth = camera.project(jnp.asarray(points, jnp.float32))
    return np.asarray(xy, np.float64), np.asarray(depth, np.float64)


def edge_levels(plan: Plan, vertices, *, camera=None, edge_pixels=None, max_error=None,
                max_level=None) -> np.ndarray:
    """(E_k,) int32 level of every coarse edge from the criteria (see :func:`adaptive`)."""
    k = plan.initial_steps
    top = plan.level if max_level is None else int(max_level)
    steps = top - k
    E = plan.coarse_edges.astype(np.int64)
    p1 = np.asarray(_coarse_jit(plan, vertices), np.float64)
    need = np.zeros(len(E))
    if edge_pixels is not None:
        xy, depth = _pixels(camera, p1)
        visible = (depth[E[:, 0]] > 0) | (depth[E[:, 1]] > 0)
        length = np.linalg.norm(xy[E[:, 0]] - xy[E[:, 1]], axis=1)
        seg = np.where(visible, length / float(edge_pixels), 0.0)
        need = np.maximum(need, np.log2(np.maximum(seg, 1.0)))
    if max_error is not None and plan.level > k:
        n = plan.segments
        d = plan.face_size
        face, side = _edge_sides(plan)
        kind, par = point_classes(n, d)
        rows = np.array([np.flatnonzero((kind == d + s) & (par == n // 2))[0] for s in range(d)])
        mid, _ = evaluate_points(plan, vertices, face, rows[side])
        mid = np.asarray(mid, np.float64)
        if camera is not None:
            a, _ = _pixels(camera, p1[E[:, 0]])
            b, _ = _pixels(camera, p1[E[:, 1]])
            m, depth = _pixels(camera, mid)
            dev = np.where(depth > 0, np.linalg.norm(m - (a + b) / 2, axis=1), 0.0)
        else:
            dev = np.linalg.norm(mid - (p1[E[:, 0]] + p1[E[:, 1]]) / 2, axis=1)
        # A curve's distance to its chord falls 4x per halving: log4(dev / tol) more levels.
        need = np.maximum(need, 0.5 * np.log2(np.maximum(dev / float(max_error), 1.0)))
    return (k + np.clip(np.ceil(need - 1e-9), 0, steps)).astype(np.int32)


def _edge_sides(plan: Plan):
    """(face, canonical side) of one output face holding each coarse edge."""
    live = np.flatnonzero(~plan.coarse_hole)
    cs = _canonical_sides(plan)[live]
    E = len(plan.coarse_edges)
    face = np.full(E, -1, np.int64)
    side = np.zeros(E, np.int64)
    for s in range(plan.face_size):
        face[cs[:, s]] = live
        side[cs[:, s]] = s
    missing = face < 0          # edges of hole faces only: any face
    if missing.any():
        allf = _canonical_sides(plan)
        for s in range(plan.face_size):
            sel = np.isin(allf[:, s], np.flatnonzero(missing))
            face[allf[sel, s]] = np.flatnonzero(sel)
            side[allf[sel, s]] = s
    return face, side


def adaptive(plan: Plan, vertices, *, camera=None, edge_pixels=None, max_error=None,
             max_level=None, levels=None) -> Tessellation:
    """Crack-free adaptive tessellation of one frame: each coarse face at its own dyadic level.

    Give ``levels`` (per coarse edge), or criteria: ``edge_pixels`` (with ``camera``: each
    edge is split until its segments project to at most that many pixels) and/or ``max_error``
    (the distance of each edge's surface midpoint from its chord: pixels with ``camera``, else
    the vertices' units; split until it falls below, assuming the usual 4x per level).

    Args:
        plan: from :func:`jaxrtg.subdiv.plan`; its level is the finest level used.
        vertices: (V0, 3) float32 or float64 control points (one frame).
        camera: a :class:`jaxrtg.scene.Camera` for the screen-space criteria.
        edge_pixels: float > 0, target projected segment length in pixels (needs ``camera``).
        max_error: float > 0, flatness tolerance (pixels with ``camera``, else units).
        max_level: finest level allowed, in [initial steps, plan.level] (default plan.level).
        levels: (E_k,) int levels of ``plan.coarse_edges`` in [initial steps, plan.level],
            instead of the criteria.

    Returns:
        :class:`Tessellation`: positions and normals (N, 3), triangles (M, 3) int32, the edge
        levels, and the uniform output vertex each vertex equals.

    Raises:
        InputError: no criterion or levels, a criterion without what it needs, levels of the
            wrong shape or outside the range, bad vertices (as :func:`evaluate`).

    Example:
        >>> import jaxrtg, numpy as np
        >>> m = jaxrtg.mesh.icosahedron()
        >>> p = jaxrtg.subdiv.plan(m.faces, level=3)
        >>> t = jaxrtg.subdiv.adaptive(p, m.vertices, levels=np.full(len(p.coarse_edges), 2))
        >>> t.faces.shape, t.positions.shape
        ((320, 3), (162, 3))
    """
    if not isinstance(plan, Plan):
        raise InputError(f"plan must be a jaxrtg.subdiv.Plan, got {type(plan).__name__}")
    v = check_vertex_frames(vertices, plan.num_input_vertices,
                            f"the plan was built for {plan.num_input_vertices} input vertices")
    if v.ndim != 2:
        raise InputError(f"adaptive tessellates one frame: vertices must be (V, 3), got {v.shape}")
    k = plan.initial_steps
    if max_level is not None and not k <= int(max_level) <= plan.level:
        raise InputError(f"max_level must be in [{k}, {plan.level}], got {max_level}")
    if levels is None:
        if edge_pixels is None and max_error is None:
            raise InputError("give levels=, or a criterion: edge_pixels= (with camera=) or max_error=")
        if edge_pixels is not None and (camera is None or not edge_pixels > 0):
            raise InputError("edge_pixels needs camera= and a value > 0")
        if max_error is not None and not max_error > 0:
            raise InputError(f"max_error must be > 0, got {max_error}")
        levels = edge_levels(plan, v, camera=camera, edge_pixels=edge_pixels, max_error=max_error,
                             max_level=max_level)
    else:
        levels = np.asarray(levels)
        if levels.shape != (len(plan.coarse_edges),) or levels.dtype.kind not in "iu":
            raise InputError(f"levels must be ({len(plan.coarse_edges)},) integers (one per "
                             f"plan.coarse_edges), got {levels.shape} {levels.dtype}")
        top = plan.level if max_level is None else int(max_level)
        bad = (levels < k) | (levels > top)
        if bad.any():
            e = int(np.flatnonzero(bad)[0])
            raise InputError(f"levels[{e}] = {int(levels[e])} is outside [{k}, {top}]")
        levels = levels.astype(np.int32)
    faces, ids, face, row, tri_face = tessellate(plan, levels)
    face_level = (levels[_canonical_sides(plan)].max(1) - k).astype(np.int64)
    pos, nrm = evaluate_buckets(plan, v, face_level, face, row)
    return Tessellation(pos, nrm, faces, levels, ids, tri_face)
