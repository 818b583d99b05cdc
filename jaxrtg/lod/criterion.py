"""The cut criterion, stated once: culled, small, emitted (see docs/lod.md).

For a node with centre c, radius r and a view at p with unit axis n, d = |c - p|, pixel angle
delta and threshold tau:

- culled iff dot(c - p, n) < -r (wholly behind the view plane), or, for pinhole views, wholly
  outside one side plane of the frustum; with back-face culling also iff theta + alpha < pi/2 and
  dot(axis, w) < -sin(theta + alpha), w = (p - c)/d, alpha = asin(min(r/d, 1));
- small iff d > r and r <= d sin(min(tau delta / 2, pi/2));
- code CULL if culled, else EMIT if small or a leaf, else REFINE.

A node is in a view's cut iff its code is EMIT and every ancestor's code is REFINE.
"""

from __future__ import annotations

import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.lod.tree import check_points_range
from jaxrtg.lod.views import Views

__all__ = ["CULL", "EMIT", "REFINE", "check_tau", "classify", "codes", "node_codes",
           "sin_half_angle"]

REFINE, EMIT, CULL = 0, 1, 2


def check_tau(tau) -> float:
    try:
        t = float(tau)
    except (TypeError, ValueError):
        raise InputError(f"tau must be a positive number, got {tau!r}") from None
    if not math.isfinite(t) or t <= 0:
        raise InputError(f"tau must be a positive finite number, got {tau}")
    return t


def sin_half_angle(tau: float, pixel_angle: float) -> float:
    """sin(min(tau * delta / 2, pi/2)): the small test's threshold on r/d."""
    return math.sin(min(tau * pixel_angle / 2, math.pi / 2))


def node_codes(tr: dict, va: dict, s, nodes, views, *, cull_backfaces: bool,
               with_margin: bool = False, kappa=1.0):
    """Codes (int32, REFINE/EMIT/CULL) of (view, node) pairs: :func:`codes` of gathered data.

    ``tr``: :class:`~jaxrtg.lod.tree.TreeArrays` (``sphere`` (N, 4) centre and radius, negative
    for leaves; ``cone`` (N, 4) axis and angle). ``va``: ``pose`` (K, 6) position and axis,
    ``planes`` (K, 12) or (K, 0). ``s``: scalar threshold from :func:`sin_half_angle`.
    ``nodes``, ``views``: int32 arrays of one shape.
    """
    planes = va["planes"][views] if va["planes"].shape[-1] else None
    cone = tr.cone[nodes] if cull_backfaces else None
    return codes(tr.sphere[nodes], cone, va["pose"][views], planes, s, with_margin=with_margin,
                 kappa=kappa)


def codes(sph, cone, pose, planes, s, *, with_margin: bool = False, kappa=1.0):
    """The criterion on gathered data, the kernel every pass calls; arrays broadcast together.

    ``sph`` (..., 4) centre and radius (negative for leaves); ``cone`` (..., 4) axis and angle, or
    None (no back-face culling); ``pose`` (..., 6) view position and axis; ``planes`` (..., 12)
    frustum normals or None (hemisphere views); ``s``: scalar from :func:`sin_half_angle`.
    Returns int32 codes REFINE / EMIT / CULL; with ``with_margin`` also the code's margin (see
    :func:`_margin`, the distance tests' margins weighted by ``kappa``).
    """
    # Component by component: reductions over a minor axis of 3 or 4 vectorize badly on CPU
    # (docs/lod.md, "What made the cut fast").
    w = [sph[..., k] - pose[..., k] for k in range(3)]
    r = jnp.abs(sph[..., 3])  # radius, stored negative for leaves (saves a gather)
    leaf = sph[..., 3] < 0
    d = jnp.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    culled = w[0] * pose[..., 3] + w[1] * pose[..., 4] + w[2] * pose[..., 5] < -r
    if planes is not None:
        for q in range(4):
            culled |= (w[0] * planes[..., 3 * q] + w[1] * planes[..., 3 * q + 1]
                       + w[2] * planes[..., 3 * q + 2]) < -r
    if cone is not None:
        pos = d > 0
        alpha = jnp.arcsin(jnp.minimum(jnp.where(pos, r / jnp.where(pos, d, 1), 1), 1))
        ta = cone[..., 3] + alpha
        toward = -(cone[..., 0] * w[0] + cone[..., 1] * w[1] + cone[..., 2] * w[2]) \
            / jnp.where(pos, d, 1)
        culled |= pos & (ta < jnp.pi / 2) & (toward < -jnp.sin(ta))
    small = (d > r) & (r <= d * s)
    code = jnp.where(culled, CULL, jnp.where(small | leaf, EMIT, REFINE)).astype(jnp.int32)
    if not with_margin:
        return code
    dot = w[0] * pose[..., 3] + w[1] * pose[..., 4] + w[2] * pose[..., 5]
    margin = _margin(code, dot + r, kappa * (d - r), kappa * (d * s - r) / s, leaf)
    if planes is not None or cone is not None:
        margin = jnp.zeros_like(margin)  # (no certificate: frustum and cone tests not bounded)
    return code, margin


def _margin(code, a, b1, b2, leaf):
    """How far a view may move before the code of a node can change: the distance of the
    deciding test values from their thresholds (see docs/lod.md and
    :func:`~jaxrtg.lod.certify.view_motion`). Culled: a = dot + r < 0 (moves by the position
    change plus distance times axis change); small: b1 = kappa (d - r) > 0 and b2 = kappa (d - r /
    s) >= 0 (d moves at most as much as the view position; weighted by kappa); leaves stay
    leaves."""
    cull_m = jnp.abs(a)
    emit_m = jnp.minimum(cull_m, jnp.where(leaf, jnp.inf, jnp.minimum(jnp.abs(b1), jnp.abs(b2))))
    # not small: whichever of d <= r, r > d s holds must keep holding
    not_small = jnp.maximum(jnp.where(b2 < 0, -b2, 0), jnp.where(b1 <= 0, -b1, 0))
    refine_m = jnp.minimum(cull_m, not_small)
    return jnp.where(code == CULL, cull_m, jnp.where(code == EMIT, emit_m, refine_m))


@partial(jax.jit, static_argnames=("cull_backfaces",))
def _classify_jit(tr, va, s, nodes, views, cull_backfaces):
    return node_codes(tr, va, s, nodes, views, cull_backfaces=cull_backfaces)


def classify(tree, views, tau, nodes, view_ids, *, cull_backfaces: bool = False) -> jax.Array:
    """Classify (view, node) pairs by the cut criterion, independently of ancestors.

    Args:
        tree: a :class:`~jaxrtg.lod.Tree`.
        views: :class:`~jaxrtg.lod.Views`.
        tau: threshold multiplier (> 0): a node is small when its angular size is at most tau
            pixels.
        nodes, view_ids: int arrays of one shape, node ids and view indices.
        cull_backfaces: also cull nodes whose normal cone faces away from the view.

    Returns:
        int32 codes of that shape: ``REFINE`` (0), ``EMIT`` (1: small or a leaf, not culled),
        ``CULL`` (2).

    Example:
        >>> codes = jaxrtg.lod.classify(tree, views, 1.0, cut.node, cut.view)  # doctest: +SKIP
        >>> bool((codes == jaxrtg.lod.EMIT).all())                            # doctest: +SKIP
        True
    """
    t = check_tau(tau)
    if not isinstance(views, Views):
        raise InputError(f"views must be jaxrtg.lod.Views, got {type(views).__name__}")
    nodes = np.asarray(nodes)
    view_ids = np.asarray(view_ids)
    if nodes.shape != view_ids.shape:
        raise InputError(f"nodes {nodes.shape} and view_ids {view_ids.shape} must have one shape")
    for name, ids, n in (("nodes", nodes, tree.num_nodes), ("view_ids", view_ids, views.num_views)):
        bad = (ids < 0) | (ids >= n)
        if bad.any():
            i = np.unravel_index(int(np.flatnonzero(bad)[0]), ids.shape)
            raise InputError(f"{name} must be in [0, {n}): {name}[{', '.join(map(str, i))}] is "
                             f"{ids[i]}")
    check_points_range("view positions", views.positions, tree.dtype)
    va = views.arrays(tree.dtype)
    s = jnp.asarray(sin_half_angle(t, views.pixel_angle), tree.dtype)
    return _classify_jit(tree.arrays, va, s, jnp.asarray(nodes, jnp.int32),
                         jnp.asarray(view_ids, jnp.int32), cull_backfaces=bool(cull_backfaces))
