"""The cut's expansion table: per inner node, its two children's data in one row, level order.

A cut pass takes a refining (view, node) pair and tests the node's two children. With node data
in the tree's depth-first order this costs three gathers per pair (the right child's id, then a
sphere row per child) whose addresses, for the nodes of one level, lie a subtree apart: a cache
miss each on large trees. Here each inner node has one row holding everything a pass reads:

    [sphere of child 0 (4), sphere of child 1 (4), table row of each child (2), node id of each
     child (2)]

(the four ints bit-cast to the row's float type), and rows are in level order (breadth first,
left to right), so the children of consecutive frontier entries have consecutive rows, and a
pass reads one row per pair from a few contiguous stretches. The children's cones (back-face
culling only) are a second table of the same rows. The last row is a virtual parent whose only
child is the root (the second child's node id is -1: absent), so passes start from it for every
view.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import lax

__all__ = ["ROW_WIDTH", "expansion_table"]

#: Columns of a row: two spheres and four ints.
ROW_WIDTH = 12


def _int_dtype(dtype):
    return jnp.int64 if jnp.dtype(dtype).itemsize == 8 else jnp.int32


def expansion_table(sphere, cone, left, right, inner_nodes, inner_rank):
    """The expansion table of a tree (traced; call in jit).

    Args:
        sphere, cone: (N, 4) node spheres (radius negative for leaves) and cones.
        left, right: (N,) int32 children (-1 for leaves).
        inner_nodes: (I,) int32 inner node ids in level order; inner_rank: (N,) int32 row of
            each node (-1 for leaves).

    Returns:
        (rows (I + 1, :data:`ROW_WIDTH`) in the spheres' dtype, cone_rows (I + 1, 8) both
        children's cones, inner_node (I + 1,) int32 node id of each row: the virtual root's
        row holds the root, 0).
    """
    i32 = jnp.int32
    # children of the inner nodes, then the virtual root's: (root, absent)
    c0 = jnp.concatenate([left[inner_nodes], jnp.zeros(1, i32)])
    c1 = jnp.concatenate([right[inner_nodes], jnp.full(1, -1, i32)])
    c1s = jnp.maximum(c1, 0)
    ints = jnp.stack([inner_rank[c0], jnp.where(c1 >= 0, inner_rank[c1s], -1), c0, c1], 1)
    bits = lax.bitcast_convert_type(ints.astype(_int_dtype(sphere.dtype)), sphere.dtype)
    rows = jnp.concatenate([sphere[c0], sphere[c1s], bits], axis=1)
    cone_rows = jnp.concatenate([cone[c0], cone[c1s]], axis=1)
    return rows, cone_rows, jnp.concatenate([inner_nodes, jnp.zeros(1, i32)])
