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
from jaxrtg.subdiv.evaluate import check_vertex_frames
from jaxrtg.subdiv.layout import Plan
from jaxrtg.subdiv.points import _coarse_jit, evaluate_buckets, evaluate_points
from jaxrtg.subdiv.tessellate import _canonical_sides, tessellate, template
from jaxrtg.subdiv.weld import point_classes

__all__ = ["Tessellation", "adaptive", "edge_levels", "evaluate_buckets", "evaluate_points",
           "template", "tessellate"]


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
