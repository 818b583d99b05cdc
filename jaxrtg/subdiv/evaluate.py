"""Per-frame evaluation of a subdivision plan: one jit function of (plan, vertices).

1. Initial step M0 -> M1: per stencil tap count K, ``sum_t w[t] * V[idx[t]]`` unrolled (XLA fuses
   it into one loop; an einsum over gathered taps does not fuse, see PERFORMANCE.md).
2. M1 normals: face normals, summed over each vertex's incident faces (unrolled the same way),
   normalized.
3. Per configuration group: one gather of the control points, laid out (S, frames x patches x 3),
   and one dense matmul with the group's table rows (P' x S), for positions and again for the
   M1 normals (``normals="shading"``); with ``normals="limit"`` the position and two tangent
   tables are stacked into one (3P' x S) matmul.
4. The groups' outputs, concatenated, are the welded output (each vertex is owned by one patch).

Frames are a leading axis: (T, V, 3) is evaluated with frames minor, (V, 3 T), so every gather
and matmul moves T frames at once.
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
    return x * jax.lax.rsqrt(jnp.maximum(jnp.sum(x * x, axis=-1, keepdims=True),
                                         jnp.finfo(x.dtype).tiny))


def _tap_sum(x, idx: np.ndarray, w: np.ndarray | None):
    acc = None
    for t in range(idx.shape[0]):
        term = x[idx[t]] if w is None else jnp.asarray(w[t], x.dtype)[:, None] * x[idx[t]]
        acc = term if acc is None else acc + term
    return acc


def _dot(a, b):
    return jnp.dot(a, b, precision=jax.lax.Precision.HIGHEST)


def _groups(plan: Plan, x, T: int, tables):
    """Per group: gather control points (S, T, n, 3), one matmul, flatten to (T, P' n 3);
    concatenated over groups along the point axis -> (T, rows, N, 3) with rows = table rows
    stacked in ``tables`` (1 for plain weights, 3 for weights + two tangents)."""
    outs = []
    for g, tab in zip(plan.groups, tables):
        S, n = g.gather.shape
        ctrl = jnp.transpose(x[g.gather].reshape(S, n, T, 3), (0, 2, 1, 3)).reshape(S, T * n * 3)
        o = _dot(jnp.asarray(tab, x.dtype), ctrl)                      # (k P', T n 3)
        k = tab.shape[0] // len(g.rows)
        outs.append(jnp.transpose(o.reshape(k, len(g.rows), T, n * 3), (0, 2, 1, 3)).reshape(k, T, -1))
    return jnp.concatenate(outs, axis=2).reshape(outs[0].shape[0], T, -1, 3)


@partial(jax.jit, static_argnums=0)
def _evaluate(plan: Plan, vertices: jax.Array) -> Subdivided:
    T, V0, _ = vertices.shape
    dt = vertices.dtype
    x = jnp.moveaxis(vertices, 0, 1).reshape(V0, 3 * T)           # frames minor
    p1 = jnp.concatenate([_tap_sum(x, idx, w) for idx, w in plan.taps])  # (V1, 3T) internal
    V1 = p1.shape[0]
    if plan.normals == "limit":
        tabs = [np.concatenate([g.weights, g.tangent_u, g.tangent_v]) for g in plan.groups]
        pos, tu, tv = _groups(plan, p1, T, tabs)
        return Subdivided(pos, _unit(jnp.cross(tu, tv)))
    p = p1.reshape(V1, T, 3)
    f = plan.m1_faces_internal
    fn = jnp.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]])  # (F1, T, 3)
    fn = jnp.concatenate([fn, jnp.zeros((1, T, 3), dt)])             # padding face
    n1 = _unit(jnp.concatenate([_tap_sum(fn, idx, None) for idx in plan.normal_taps]))
    tabs = [g.weights for g in plan.groups]
    pos = _groups(plan, p1, T, tabs)[0]
    # Order the two halves so that their temporaries can share memory (fresh buffers above a
    # few tens of MB page-fault on every call on CPU, see PERFORMANCE.md).
    pos, n1 = jax.lax.optimization_barrier((pos, n1))
    nrm = _unit(_groups(plan, n1.reshape(V1, 3 * T), T, tabs)[0])
    return Subdivided(pos, nrm)


def check_vertices(plan: Plan, vertices):
    """Eager checks of ``vertices`` against the plan; returns it as a JAX array (T, V, 3)."""
    if not isinstance(plan, Plan):
        raise InputError(f"plan must be a jaxrtg.subdiv.Plan, got {type(plan).__name__}")
    shape = tuple(np.shape(vertices))
    if len(shape) not in (2, 3) or shape[-1] != 3:
        raise InputError(f"vertices must be (V, 3) or (T, V, 3), got shape {shape}")
    if shape[-2] != plan.num_input_vertices:
        raise InputError(f"vertices has {shape[-2]} rows but the plan was built for "
                         f"{plan.num_input_vertices} input vertices")
    dtype = np.dtype(vertices.dtype if hasattr(vertices, "dtype") else np.asarray(vertices).dtype)
    if dtype.kind != "f":
        raise InputError(f"vertices must be floating point, got dtype {dtype}")
    if not isinstance(vertices, jax.core.Tracer):
        finite = np.isfinite(np.asarray(vertices))
        if not finite.all():
            bad = np.argwhere(~finite)[0]
            raise InputError(f"vertices contain NaN or inf at index {tuple(int(b) for b in bad)}")
    v = jnp.asarray(vertices)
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
    v = check_vertices(plan, vertices)
    out = _evaluate(plan, v)
    if np.ndim(vertices) == 2:
        return Subdivided(out.positions[0], out.normals[0])
    return out
