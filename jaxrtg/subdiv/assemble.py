"""Assembly of a subdivision plan from validated faces and tags (vectorized NumPy).

:func:`build` runs the pipeline of :mod:`jaxrtg.subdiv.plan`: the initial steps (composed into
one stencil), the patches of M_k and their configurations, the basis function tables, the
welding map and the groups of patches that own the same table rows.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxrtg.subdiv.control import Tags, control_level
from jaxrtg.subdiv.layout import Group, Plan
from jaxrtg.subdiv.patches import build_patches, check_valence
from jaxrtg.subdiv.refine import INFINITE, Rules, refine
from jaxrtg.subdiv.stencil import Stencil
from jaxrtg.subdiv.tables import dyadic_faces, dyadic_points, point_rows, tables
from jaxrtg.subdiv.weld import canonical_owned, check_owners, point_keys, side_owners, vertex_stage


def _steps_needed(level, rules: Rules) -> bool:
    """Whether Chaikin's semi-sharp creases are still alive (they need global steps)."""
    if rules.crease_method != "chaikin":
        return False
    s = level.edge_sharpness
    return bool(np.any((s > 0) & (s < INFINITE)))


def _tagged(level) -> bool:
    interior = level.edge_faces == 2
    return bool(np.any(level.edge_sharpness[interior] > 0) or np.any(level.vertex_sharpness > 0))


def _source(level_faces_parent, loop: bool):
    """(parent face of every child face) for one refinement step."""
    face = np.repeat(np.arange(len(level_faces_parent) - 1), np.diff(level_faces_parent))
    return np.concatenate([face, np.arange(len(level_faces_parent) - 1)]) if loop else face


def _child_bary(bary: np.ndarray, parent_offsets: np.ndarray) -> np.ndarray:
    """Barycentric corners (F, 3, 3) of the children of triangles with corners ``bary``."""
    mids = (bary + np.roll(bary, -1, axis=1)) / 2
    corner = [np.stack([bary[:, i], mids[:, i], mids[:, (i - 1) % 3]], 1) for i in range(3)]
    corners = np.stack(corner, 1).reshape(-1, 3, 3)               # corner ids 3f + i
    return np.concatenate([corners, mids])


def _row_ids(rows: np.ndarray) -> np.ndarray:
    """(n,) id of each distinct row of the (n, w) uint8 array, ids in the rows' lexicographic
    order (as ``np.unique(rows, axis=0)``), by a 64-bit hash of each row, verified exactly."""
    if rows.shape[1] == 0:
        return np.zeros(len(rows), np.int64)
    rng = np.random.default_rng(0x5EED)
    mult = rng.integers(1, 2 ** 62, size=rows.shape[1], dtype=np.int64).astype(np.uint64) | np.uint64(1)
    with np.errstate(over="ignore"):
        h = (rows.astype(np.uint64) * mult[None, :]).sum(1, dtype=np.uint64)
    _, first, inv = np.unique(h, return_index=True, return_inverse=True)
    inv = inv.reshape(-1)
    if not np.array_equal(rows, rows[first][inv]):
        raise AssertionError("owned-point pattern hash collision")
    rank = np.unique(rows[first], axis=0, return_inverse=True)[1].reshape(-1)
    return rank[inv].astype(np.int64)


def build(f, sizes, nv0, tags: Tags, level: int, opts: dict, cache_dir) -> Plan:
    rules = Rules(scheme=opts["scheme"], crease_method=opts["crease_method"],
                  smooth_triangles=opts["smooth_triangles"], beta=opts["beta"])
    loop = rules.scheme == "loop"
    lev = control_level(f, sizes, nv0, tags, boundary=opts["boundary"])
    S, k = None, 0
    src = np.arange(len(sizes))
    bary = np.broadcast_to(np.eye(3), (len(sizes), 3, 3)).copy() if loop else None
    parent_corners = 0
    while k < level and (k == 0 or _steps_needed(lev, rules)):
        parent_corners = len(lev.corners)
        parent = lev.offsets
        lev, st = refine(lev, rules)
        S = st.to_scipy() if S is None else (st.to_scipy() @ S).tocsr()
        src = src[_source(parent, loop)]
        if loop:
            bary = _child_bary(bary, parent)
        k += 1
    stencil = Stencil.from_scipy(S)
    Fk = lev.dense_faces()
    d = Fk.shape[1]
    Vk = lev.num_vertices
    hole = lev.hole
    natural = parent_corners if loop else len(Fk)
    tagged = _tagged(lev)
    check_valence(Fk, Vk)
    pt = build_patches(Fk, Vk, natural=natural,
                       edge_sharpness=lev.edge_sharpness if tagged else None,
                       side_edge=lev.side_edge, vertex_sharpness=lev.vertex_sharpness)
    used = np.unique(pt.config[~hole])
    remap = np.full(len(pt.keys), -1, np.int64)
    remap[used] = np.arange(len(used))
    config = remap[pt.config]
    pt = dataclasses.replace(pt, config=config.astype(np.int32), keys=[pt.keys[i] for i in used])
    steps = level - k
    tabs = tables(pt.keys, d=d, tagged=tagged, rules=rules, steps=steps, limit=opts["limit"],
                  tangents=opts["normals"] == "limit", cache_dir=cache_dir)
    n = 2 ** steps
    key = point_keys(Fk, lev.side_edge, lev.edges, pt.rotation, n, Vk)
    own = canonical_owned(side_owners(Fk, lev.side_edge, hole, natural=natural), pt.rotation, n, hole)
    corner_pts = np.array([[0, 0], [n, 0], [n, n], [0, n]] if d == 4 else [[0, 0], [n, 0], [0, n]])
    corner_rows = point_rows(corner_pts, n, d)
    check_owners(key, own, hole, corner_rows)
    verts, vst, vtan, v_owner, v_row = vertex_stage(Fk, hole, pt, tabs, corner_rows, Vk)
    weld_id = np.full(key.max() + 1, -1, np.int32)     # output ids fit (memory budget)
    weld_id[verts] = np.arange(len(verts))
    src_t, src_p = [v_owner], [v_row]
    # Groups: (configuration, owned-point pattern).
    live = np.flatnonzero(~hole)
    mask_id = _row_ids(np.packbits(own[live], axis=1))
    gkey = config[live] * (mask_id.max() + 1) + mask_id
    order = np.argsort(gkey, kind="stable")
    bounds = np.flatnonzero(np.diff(gkey[order])) + 1
    groups, offset = [], len(verts)
    for tris in np.split(live[order], bounds):
        rows = np.flatnonzero(own[tris[0]])
        if len(rows) == 0:          # every point is a corner (level == initial steps)
            continue
        ids = offset + np.arange(len(rows))[:, None] * len(tris) + np.arange(len(tris))[None, :]
        weld_id[key[tris][:, rows].T] = ids
        src_t.append(np.broadcast_to(tris[None, :], ids.shape).ravel())
        src_p.append(np.broadcast_to(rows[:, None], ids.shape).ravel())
        groups.append(Group(config=int(config[tris[0]]), patches=tris, rows=rows, offset=offset))
        offset += len(rows) * len(tris)
    weld = weld_id[key]
    weld[hole] = -1
    out_faces = weld[live[:, None], dyadic_faces(n, d).reshape(1, -1)].reshape(-1, d)
    src_t, src_p = np.concatenate(src_t), np.concatenate(src_p)
    source_bary = None
    if loop:
        pts = dyadic_points(n, 3) / n
        w = np.stack([1 - pts[:, 0] - pts[:, 1], pts[:, 0], pts[:, 1]], 1)          # (P, 3)
        kk = (pt.rotation.astype(np.int64)[:, None] + np.arange(3)[None, :]) % 3
        corners = np.take_along_axis(bary, kk[:, :, None], 1)                     # (F_k, 3, 3)
        # Per group (output order offset + r * n + k): (P', 3) weights by (n, 3, 3) corners.
        source_bary = np.concatenate(
            [np.einsum("nk,nkc->nc", w[v_row], corners[v_owner])]
            + [np.einsum("pk,nkc->pnc", w[g.rows], corners[g.patches]).reshape(-1, 3)
               for g in groups])
    return Plan(level=int(level), scheme=rules.scheme, boundary=opts["boundary"],
                crease_method=rules.crease_method, smooth_triangles=rules.smooth_triangles,
                beta=rules.beta, limit=bool(opts["limit"]), normals=opts["normals"],
                num_input_vertices=int(nv0), num_vertices=int(offset), faces=out_faces,
                initial_steps=k, stencil=stencil, coarse_faces=Fk, coarse_hole=hole,
                coarse_edges=lev.edges, coarse_side_edge=lev.side_edge.reshape(Fk.shape), patches=pt,
                tables=tabs, vertices=verts, vertex_stencil=vst, vertex_tangents=vtan,
                groups=tuple(groups), weld=weld, source_face=src[src_t], source_bary=source_bary)
