"""The tree's node data, a jit function of the surfels (``refit``), and the arrays the cut
kernels read (:class:`TreeArrays`), derived once per tree.

Leaves get their data by segment reductions over their surfels; inner nodes bottom-up, one
level per loop step, in fixed chunks (work ~ N + depth x chunk, one compilation per tree
size). A surfel is a disc of its area: leaf sphere radius sqrt(a / pi). Spheres are the
smallest sphere around the two children's, cones the smallest cone around the children's
cones, both inflated by :data:`MARGIN_EPS` eps so that containment survives rounding.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxrtg.lod.expansion import expansion_table

__all__ = ["MARGIN_EPS", "TreeArrays", "float_dtype", "node_data", "tree_arrays"]

#: Parent spheres and cones are inflated by this many float eps (relative) so that
#: containment, and with it the monotonicity of the cut criterion down the tree, survives
#: rounding.
MARGIN_EPS = 16.0


class TreeArrays(NamedTuple):
    """The device arrays the cut and update kernels read, derived from a tree once (a pytree).

    N nodes, I inner nodes; float arrays in the tree's dtype, int arrays int32:
        sphere (N, 4): centre and radius, the radius negative for leaves (the criterion tells
            leaves without a second gather); cone (N, 4): cone axis and half-angle (radians);
        parent, first, size (N,): as the tree's topology fields;
        rows (I + 1, 12), cone_rows (I + 1, 8), inner_node (I + 1,), inner_rank (N,): the
            expansion table (see :func:`~jaxrtg.lod.expansion.expansion_table`).
    """

    sphere: jax.Array
    cone: jax.Array
    parent: jax.Array
    first: jax.Array
    size: jax.Array
    rows: jax.Array
    cone_rows: jax.Array
    inner_node: jax.Array
    inner_rank: jax.Array


def _merge_spheres(c1, r1, c2, r2, margin):
    d = jnp.linalg.norm(c2 - c1, axis=-1)
    big = (d + r1 + r2) * 0.5
    t = jnp.where(d > 0, (big - r1) / jnp.where(d > 0, d, 1.0), 0.0)
    c = c1 + t[:, None] * (c2 - c1)
    in1 = d + r2 <= r1
    in2 = d + r1 <= r2
    c = jnp.where(in1[:, None], c1, jnp.where(in2[:, None], c2, c))
    r = jnp.where(in1, r1, jnp.where(in2, r2, big))
    # conservative: the merged sphere must contain both even after rounding of c
    r = jnp.maximum(r, jnp.maximum(jnp.linalg.norm(c - c1, axis=-1) + r1,
                                   jnp.linalg.norm(c - c2, axis=-1) + r2))
    return c, r * (1 + margin) + margin * d


def _angle(u, v):
    """Angle between unit vectors; atan2 stays accurate near 0 where arccos(dot) does not."""
    return jnp.arctan2(jnp.linalg.norm(jnp.cross(u, v), axis=-1), jnp.sum(u * v, axis=-1))


def _merge_cones(a1, t1, a2, t2, margin):
    phi = _angle(a1, a2)
    theta = (phi + t1 + t2) * 0.5
    step = theta - t1
    sphi = jnp.sin(phi)
    ok = sphi > 1e-6
    w1 = jnp.where(ok, jnp.sin(phi - step) / jnp.where(ok, sphi, 1.0), 1.0)
    w2 = jnp.where(ok, jnp.sin(step) / jnp.where(ok, sphi, 1.0), 0.0)
    axis = w1[:, None] * a1 + w2[:, None] * a2
    axis = axis / jnp.maximum(jnp.linalg.norm(axis, axis=-1, keepdims=True), 1e-30)
    in1 = phi + t2 <= t1
    in2 = phi + t1 <= t2
    axis = jnp.where(in1[:, None], a1, jnp.where(in2[:, None], a2, axis))
    theta = jnp.where(in1, t1, jnp.where(in2, t2, theta))
    # opposite axes (phi ~ pi) or a merged cone past pi: the full sphere of directions
    theta = jnp.where((~in1 & ~in2 & ~ok) | (theta >= jnp.pi), jnp.pi, theta)
    # the rounded axis: keep both children inside
    t_need = jnp.maximum(_angle(axis, a1) + t1, _angle(axis, a2) + t2)
    theta = jnp.minimum(jnp.maximum(theta, t_need) + margin, jnp.pi)
    return axis, theta


def _chunk_size(n: int) -> int:
    return int(min(1 << 16, 1 << max(int(n - 1).bit_length(), 0)))


@jax.jit
def _refit_jit(topo, points, normals, areas, attrs):
    order, count, left, right = (topo[k] for k in ("order", "count", "left", "right"))
    level_nodes, level_offsets = topo["level_nodes"], topo["level_offsets"]
    seg = topo["surfel_leaf"]
    dtype = points.dtype
    margin = MARGIN_EPS * jnp.finfo(dtype).eps
    n_nodes = left.shape[0]
    m = order.shape[0]
    # leaves: segment reductions over each leaf's range of Morton-sorted surfels (segment = node id)
    p, n, a = points[order], normals[order], areas[order]
    asum = jax.ops.segment_sum(a, seg, n_nodes)
    safe = jnp.where(asum > 0, asum, 1.0)
    cen = jax.ops.segment_sum(a[:, None] * p, seg, n_nodes) / safe[:, None]
    r_s = jnp.sqrt(a / jnp.pi)  # a surfel is a disc of its area
    rad = jax.ops.segment_max(jnp.linalg.norm(p - cen[seg], axis=-1) + r_s, seg, n_nodes)
    nsum = jax.ops.segment_sum(a[:, None] * n, seg, n_nodes)
    nlen = jnp.linalg.norm(nsum, axis=-1, keepdims=True)
    first_n = jnp.zeros((n_nodes, 3), dtype).at[seg[::-1]].set(n[::-1])
    ax = jnp.where(nlen > 1e-12 * safe[:, None], nsum / jnp.maximum(nlen, 1e-30), first_n)
    ang = jax.ops.segment_max(_angle(n, ax[seg]), seg, n_nodes)
    many = count > 1
    ang = jnp.where(many, jnp.minimum(ang + margin, jnp.pi), 0.0)
    rad = jnp.where(many, rad * (1 + margin), rad)
    att = {k: jax.ops.segment_sum(a.reshape((m,) + (1,) * (v.ndim - 1)) * v[order], seg, n_nodes)
           for k, v in attrs.items()}
    state = dict(center=cen, radius=rad, cone_axis=ax, cone_angle=ang, area=asum, nsum=nsum, **att)
    chunk = _chunk_size(n_nodes)
    nodes_pad = jnp.concatenate([level_nodes, jnp.zeros(chunk, level_nodes.dtype)])

    # inner nodes bottom-up, one level at a time, in fixed-size chunks: work ~ N + depth * chunk
    def level_body(i, st):
        lv = level_offsets.shape[0] - 2 - i
        lo, hi = level_offsets[lv], level_offsets[lv + 1]

        def chunk_body(c):
            start, st = c
            idx = lax.dynamic_slice(nodes_pad, (start,), (chunk,))
            ok = (start + jnp.arange(chunk) < hi) & (left[idx] >= 0)
            idx = jnp.where(ok, idx, 0)
            tgt = jnp.where(ok, idx, n_nodes)  # out of range: dropped
            lc, rc = jnp.maximum(left[idx], 0), jnp.maximum(right[idx], 0)
            cc, rr = _merge_spheres(st["center"][lc], st["radius"][lc], st["center"][rc],
                                    st["radius"][rc], margin)
            ca, ct = _merge_cones(st["cone_axis"][lc], st["cone_angle"][lc], st["cone_axis"][rc],
                                  st["cone_angle"][rc], margin)
            new = dict(center=cc, radius=rr, cone_axis=ca, cone_angle=ct)
            for k in st:
                if k not in new:
                    new[k] = st[k][lc] + st[k][rc]
            st = {k: st[k].at[tgt].set(new[k], mode="drop") for k in st}
            return start + chunk, st

        _, st = lax.while_loop(lambda c: c[0] < hi, chunk_body, (lo, st))
        return st

    st = lax.fori_loop(0, level_offsets.shape[0] - 1, level_body, state)
    out = {k: st[k] for k in ("center", "radius", "cone_axis", "cone_angle", "area")}
    out["normal"] = st["nsum"] / st["area"][:, None]
    for k in attrs:
        v = st[k]
        out[k] = v / st["area"].reshape((-1,) + (1,) * (v.ndim - 1))
    return out


def float_dtype(points) -> np.dtype:
    """The node data's dtype for ``points``: theirs if floating (float64 only with x64 on),
    else JAX's default float."""
    x = jnp.asarray(points)
    return np.dtype(x.dtype if jnp.issubdtype(x.dtype, jnp.floating) else jnp.zeros(()).dtype)


def node_data(topo: dict, points, normals, areas, albedo, radiosity, dtype) -> dict:
    """Node data (``center``, ``radius``, ``cone_axis``, ``cone_angle``, ``area``, ``normal``,
    and ``albedo`` / ``radiosity`` when given) of the topology ``topo`` (host arrays) for the
    surfels, in ``dtype``."""
    leaves = np.flatnonzero(topo["left"] < 0)
    # sorted surfel s belongs to the leaf whose range holds s
    leaves = leaves[np.argsort(topo["first"][leaves])]
    surfel_leaf = leaves[np.searchsorted(topo["first"][leaves], np.arange(topo["order"].size),
                                         side="right") - 1].astype(np.int32)
    tj = {k: topo[k] for k in ("order", "count", "left", "right", "level_nodes", "level_offsets")}
    tj["surfel_leaf"] = surfel_leaf
    attrs = {k: jnp.asarray(v, dtype) for k, v in (("albedo", albedo), ("radiosity", radiosity))
             if v is not None}
    return _refit_jit(tj, jnp.asarray(points, dtype), jnp.asarray(normals, dtype),
                      jnp.asarray(areas, dtype), attrs)


@jax.jit
def _tree_arrays_jit(center, radius, cone_axis, cone_angle, topo):
    leaf = topo["left"] < 0
    sphere = jnp.concatenate([center, jnp.where(leaf, -radius, radius)[:, None]], 1)
    cone = jnp.concatenate([cone_axis, cone_angle[:, None]], 1)
    rows, cone_rows, inner_node = expansion_table(sphere, cone, topo["left"], topo["right"],
                                                  topo["inner_nodes"], topo["inner_rank"])
    return TreeArrays(sphere, cone, topo["parent"], topo["first"], topo["size"], rows, cone_rows,
                      inner_node, topo["inner_rank"])


def tree_arrays(tree) -> TreeArrays:
    """The :class:`TreeArrays` of a tree's topology and node data (one jit call)."""
    topo = {k: getattr(tree, k) for k in ("left", "right", "parent", "first", "size",
                                          "inner_nodes", "inner_rank")}
    return _tree_arrays_jit(tree.center, tree.radius, tree.cone_axis, tree.cone_angle, topo)

