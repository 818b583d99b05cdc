"""Binary bounding-volume tree over surfels: host topology (LBVH by Morton codes) + jit refit.

Topology (which surfels sit under which node) is a host precompute in NumPy; node data (bounding
spheres, normal cones, areas, mean normals, attribute aggregates) is a jit function of the surfels,
``refit``, which ``build_tree`` also uses, so one code computes node data for static and moving
scenes.

Node ids are depth-first pre-order: a node's subtree is the id range ``[i, i + size[i])``, its
left child is ``i + 1``. Level arrays (``level``, ``level_nodes``, ``level_offsets``) let passes
run per level.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
import jax
import jax.numpy as jnp
from jax import lax
import numpy as np

from jaxrtg.errors import InputError

__all__ = ["Tree", "build_tree", "refit"]

# Parent spheres and cones are inflated by this many float eps (relative) so that containment,
# and with it the monotonicity of the cut criterion down the tree, survives rounding.
_MARGIN_EPS = 16.0


@dataclass(frozen=True)
class Tree:
    """A binary BVH over surfels. Arrays are readable with ``np.asarray``.

    Topology (NumPy, int32, -1 where absent), N = ``num_nodes``:
        parent, left, right (N,); level (N,) depth of each node (root 0); size (N,) nodes in the
        subtree; first, count (N,) the node's leaf range in ``order`` (surfels sorted by Morton
        code); leaf_surfel (N,) surfel index of a leaf (its first surfel when ``leaf_size > 1``),
        -1 for inner nodes; level_nodes (N,) node ids grouped by level, level_offsets (depth+2,).
    Node data (jax.Array, float32 unless the inputs are float64 with x64 on):
        center (N,3), radius (N,), cone_axis (N,3) unit, cone_angle (N,) radians, area (N,),
        normal (N,3) area-weighted mean normal (length < 1 where normals spread), albedo and
        radiosity (N,C) area-weighted means or None.

    Example:
        >>> import numpy as np, jaxrtg
        >>> p = np.random.default_rng(0).random((100, 3))
        >>> n = np.tile([0.0, 0.0, 1.0], (100, 1))
        >>> tree = jaxrtg.lod.build_tree(p, n, np.full(100, 1e-3))
        >>> tree.num_nodes
        199
    """

    parent: np.ndarray
    left: np.ndarray
    right: np.ndarray
    level: np.ndarray
    size: np.ndarray
    first: np.ndarray
    count: np.ndarray
    leaf_surfel: np.ndarray
    order: np.ndarray
    level_nodes: np.ndarray
    level_offsets: np.ndarray
    leaf_size: int
    center: jax.Array
    radius: jax.Array
    cone_axis: jax.Array
    cone_angle: jax.Array
    area: jax.Array
    normal: jax.Array
    albedo: jax.Array | None = None
    radiosity: jax.Array | None = None

    @property
    def root(self) -> int:
        return 0

    @property
    def num_nodes(self) -> int:
        return int(self.parent.shape[0])

    @property
    def num_surfels(self) -> int:
        return int(self.order.shape[0])

    @property
    def depth(self) -> int:
        """Number of levels (a single leaf has depth 1)."""
        return int(self.level_offsets.shape[0] - 1)

    @property
    def is_leaf(self) -> np.ndarray:
        return self.left < 0


# ----------------------------------------------------------------------------- validation


def _check_surfels(points, normals, areas, attrs: dict) -> tuple[np.ndarray, ...]:
    p = np.asarray(points)
    n = np.asarray(normals)
    a = np.asarray(areas)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"points must have shape (M, 3), got {p.shape}")
    if p.shape[0] == 0:
        raise InputError("points is empty: a tree needs at least one surfel")
    m = p.shape[0]
    if n.shape != (m, 3):
        raise InputError(f"normals must have shape {(m, 3)}, got {n.shape}")
    if a.shape != (m,):
        raise InputError(f"areas must have shape {(m,)}, got {a.shape}")
    for name, arr in (("points", p), ("normals", n), ("areas", a)):
        bad = np.flatnonzero(~np.isfinite(arr).reshape(m, -1).all(axis=1))
        if bad.size:
            raise InputError(f"{name} has NaN or infinite values at surfel {int(bad[0])}")
    bad = np.flatnonzero(a <= 0)
    if bad.size:
        raise InputError(f"areas must be positive: surfel {int(bad[0])} has area {a[bad[0]]}")
    length = np.linalg.norm(n, axis=1)
    bad = np.flatnonzero(length < 1e-12)
    if bad.size:
        raise InputError(f"normals must be non-zero: surfel {int(bad[0])} has a zero normal")
    for name, arr in attrs.items():
        if arr is not None:
            arr = np.asarray(arr)
            if arr.ndim not in (1, 2) or arr.shape[0] != m:
                raise InputError(f"{name} must have shape (M,) or (M, C) with M={m}, got {arr.shape}")
            if not np.isfinite(arr).all():
                raise InputError(f"{name} has NaN or infinite values")
    return p, n / length[:, None], a


# ----------------------------------------------------------------------------- topology


def _morton(points: np.ndarray) -> np.ndarray:
    """63-bit Morton codes (21 bits per axis) of points in their bounding box."""
    lo = points.min(axis=0)
    extent = np.maximum(points.max(axis=0) - lo, 1e-30)
    q = np.clip(((points - lo) / extent.max() * (2**21 - 1)), 0, 2**21 - 1).astype(np.uint64)

    def spread(x):
        x = x & np.uint64(0x1FFFFF)
        x = (x | (x << np.uint64(32))) & np.uint64(0x1F00000000FFFF)
        x = (x | (x << np.uint64(16))) & np.uint64(0x1F0000FF0000FF)
        x = (x | (x << np.uint64(8))) & np.uint64(0x100F00F00F00F00F)
        x = (x | (x << np.uint64(4))) & np.uint64(0x10C30C30C30C30C3)
        x = (x | (x << np.uint64(2))) & np.uint64(0x1249249249249249)
        return x

    return (spread(q[:, 0]) << np.uint64(2)) | (spread(q[:, 1]) << np.uint64(1)) | spread(q[:, 2])


def _split(codes: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """LBVH split of sorted-code ranges [lo, hi): where the highest differing Morton bit flips,
    clamped to the middle half of the range so that depth stays O(log M)."""
    n = hi - lo
    a = codes[lo]
    b = codes[hi - 1]
    diff = a ^ b
    # highest differing bit; ranges of equal codes split at the middle
    hb = np.zeros(lo.shape, np.uint64)
    nz = diff != 0
    hb[nz] = np.uint64(1) << np.floor(np.log2(diff[nz].astype(np.float64))).astype(np.uint64)
    # float64 log2 can round up for values near a power of two: fix to the true highest bit
    over = nz & (hb > diff)
    hb[over] >>= np.uint64(1)
    prefix = a & ~(hb - np.uint64(1)) & ~hb
    split = np.searchsorted(codes, prefix | hb, side="left").astype(np.int64)
    split = np.where(nz, split, lo + n // 2)
    quarter = np.maximum(n // 4, 1)
    return np.clip(split, lo + quarter, hi - quarter)


def _topology(points: np.ndarray, leaf_size: int) -> dict:
    order = np.argsort(_morton(points), kind="stable")
    codes = _morton(points)[order]
    m = points.shape[0]
    # breadth-first construction, one level at a time, every range split in parallel
    lo_levels, hi_levels, par_levels = [np.array([0])], [np.array([m])], [np.array([-1])]
    while True:
        lo, hi = lo_levels[-1], hi_levels[-1]
        inner = (hi - lo) > leaf_size
        if not inner.any():
            break
        li, hi_i = lo[inner], hi[inner]
        s = _split(codes, li, hi_i)
        base = sum(x.size for x in lo_levels[:-1])
        parents = base + np.flatnonzero(inner)
        lo_levels.append(np.stack([li, s], 1).ravel())
        hi_levels.append(np.stack([s, hi_i], 1).ravel())
        par_levels.append(np.repeat(parents, 2))
    lo_b = np.concatenate(lo_levels)
    hi_b = np.concatenate(hi_levels)
    par_b = np.concatenate(par_levels)
    lvl_b = np.concatenate([np.full(x.size, i) for i, x in enumerate(lo_levels)])
    nb = lo_b.size
    # children in BFS numbering: the two nodes whose parent is b, left first
    left_b = np.full(nb, -1, np.int64)
    kids = np.flatnonzero(par_b >= 0)
    left_b[par_b[kids[::2]]] = kids[::2]
    # subtree sizes bottom-up, then pre-order ids top-down, level by level
    size_b = np.ones(nb, np.int64)
    starts = np.cumsum([0] + [x.size for x in lo_levels])
    for lv in range(len(lo_levels) - 1, 0, -1):
        idx = np.arange(starts[lv], starts[lv + 1])
        np.add.at(size_b, par_b[idx], size_b[idx])
    pre = np.zeros(nb, np.int64)
    for lv in range(len(lo_levels) - 1):
        idx = np.arange(starts[lv], starts[lv + 1])
        idx = idx[left_b[idx] >= 0]
        lb = left_b[idx]
        pre[lb] = pre[idx] + 1
        pre[lb + 1] = pre[idx] + 1 + size_b[lb]
    def perm(x):
        out = np.empty_like(x)
        out[pre] = x
        return out
    parent = np.where(par_b >= 0, pre[np.maximum(par_b, 0)], -1)
    left = np.where(left_b >= 0, pre[np.maximum(left_b, 0)], -1)
    right = np.where(left_b >= 0, pre[np.maximum(left_b + 1, 0) % nb], -1)
    first, count = lo_b, hi_b - lo_b
    t = {k: perm(v).astype(np.int32) for k, v in dict(
        parent=parent, left=left, right=right, level=lvl_b, size=size_b, first=first,
        count=count).items()}
    t["leaf_surfel"] = np.where(t["left"] < 0, order[t["first"]], -1).astype(np.int32)
    t["order"] = order.astype(np.int32)
    t["level_nodes"] = np.argsort(t["level"], kind="stable").astype(np.int32)
    t["level_offsets"] = np.searchsorted(t["level"][t["level_nodes"]],
                                         np.arange(len(lo_levels) + 1)).astype(np.int32)
    return t


# ----------------------------------------------------------------------------- node data (jit)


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
    level_nodes, level_offsets, seg = topo["level_nodes"], topo["level_offsets"], topo["surfel_leaf"]
    dtype = points.dtype
    margin = _MARGIN_EPS * jnp.finfo(dtype).eps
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
            l, r = jnp.maximum(left[idx], 0), jnp.maximum(right[idx], 0)
            cc, rr = _merge_spheres(st["center"][l], st["radius"][l], st["center"][r],
                                    st["radius"][r], margin)
            ca, ct = _merge_cones(st["cone_axis"][l], st["cone_angle"][l], st["cone_axis"][r],
                                  st["cone_angle"][r], margin)
            new = dict(center=cc, radius=rr, cone_axis=ca, cone_angle=ct)
            for k in st:
                if k not in new:
                    new[k] = st[k][l] + st[k][r]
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


def _float_dtype(x):
    x = jnp.asarray(x)
    return x.dtype if jnp.issubdtype(x.dtype, jnp.floating) else jnp.zeros(()).dtype


def _node_data(topo: dict, points, normals, areas, albedo, radiosity) -> dict:
    dtype = _float_dtype(points)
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


def build_tree(points, normals, areas, *, albedo=None, radiosity=None, leaf_size: int = 1) -> Tree:
    """Build a binary BVH over surfels (LBVH: Morton order, splits at the highest differing bit).

    Args:
        points: (M, 3) surfel centres.
        normals: (M, 3) surfel normals (normalized here).
        areas: (M,) positive surfel areas (a surfel is a disc of that area).
        albedo, radiosity: optional (M,) or (M, C) attributes, aggregated as area-weighted means.
        leaf_size: the most surfels a leaf holds.

    Returns:
        A :class:`Tree` with ``2L - 1`` nodes for L leaves.

    Raises:
        InputError: empty, NaN or infinite input, non-positive areas, zero normals.
    """
    if int(leaf_size) < 1:
        raise InputError(f"leaf_size must be >= 1, got {leaf_size}")
    p, n, a = _check_surfels(points, normals, areas, {"albedo": albedo, "radiosity": radiosity})
    topo = _topology(p.astype(np.float64), int(leaf_size))
    data = _node_data(topo, p, n, a, albedo, radiosity)
    return Tree(leaf_size=int(leaf_size), **topo, **data)


def refit(tree: Tree, points, normals, areas, *, albedo=None, radiosity=None) -> Tree:
    """Recompute node data bottom-up for moved surfels, keeping the topology (jit-compiled).

    Args: as :func:`build_tree`, with the same number of surfels as ``tree``.

    Returns:
        A new :class:`Tree` with the same topology and refitted spheres, cones and aggregates.

    Example:
        >>> tree2 = jaxrtg.lod.refit(tree, p + 0.01, n, np.full(100, 1e-3))  # doctest: +SKIP
    """
    p, n, a = _check_surfels(points, normals, areas, {"albedo": albedo, "radiosity": radiosity})
    if p.shape[0] != tree.num_surfels:
        raise InputError(f"refit needs {tree.num_surfels} surfels (the tree's), got {p.shape[0]}")
    topo = {f.name: getattr(tree, f.name) for f in fields(tree)
            if isinstance(getattr(tree, f.name), np.ndarray)}
    data = _node_data(topo, p, n, a, albedo, radiosity)
    return replace(tree, **{"albedo": None, "radiosity": None, **data})
