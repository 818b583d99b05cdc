"""Evaluation of chosen dyadic points of a plan (jit): a few points each from its own table
row (:func:`evaluate_points`), or whole faces at their own levels in (configuration, level)
buckets (:func:`evaluate_buckets`), for :func:`jaxrtg.subdiv.adaptive`. Every point equals the
uniform ``evaluate`` output at the same parameter.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.subdiv.device import _device
from jaxrtg.subdiv.evaluate import _coarse, _shading_normals, _unit
from jaxrtg.subdiv.layout import Plan
from jaxrtg.subdiv.tables import dyadic_points, point_rows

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
