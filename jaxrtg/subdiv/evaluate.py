"""Per-frame evaluation of a subdivision plan: one jit function of (plan, vertices).

1. Initial step M0 -> M1: per stencil tap count K, ``sum_t w[t] * V[idx[t]]`` unrolled (XLA fuses
   it into one loop; an einsum over gathered taps does not fuse, see PERFORMANCE.md).
2. M1 normals: face normals, summed over each vertex's incident faces (unrolled the same way),
   normalized.
3. The M1 vertices' own output points: a short stencil over their one-ring (from the owning
   patch's table row), unrolled like step 1. Then per configuration group: one gather of the control points, laid out (S, patches x 3), and
   one dense matmul with the group's table rows (P' x S), for positions and again for the M1
   normals (``normals="shading"``); with ``normals="limit"`` the position and two tangent
   tables are stacked into one (3P' x S) matmul.
4. The groups' outputs, concatenated, are the welded output (each vertex is owned by one patch).

Frames are a leading axis: (T, V, 3) runs the same per-frame program over the frames
(``lax.map``); ``jax.vmap`` of :func:`evaluate` batches it instead.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.subdiv.plan import Plan


class Subdivided(NamedTuple):
    """Output of :func:`evaluate`: ``positions`` and unit ``normals``, (N, 3) or (T, N, 3)."""

    positions: jax.Array
    normals: jax.Array


def _unit(x):
    # Explicit components: a keepdims reduction over a minor axis of 3 vectorizes badly on CPU
    # (6x slower measured on 1.5 M normals).
    sq = x[..., 0] * x[..., 0] + x[..., 1] * x[..., 1] + x[..., 2] * x[..., 2]
    return x * jax.lax.rsqrt(jnp.maximum(sq, jnp.finfo(x.dtype).tiny))[..., None]


def _tap_sum(x, idx: np.ndarray, w: np.ndarray | None):
    acc = None
    for t in range(idx.shape[0]):
        term = x[idx[t]] if w is None else jnp.asarray(w[t], x.dtype)[:, None] * x[idx[t]]
        acc = term if acc is None else acc + term
    return acc


def _dot(a, b):
    return jnp.dot(a, b, precision=jax.lax.Precision.HIGHEST)


def _points(plan: Plan, x, tables, k: int, finish=None):
    """All output points: the M1 vertices' stencils (unrolled tap sums), then per group one
    gather of the control points (S, n, 3) and one matmul (k P' x S) @ (S x 3n); concatenated
    along the point axis -> (k, N, 3), k = tables stacked (1: weights; 3: weights, tangents).
    ``finish`` (k = 1): applied to each group's (m, 3) points before the concatenation."""
    outs = [jnp.stack([_tap_sum(x, idx, w[j]) for j in range(k)]).reshape(k, -1)
            for idx, w in plan.vertex_taps]
    for g, tab in zip(plan.groups, tables):
        S, n = g.gather.shape
        o = _dot(jnp.asarray(tab, x.dtype), x[g.gather].reshape(S, n * 3))   # (k P', 3n)
        outs.append(o.reshape(k, -1))
    if finish is not None:
        outs = [finish(o.reshape(-1, 3)).reshape(1, -1) for o in outs]
    return jnp.concatenate(outs, axis=1).reshape(k, -1, 3)


def _frame(plan: Plan, v: jax.Array) -> Subdivided:
    """One frame: (V0, 3) -> (N, 3) positions and normals."""
    p1 = jnp.concatenate([_tap_sum(v, idx, w) for idx, w in plan.taps])  # (V1, 3) internal order
    if plan.normals == "limit":
        tabs = [np.concatenate([g.weights, g.tangent_u, g.tangent_v]) for g in plan.groups]
        pos, tu, tv = _points(plan, p1, tabs, 3)
        return Subdivided(pos, _unit(jnp.cross(tu, tv)))
    f = plan.m1_faces_internal
    fn = jnp.cross(p1[f[:, 1]] - p1[f[:, 0]], p1[f[:, 2]] - p1[f[:, 0]])  # (F1, 3)
    fn = jnp.concatenate([fn, jnp.zeros((1, 3), v.dtype)])               # padding face
    n1 = _unit(jnp.concatenate([_tap_sum(fn, idx, None) for idx in plan.normal_taps]))
    tabs = [g.weights for g in plan.groups]
    pos = _points(plan, p1, tabs, 1)[0]
    # Finish the positions before the normals start, so that the two halves' matmul outputs can
    # share one temporary buffer: past 32 MB a buffer is mmap-ed fresh, and page-faulted, on every
    # call (BigGuy at L = 5 crosses it: 2.4x slower without this).
    pos, n1 = jax.lax.optimization_barrier((pos, n1))
    # Normalized per group, before the concatenation: normalizing the concatenated (N, 3) took
    # one more full-size temporary (BigGuy L = 5: 29.6 -> 22.9 MB of temporaries, which keeps
    # them under glibc's 32 MiB mmap threshold: 5.6 instead of 6-12 ms per frame, donated).
    return Subdivided(pos, _points(plan, n1, tabs, 1, finish=_unit)[0])


@partial(jax.jit, static_argnums=0)
def _evaluate(plan: Plan, vertices: jax.Array) -> Subdivided:
    """(T, V0, 3) -> (T, N, 3), or (V0, 3) -> (N, 3). Frames run one after another
    (``lax.map``): on CPU a per-frame pass keeps every temporary frame-sized, which measured 1.7x
    faster at 16 frames than one frames-minor pass whose (T, N, 3) output needs a transposing
    copy."""
    if vertices.ndim == 2:
        # Inside the jit: slicing a (1, N, 3) result outside it is one more fresh output copy.
        return _frame(plan, vertices)
    if vertices.shape[0] == 1:
        return jax.tree.map(lambda a: a[None], _frame(plan, vertices[0]))
    return jax.lax.map(lambda v: _frame(plan, v), vertices)


def check_vertex_frames(vertices, rows: int, mismatch: str):
    """Eager checks of per-frame control points: (V, 3) or (T, V, 3) floats, V == ``rows``, finite
    when concrete (tracers pass through). ``mismatch`` completes the message "vertices has n rows
    but ...". Returns a JAX array of the input's rank. Shared by evaluate and substitute."""
    shape = tuple(np.shape(vertices))
    if len(shape) not in (2, 3) or shape[-1] != 3:
        raise InputError(f"vertices must be (V, 3) or (T, V, 3), got shape {shape}")
    if shape[-2] != rows:
        raise InputError(f"vertices has {shape[-2]} rows but {mismatch}")
    # (getattr's default would be evaluated eagerly, and np.asarray fails on tracers)
    dtype = np.dtype(vertices.dtype if hasattr(vertices, "dtype") else np.asarray(vertices).dtype)
    if dtype.kind != "f":
        raise InputError(f"vertices must be floating point, got dtype {dtype}")
    if not isinstance(vertices, jax.core.Tracer):
        finite = np.isfinite(np.asarray(vertices))
        if not finite.all():
            bad = np.argwhere(~finite)[0]
            raise InputError(f"vertices contain NaN or inf at index {tuple(int(b) for b in bad)}")
    return jnp.asarray(vertices)


def check_frames(plan: Plan, vertices):
    """Eager checks of ``vertices`` against the plan; returns it as a JAX array of its own rank,
    (V, 3) or (T, V, 3)."""
    if not isinstance(plan, Plan):
        raise InputError(f"plan must be a jaxrtg.subdiv.Plan, got {type(plan).__name__}")
    return check_vertex_frames(vertices, plan.num_input_vertices,
                               f"the plan was built for {plan.num_input_vertices} input vertices")


def check_vertices(plan: Plan, vertices):
    """:func:`check_frames`, returning (T, V, 3) (a single frame gets T = 1)."""
    v = check_frames(plan, vertices)
    return v if v.ndim == 3 else v[None]


def evaluate(plan: Plan, vertices) -> Subdivided:
    """Subdivided positions and unit normals of ``vertices`` under ``plan`` (jit; vmap/grad ok).

    Args:
        plan: from :func:`jaxrtg.subdiv.plan`.
        vertices: (V0, 3) or (T, V0, 3) float32 or float64 control points.

    Returns:
        :class:`Subdivided` with ``positions`` and ``normals`` of shape (N, 3) or (T, N, 3),
        N = ``plan.num_vertices``, the dtype of ``vertices``.

    Raises:
        InputError: wrong shape, a vertex count other than the plan's, a non-float dtype, NaN or
            inf coordinates (checked when the values are concrete).

    Example:
        >>> import jaxrtg
        >>> m = jaxrtg.mesh.octahedron()
        >>> out = jaxrtg.subdiv.evaluate(jaxrtg.subdiv.plan(m.faces, level=2), m.vertices)
        >>> out.normals.shape
        (66, 3)
    """
    return _evaluate(plan, check_frames(plan, vertices))
