"""Per-patch formulas of the substitutes for subdivision: triangular Bézier patches of degree 1–3.

Every substitute the thesis compares against (its Table 0.1, Figs. 0.4–0.5) maps one triangle's
local data to a polynomial triangle. All of them are written here as *Bézier control points*
(computed per triangle, cheap) times a *Bernstein basis table* evaluated once on the host at the
tessellation's barycentric points, so that evaluating a whole mesh is one dense matmul
``(P × K) @ (K × 3·faces)``, the same GEMM shape as the basis-function tables of BFT.

- ``linear``: degree 1, the flat triangle; normals interpolated linearly (Phong shading).
- ``phong``: Phong tessellation (Boubekeur & Alexa 2008). The paper's definition
  ``p(b) = (1-α) L(b) + α Σ_i b_i π_i(L(b))`` with ``π_i(q) = q - ((q - p_i)·n_i) n_i`` is a
  quadratic Bézier triangle (π_i is affine), with corners ``p_i`` and edge points
  ``(1-α)(p_i+p_j)/2 + α (π_i(p_j) + π_j(p_i))/2``. Normals: linear (Phong shading), as in the paper.
- ``pn``: PN triangles (Vlachos et al. 2001): cubic position patch, quadratic normal patch.
- ``qas``: Boubekeur & Schlick 2007: one quadratic patch per *input* triangle interpolating the
  limit positions of the six vertices that one Loop step puts on it (three corners, three edge
  vertices), and a quadratic interpolation of their six limit normals.

Barycentric convention: ``b = (b0, b1, b2)`` weights corners 0, 1, 2; control points of degree
``d`` are ordered by :func:`multi_indices`. Shapes: corners ``p`` (..., 3, 3), normals ``n``
(..., 3, 3) (unit), points ``bary`` (P, 3) NumPy; results (..., P, 3).

Example:
    >>> import numpy as np
    >>> p = np.array([[[0., 0, 0], [1, 0, 0], [0, 1, 0]]]); n = np.tile([0., 0, 1], (1, 3, 1))
    >>> pos, nrm = pn_patch(p, n, np.array([[1/3, 1/3, 1/3]]))
    >>> [round(float(x), 4) for x in pos[0, 0]], [float(x) for x in nrm[0, 0]]
    ([0.3333, 0.3333, 0.0], [0.0, 0.0, 1.0])
"""

from __future__ import annotations

from functools import lru_cache
from math import factorial

import jax.numpy as jnp
import numpy as np

__all__ = [
    "multi_indices",
    "bernstein_basis",
    "triangle_points",
    "phong_control",
    "pn_control",
    "pn_normal_control",
    "qas_control",
    "bezier_evaluate",
    "unit",
    "linear_patch",
    "phong_patch",
    "pn_patch",
    "qas_patch",
]

# Edges of a triangle in the order used for edge nodes (QAS midpoints): (0,1), (1,2), (2,0).
EDGES = ((0, 1), (1, 2), (2, 0))


@lru_cache(maxsize=None)
def multi_indices(degree: int) -> np.ndarray:
    """(K, 3) int: exponents (i, j, k), i+j+k = degree, lexicographically decreasing.

    K = (degree+1)(degree+2)/2. Degree 2: (2,0,0) (1,1,0) (1,0,1) (0,2,0) (0,1,1) (0,0,2).
    """
    rows = [(i, j, degree - i - j) for i in range(degree, -1, -1) for j in range(degree - i, -1, -1)]
    out = np.array(rows, dtype=np.int32)
    out.setflags(write=False)
    return out


def bernstein_basis(degree: int, bary) -> np.ndarray:
    """(P, K) float64 Bernstein polynomials of ``degree`` at barycentric points ``bary`` (P, 3).

    Rows sum to 1 (partition of unity); column order is :func:`multi_indices`.
    """
    bary = np.asarray(bary, dtype=np.float64).reshape(-1, 3)
    idx = multi_indices(degree)
    coef = np.array([factorial(degree) / (factorial(i) * factorial(j) * factorial(k)) for i, j, k in idx])
    return coef * np.prod(bary[:, None, :] ** idx[None, :, :], axis=-1)


def triangle_points(segments: int) -> np.ndarray:
    """(P, 3) float64 barycentric points of a triangle split into ``segments`` per edge.

    P = (s+1)(s+2)/2, ordered as :func:`multi_indices` (``segments``)/``segments``: the point with
    integer coordinates (i, j, k) has index ``(s-i)(s-i+1)/2 + (s-i-j)``.
    """
    return multi_indices(segments).astype(np.float64) / segments


def unit(v, eps: float = 1e-30):
    """Rows of ``v`` (..., 3) scaled to unit length (zero rows stay zero)."""
    norm2 = jnp.sum(v * v, axis=-1, keepdims=True)
    return v * jnp.where(norm2 > eps, 1.0 / jnp.sqrt(jnp.maximum(norm2, eps)), 0.0).astype(v.dtype)


def _dot(a, b):
    return jnp.sum(a * b, axis=-1, keepdims=True)


def phong_control(p, n, alpha):
    """(..., 6, 3) quadratic Bézier control points of Phong tessellation.

    Args:
        p: (..., 3, 3) corner positions. n: (..., 3, 3) unit corner normals.
        alpha: shape factor (0 gives the flat triangle; the paper uses 3/4).
    """
    p = jnp.asarray(p)
    n = jnp.asarray(n, p.dtype)

    def proj(i, j):  # π_i(p_j): p_j projected on the tangent plane of corner i
        return p[..., j, :] - _dot(p[..., j, :] - p[..., i, :], n[..., i, :]) * n[..., i, :]

    def edge(i, j):
        flat = 0.5 * (p[..., i, :] + p[..., j, :])
        return (1.0 - alpha) * flat + alpha * 0.5 * (proj(i, j) + proj(j, i))

    # order of multi_indices(2): 200, 110, 101, 020, 011, 002
    return jnp.stack([p[..., 0, :], edge(0, 1), edge(0, 2), p[..., 1, :], edge(1, 2), p[..., 2, :]], axis=-2)


def pn_control(p, n):
    """(..., 10, 3) cubic Bézier control points of a PN triangle (Vlachos et al. 2001).

    ``b_iij = (2 p_i + p_j - w_ij n_i)/3`` with ``w_ij = (p_j - p_i)·n_i`` (the edge third-point
    projected on corner i's tangent plane); centre ``E + (E - V)/2`` with E the mean of the six
    edge points and V the mean of the corners.
    """
    p = jnp.asarray(p)
    n = jnp.asarray(n, p.dtype)

    def near(i, j):  # control point next to corner i on edge (i, j)
        w = _dot(p[..., j, :] - p[..., i, :], n[..., i, :])
        return (2.0 * p[..., i, :] + p[..., j, :] - w * n[..., i, :]) / 3.0

    e = [near(0, 1), near(0, 2), near(1, 0), near(1, 2), near(2, 0), near(2, 1)]
    mean_e = sum(e) / 6.0
    mean_v = (p[..., 0, :] + p[..., 1, :] + p[..., 2, :]) / 3.0
    centre = mean_e + 0.5 * (mean_e - mean_v)
    # order of multi_indices(3): 300 210 201 120 111 102 030 021 012 003
    return jnp.stack([p[..., 0, :], e[0], e[1], e[2], centre, e[4], p[..., 1, :], e[3], e[5], p[..., 2, :]],
                     axis=-2)


def pn_normal_control(p, n):
    """(..., 6, 3) quadratic Bézier control normals of a PN triangle.

    Edge normal ``h_ij = n_i + n_j - v_ij (p_j - p_i)``, ``v_ij = 2 (p_j-p_i)·(n_i+n_j) / |p_j-p_i|²``
    (the mean normal mirrored in the plane perpendicular to the edge), normalized. The paper's
    normal patch is ``Σ n_ii b_i² + Σ_{i<j} h_ij b_i b_j`` (no multinomial 2), so the Bernstein
    control point returned for an edge is ``h_ij / 2``; the sum is normalized after evaluation.
    """
    p = jnp.asarray(p)
    n = jnp.asarray(n, p.dtype)

    def edge(i, j):
        d = p[..., j, :] - p[..., i, :]
        s = n[..., i, :] + n[..., j, :]
        dd = _dot(d, d)
        v = 2.0 * _dot(d, s) / jnp.where(dd > 0, dd, 1.0)
        return 0.5 * unit(s - v * d)

    return jnp.stack([n[..., 0, :], edge(0, 1), edge(0, 2), n[..., 1, :], edge(1, 2), n[..., 2, :]], axis=-2)


def qas_control(nodes):
    """(..., 6, 3) quadratic Bézier control points of the quadratic interpolating six nodes.

    Args:
        nodes: (..., 6, 3): values at the corners 0, 1, 2 then at the edge midpoints of (0,1),
            (1,2), (2,0). The Bézier edge point is ``2 m_ij - (v_i + v_j)/2``, so that the patch
            passes through ``m_ij`` at ``b = (1/2, 1/2, 0)``.
    """
    v = jnp.asarray(nodes)
    c = [v[..., i, :] for i in range(3)]

    def edge(k):
        i, j = EDGES[k]
        return 2.0 * v[..., 3 + k, :] - 0.5 * (c[i] + c[j])

    # order of multi_indices(2): 200, 110(=edge 01), 101(=edge 20), 020, 011(=edge 12), 002
    return jnp.stack([c[0], edge(0), edge(2), c[1], edge(1), c[2]], axis=-2)


def bezier_evaluate(ctrl, basis):
    """(..., P, 3) values of Bézier patches: ``Σ_k basis[p, k] · ctrl[..., k, :]``.

    Args:
        ctrl: (..., K, 3) control points per patch. basis: (P, K) from :func:`bernstein_basis`.
    """
    ctrl = jnp.asarray(ctrl)
    return jnp.einsum("pk,...kc->...pc", jnp.asarray(basis, ctrl.dtype), ctrl)


def linear_patch(p, n, bary):
    """Flat triangle, linearly interpolated normals: ((..., P, 3) positions, unit normals)."""
    b1 = bernstein_basis(1, bary)
    return bezier_evaluate(p, b1), unit(bezier_evaluate(jnp.asarray(n, jnp.asarray(p).dtype), b1))


def phong_patch(p, n, bary, *, alpha: float = 0.75):
    """Phong tessellation (α = 3/4 by default), linearly interpolated normals."""
    pos = bezier_evaluate(phong_control(p, n, alpha), bernstein_basis(2, bary))
    return pos, linear_patch(p, n, bary)[1]


def pn_patch(p, n, bary):
    """PN triangle: cubic positions, quadratic normals (normalized)."""
    pos = bezier_evaluate(pn_control(p, n), bernstein_basis(3, bary))
    return pos, unit(bezier_evaluate(pn_normal_control(p, n), bernstein_basis(2, bary)))


def qas_patch(nodes, node_normals, bary):
    """QAS: quadratic interpolation of six limit positions and of six limit normals (normalized).

    Args:
        nodes, node_normals: (..., 6, 3), corners then edge midpoints (01, 12, 20).
    """
    b2 = bernstein_basis(2, bary)
    return bezier_evaluate(qas_control(nodes), b2), unit(bezier_evaluate(qas_control(node_normals), b2))
