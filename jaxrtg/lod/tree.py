"""Binary bounding-volume tree over surfels: host topology (LBVH by Morton codes) + jit refit.

Topology (which surfels sit under which node) is a host precompute in NumPy
(:mod:`jaxrtg.lod.topology`); node data (bounding spheres, normal cones, areas, mean normals,
attribute aggregates) is a jit function of the surfels (:mod:`jaxrtg.lod.node_data`), which
``build_tree`` and ``refit`` share, so one code computes node data for static and moving scenes.

A :class:`Tree` is frozen: the arrays the cut kernels read (:class:`TreeArrays`) and its
fingerprint are computed once, when it is constructed, and nothing is written into it later.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import jax
import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.lod.node_data import TreeArrays, float_dtype, node_data, tree_arrays
from jaxrtg.lod.topology import topology

__all__ = ["Tree", "TreeArrays", "TreeFingerprint", "build_tree", "coordinate_limit", "refit"]

_GENERATIONS = itertools.count(1)


class TreeFingerprint(NamedTuple):
    """What identifies a tree for an update: ``topology``, a hash of its topology (equal for a
    tree and its :func:`refit`), and ``node_data``, a number given to every tree constructed
    (two trees built separately never share it, even with equal node data)."""

    topology: str
    node_data: int


@dataclass(frozen=True)
class Tree:
    """A binary BVH over surfels. Arrays are readable with ``np.asarray``.

    Topology (NumPy, int32, -1 where absent), N = ``num_nodes``, M = ``num_surfels``:
        parent, left, right (N,); level (N,) depth of each node (root 0); size (N,) nodes in the
        subtree; first, count (N,) the node's leaf range in ``order`` (M,) (surfels sorted by
        Morton code); leaf_surfel (N,) surfel index of a leaf (its first surfel when
        ``leaf_size > 1``), -1 for inner nodes; level_nodes (N,) node ids grouped by level,
        level_offsets (depth+2,); inner_nodes (I,) the inner nodes in level order and
        inner_rank (N,) each node's place in it (-1 for leaves); topology_key: a hash of it.
    Node data (jax.Array, float32 unless the inputs are float64 with x64 on):
        center (N,3), radius (N,), cone_axis (N,3) unit, cone_angle (N,) radians, area (N,),
        normal (N,3) area-weighted mean normal (length < 1 where normals spread), albedo and
        radiosity (N,C) area-weighted means or None.
    Derived when constructed (never written later):
        arrays: :class:`TreeArrays` for the kernels; root_sphere: (4,) float64 NumPy centre and
        radius of the root (it bounds every node); fingerprint: :class:`TreeFingerprint`.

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
    inner_nodes: np.ndarray
    inner_rank: np.ndarray
    leaf_size: int
    topology_key: str
    center: jax.Array
    radius: jax.Array
    cone_axis: jax.Array
    cone_angle: jax.Array
    area: jax.Array
    normal: jax.Array
    albedo: jax.Array | None = None
    radiosity: jax.Array | None = None
    arrays: TreeArrays = field(init=False, repr=False, compare=False)
    root_sphere: np.ndarray = field(init=False, repr=False, compare=False)
    fingerprint: TreeFingerprint = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        n = self.parent.shape[0]
        for name in ("left", "right", "level", "size", "first", "count", "leaf_surfel",
                     "level_nodes", "inner_rank"):
            if getattr(self, name).shape != (n,):
                raise InputError(f"Tree.{name} must have shape ({n},), got "
                                 f"{getattr(self, name).shape}")
        if self.inner_nodes.shape != ((n - 1) // 2,):
            raise InputError(f"Tree.inner_nodes must have shape ({(n - 1) // 2},), got "
                             f"{self.inner_nodes.shape}")
        for name, shape in (("center", (n, 3)), ("radius", (n,)), ("cone_axis", (n, 3)),
                            ("cone_angle", (n,)), ("area", (n,)), ("normal", (n, 3))):
            if tuple(getattr(self, name).shape) != shape:
                raise InputError(f"Tree.{name} must have shape {shape}, got "
                                 f"{tuple(getattr(self, name).shape)}")
        arrays = tree_arrays(self)
        root = np.array(arrays.sphere[0], np.float64)
        root[3] = abs(root[3])
        if not np.isfinite(root).all():
            raise InputError(f"the tree's root sphere is not finite ({root}): the surfels' "
                             "derived quantities overflow the node data's dtype")
        object.__setattr__(self, "arrays", arrays)
        object.__setattr__(self, "root_sphere", root)
        object.__setattr__(self, "fingerprint",
                           TreeFingerprint(self.topology_key, next(_GENERATIONS)))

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

    @property
    def dtype(self) -> np.dtype:
        """The node data's float dtype."""
        return np.dtype(self.center.dtype)


# ----------------------------------------------------------------------------- validation


def coordinate_limit(dtype) -> float:
    """The largest |coordinate| of surfels and views in ``dtype``: squared distances between
    such points (and the criterion's products) stay finite."""
    return float(np.sqrt(np.finfo(dtype).max) / 8)


def _first_bad(mask) -> int:
    return int(np.flatnonzero(mask)[0])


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
        bad = ~np.isfinite(arr).reshape(m, -1).all(axis=1)
        if bad.any():
            raise InputError(f"{name} has NaN or infinite values at surfel {_first_bad(bad)}")
    if (a <= 0).any():
        i = _first_bad(a <= 0)
        raise InputError(f"areas must be positive: surfel {i} has area {a[i]}")
    length = np.linalg.norm(n, axis=1)
    if (length < 1e-12).any():
        raise InputError(f"normals must be non-zero: surfel {_first_bad(length < 1e-12)} has a "
                         "zero normal")
    checked = {}
    for name, arr in attrs.items():
        if arr is not None:
            arr = np.asarray(arr)
            if arr.ndim not in (1, 2) or arr.shape[0] != m:
                raise InputError(f"{name} must have shape (M,) or (M, C) with M={m}, got "
                                 f"{arr.shape}")
            bad = ~np.isfinite(arr).reshape(m, -1).all(axis=1)
            if bad.any():
                raise InputError(f"{name} has NaN or infinite values at surfel {_first_bad(bad)}")
            checked[name] = arr
    _check_range(p, a, checked, float_dtype(points))
    return p, n / length[:, None], a


def _check_range(p, a, attrs: dict, dtype) -> None:
    """Refuse surfels whose node data would overflow (or areas underflow) ``dtype``."""
    info = np.finfo(dtype)
    top, tiny = float(info.max) / 8, float(info.tiny)
    limit = coordinate_limit(dtype)
    big = np.abs(p).max(axis=1)
    if (big > limit).any():
        i = _first_bad(big > limit)
        raise InputError(f"points must lie within +-{limit:.3g} of the origin in {dtype.name} "
                         f"(squared distances overflow beyond): surfel {i} has a coordinate "
                         f"{big[i]:.3g}")
    if (a < tiny).any():
        i = _first_bad(a < tiny)
        raise InputError(f"areas must be at least {tiny:.3g} in {dtype.name} (smaller ones "
                         f"round to 0): surfel {i} has area {a[i]:.3g}")
    # area-weighted sums (centres, attributes) up to the root: total area times the largest value
    total = float(np.sum(a, dtype=np.float64))
    for name, values in (("points", big), *((k, np.abs(v).reshape(len(a), -1).max(axis=1))
                                            for k, v in attrs.items())):
        if total * max(float(values.max()), 1.0) > top:
            i = int(np.argmax(a * np.maximum(values, 1.0)))
            raise InputError(f"area-weighted sums of {name} overflow {dtype.name}: the total "
                             f"area {total:.3g} times the largest |value| {values.max():.3g} "
                             f"exceeds {top:.3g} (the largest term: surfel {i})")


def check_points_range(name: str, points: np.ndarray, dtype) -> None:
    """Refuse (K, 3) ``points`` (views, named ``name``) beyond :func:`coordinate_limit`."""
    limit = coordinate_limit(dtype)
    big = np.abs(points).max(axis=1)
    if (big > limit).any():
        i = _first_bad(big > limit)
        raise InputError(f"{name} must lie within +-{limit:.3g} of the origin in "
                         f"{np.dtype(dtype).name}: view {i} has a coordinate {big[i]:.3g}")


# ----------------------------------------------------------------------------- build / refit


def build_tree(points, normals, areas, *, albedo=None, radiosity=None, leaf_size: int = 1) -> Tree:
    """Build a binary BVH over surfels (LBVH: Morton order, splits at the highest differing bit).

    Args:
        points: (M, 3) surfel centres (scene units), within :func:`coordinate_limit` of the
            origin.
        normals: (M, 3) surfel normals (normalized here).
        areas: (M,) positive surfel areas (scene units squared; a surfel is a disc of that
            area).
        albedo, radiosity: optional (M,) or (M, C) attributes, aggregated as area-weighted means.
        leaf_size: the most surfels a leaf holds.

    Returns:
        A :class:`Tree` with ``2L - 1`` nodes for L leaves, in float32 (float64 for float64
        input with x64 on).

    Raises:
        InputError: empty, NaN or infinite input, non-positive areas, zero normals, values whose
            node data would overflow the dtype (naming the first surfel at fault).
    """
    if int(leaf_size) < 1:
        raise InputError(f"leaf_size must be >= 1, got {leaf_size}")
    p, n, a = _check_surfels(points, normals, areas, {"albedo": albedo, "radiosity": radiosity})
    topo = topology(p.astype(np.float64), int(leaf_size))
    key = topo.pop("key")
    data = node_data(topo, p, n, a, albedo, radiosity, float_dtype(points))
    return Tree(leaf_size=int(leaf_size), topology_key=key, **topo, **data)


def refit(tree: Tree, points, normals, areas, *, albedo=None, radiosity=None) -> Tree:
    """Recompute node data bottom-up for moved surfels, keeping the topology (jit-compiled).

    Args: ``points``, ``normals``, ``areas`` (and ``albedo``, ``radiosity``) as in
    :func:`build_tree`, with the same number of surfels as ``tree`` (surfel i of the new
    arrays is surfel i of the tree's).

    Returns:
        A new :class:`Tree` with the same topology (and ``fingerprint.topology``) and refitted
        spheres, cones and aggregates; ``albedo`` / ``radiosity`` are the new ones (None when
        not given).

    Example:
        >>> tree2 = jaxrtg.lod.refit(tree, p + 0.01, n, np.full(100, 1e-3))  # doctest: +SKIP
    """
    p, n, a = _check_surfels(points, normals, areas, {"albedo": albedo, "radiosity": radiosity})
    if p.shape[0] != tree.num_surfels:
        raise InputError(f"refit needs {tree.num_surfels} surfels (the tree's), got {p.shape[0]}")
    topo = {k: getattr(tree, k) for k in ("order", "count", "left", "right", "first",
                                          "level_nodes", "level_offsets")}
    data = node_data(topo, p, n, a, albedo, radiosity, float_dtype(points))
    return replace(tree, **{"albedo": None, "radiosity": None, **data})
