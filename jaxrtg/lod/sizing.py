"""Exact cut sizes without a frontier: the capacity a cut needs, found in one step.

A breadth-first cut needs buffers for its emitted pairs and frontier; their capacity is a static
shape, so every capacity compiles anew. :func:`needed_capacity` instead walks each view's cut
stacklessly in depth-first pre-order (node ids are pre-order: a node's left child is the next
id, and the node after its subtree is ``id + size``): test the node; refine into ``id + 1``,
else count it (emitted or culled) and skip to ``id + size``. That needs no memory but a node id
per view, and gives each view's emitted and culled counts exactly (the same criterion code).

Why the counts bound the capacity: at a pass boundary the live pairs (emitted so far plus the
frontier) number at most E + C, the final emitted plus culled pairs, since every frontier pair
refines and so covers at least two final items of its own subtree. So ``max(E + C, 4 C, K)``
pairs (the culled region is a quarter of the capacity) hold the cut.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxrtg.lod.criterion import CULL, EMIT, REFINE, codes

__all__ = ["needed_capacity", "walk_counts"]

#: Walk steps per loop iteration (the loop's own overhead is paid once per this many steps).
UNROLL = 8


@partial(jax.jit, static_argnames=("cull_backfaces",))
def _walk_jit(tr, va, s, cull_backfaces: bool):
    K = va["pose"].shape[0]
    n_nodes = tr.sphere.shape[0]
    pose = va["pose"]
    planes = va["planes"] if va["planes"].shape[-1] else None
    i32 = jnp.int32

    def step(c):
        n, e, cu, tests = c
        live = n < n_nodes
        m = jnp.minimum(n, n_nodes - 1)
        code = codes(tr.sphere[m], tr.cone[m] if cull_backfaces else None, pose, planes, s)
        e += (live & (code == EMIT)).astype(i32)
        cu += (live & (code == CULL)).astype(i32)
        n = jnp.where(live, jnp.where(code == REFINE, n + 1, n + tr.size[m]), n)
        return n, e, cu, tests + jnp.sum(live, dtype=i32)

    def body(c):
        for _ in range(UNROLL):
            c = step(c)
        return c

    z = jnp.zeros(K, i32)
    _, e, cu, tests = lax.while_loop(lambda c: jnp.any(c[0] < n_nodes), body,
                                     (z, z, z, i32(0)))
    return e, cu, tests


def walk_counts(tree, views, s, cull_backfaces: bool):
    """((K,) emitted and (K,) culled pairs per view, tests) of the cut of ``views`` through
    ``tree`` at threshold ``s`` (:func:`~jaxrtg.lod.criterion.sin_half_angle`), as NumPy."""
    va = views.arrays(tree.dtype)
    e, c, tests = jax.device_get(_walk_jit(tree.arrays, va, jnp.asarray(s, tree.dtype),
                                           cull_backfaces=bool(cull_backfaces)))
    return e, c, int(tests)


def needed_capacity(emitted: np.ndarray, culled: np.ndarray, views_per_device: int) -> int:
    """The capacity (pairs, per device) that holds the cut with per-view counts ``emitted``,
    ``culled`` (K,) when the views are split into blocks of ``views_per_device``."""
    need = 0
    for lo in range(0, len(emitted), views_per_device):
        e = int(np.sum(emitted[lo:lo + views_per_device]))
        c = int(np.sum(culled[lo:lo + views_per_device]))
        need = max(need, e + c, 4 * c, views_per_device)
    return need
