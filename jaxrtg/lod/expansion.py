"""The cut's expansion table: per inner node, its two children's data in one row, level order.

A cut pass takes a refining (view, node) pair and tests the node's two children. With node data
in the tree's depth-first order this costs three gathers per pair (the right child's id, then a
sphere row per child) whose addresses, for the nodes of one level, lie a subtree apart: a cache
miss each on large trees. Here each inner node has one row holding everything a pass reads:

    [sphere of child 0 (4), sphere of child 1 (4), cone of child 0 (4), cone of child 1 (4)
     (with back-face culling only), table index of each child (2), node id of each child (2)]

(the four ints bit-cast to the row's float type), and rows are in level order (breadth first,
left to right), so the children of consecutive frontier entries have consecutive rows, and a
pass reads one row per pair from a few contiguous stretches. The last row is a virtual parent
whose only child is the root (the second child's node id is -1: absent), so passes start from
it for every view.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jax import lax

__all__ = ["expansion_arrays", "row_width"]


def row_width(cull_backfaces: bool) -> int:
    return 20 if cull_backfaces else 12


def _topology(tree):
    """(inner node ids in level order + the virtual root's -1, table index of every node)."""
    left = np.asarray(tree.left)
    lvl = np.asarray(tree.level_nodes)
    inner = lvl[left[lvl] >= 0].astype(np.int32)
    rank = np.full(tree.num_nodes, -1, np.int32)
    rank[inner] = np.arange(inner.size, dtype=np.int32)
    return inner, rank


def _int_dtype(dtype):
    return jnp.int64 if jnp.dtype(dtype).itemsize == 8 else jnp.int32


def _build(tr: dict, inner: np.ndarray, rank: np.ndarray, cull_backfaces: bool):
    sphere, cone = tr["sphere"], tr["cone"]
    dtype = sphere.dtype
    idt = _int_dtype(dtype)
    left, right = np.asarray(tr["left"])[inner], np.asarray(tr["right"])[inner]
    # children of the inner nodes, then the virtual root: (root, absent)
    c0 = np.concatenate([left, [0]]).astype(np.int32)
    c1 = np.concatenate([right, [-1]]).astype(np.int32)
    ints = np.stack([rank[c0], np.where(c1 >= 0, rank[np.maximum(c1, 0)], -1), c0, c1], 1)
    c0j, c1j = jnp.asarray(c0), jnp.asarray(np.maximum(c1, 0))
    parts = [sphere[c0j], sphere[c1j]]
    if cull_backfaces:
        parts += [cone[c0j], cone[c1j]]
    parts.append(lax.bitcast_convert_type(jnp.asarray(ints).astype(idt), dtype))
    return jnp.concatenate(parts, axis=1)


def expansion_arrays(tree, tr: dict, cull_backfaces: bool) -> dict:
    """Device arrays of the expansion table of ``tree`` (node data from ``tr``, see
    :func:`~jaxrtg.lod.criterion.tree_arrays`), cached on the tree.

    Returns ``rows`` (I + 1, :func:`row_width`) float (I inner nodes, then the virtual root),
    ``inner_node`` (I + 1,) int32 node id of each row (the virtual root's row: the root, 0) and
    ``inner_rank`` (N,) int32 row of each node (-1 for leaves).
    """
    key = "_expansion_cones" if cull_backfaces else "_expansion"
    cached = getattr(tree, key, None)
    if cached is not None:
        return cached
    topo = getattr(tree, "_expansion_topology", None)
    if topo is None:
        topo = _topology(tree)
        object.__setattr__(tree, "_expansion_topology", topo)
    inner, rank = topo
    out = {"rows": _build(tr, inner, rank, cull_backfaces),
           "inner_node": jnp.asarray(np.concatenate([inner, [0]]).astype(np.int32)),
           "inner_rank": jnp.asarray(rank)}
    object.__setattr__(tree, key, out)
    return out
