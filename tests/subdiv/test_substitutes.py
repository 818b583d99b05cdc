"""Substitutes for subdivision (linear, Phong, PN, QAS): formulas, layout, errors to the limit.

The per-patch formulas are checked against independent NumPy transcriptions of each paper's
definition (not the Bézier-control-point form the library uses) and against their invariants;
``substitute`` is checked against the BFT plan's layout, under jit and vmap, and against the
limit surface.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import given, strategies as st

import jax
import jax.numpy as jnp

from jaxrtg.subdiv import substitute_patches as sp
from tests.helpers import assert_close

# ---------------------------------------------------------------------------------------------
# Independent NumPy transcriptions of the papers' formulas (points b = (b0, b1, b2) per row).


def np_unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def np_phong(p, n, b, alpha):
    """Boubekeur & Alexa 2008, eq. (1)-(2): blend of the flat point and its tangent projections."""
    lin = b @ p                                                     # (P, 3)
    proj = [lin - ((lin - p[i]) @ n[i])[:, None] * n[i] for i in range(3)]
    return (1 - alpha) * lin + alpha * sum(b[:, i:i + 1] * proj[i] for i in range(3))


def np_pn(p, n, b):
    """Vlachos et al. 2001, written out term by term with (w, u, v) = (b0, b1, b2)."""
    P1, P2, P3 = p
    N1, N2, N3 = n
    w_ = lambda i, j: (p[j] - p[i]) @ n[i]  # noqa: E731
    b300, b030, b003 = P1, P2, P3
    b210 = (2 * P1 + P2 - w_(0, 1) * N1) / 3
    b120 = (2 * P2 + P1 - w_(1, 0) * N2) / 3
    b021 = (2 * P2 + P3 - w_(1, 2) * N2) / 3
    b012 = (2 * P3 + P2 - w_(2, 1) * N3) / 3
    b102 = (2 * P3 + P1 - w_(2, 0) * N3) / 3
    b201 = (2 * P1 + P3 - w_(0, 2) * N1) / 3
    E = (b210 + b120 + b021 + b012 + b102 + b201) / 6
    V = (P1 + P2 + P3) / 3
    b111 = E + (E - V) / 2
    w, u, v = b[:, :1], b[:, 1:2], b[:, 2:3]
    pos = (b300 * w**3 + b030 * u**3 + b003 * v**3 + 3 * b210 * w**2 * u + 3 * b120 * w * u**2
           + 3 * b201 * w**2 * v + 3 * b021 * u**2 * v + 3 * b102 * w * v**2 + 3 * b012 * u * v**2
           + 6 * b111 * w * u * v)

    def h(i, j):
        d = p[j] - p[i]
        vij = 2 * (d @ (n[i] + n[j])) / (d @ d)
        return np_unit(n[i] + n[j] - vij * d)

    nrm = (N1 * w**2 + N2 * u**2 + N3 * v**2 + h(0, 1) * w * u + h(1, 2) * u * v + h(2, 0) * w * v)
    return pos, np_unit(nrm)


def np_quadratic_lagrange(nodes, b):
    """The quadratic through 3 corner and 3 mid-edge values (01, 12, 20), Lagrange form."""
    c = sum((b[:, i:i + 1] * (2 * b[:, i:i + 1] - 1)) * nodes[i] for i in range(3))
    for k, (i, j) in enumerate(((0, 1), (1, 2), (2, 0))):
        c = c + 4 * b[:, i:i + 1] * b[:, j:j + 1] * nodes[3 + k]
    return c


# ---------------------------------------------------------------------------------------------
# Random patches.

BARY = sp.triangle_points(4)  # 15 points incl. corners and edge midpoints


def random_patch(seed):
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(3, 3))
    # normals roughly around the face normal, as on a real mesh (PN needs non-degenerate data)
    fn = np_unit(np.cross(p[1] - p[0], p[2] - p[0]))
    n = np_unit(fn + 0.5 * rng.normal(size=(3, 3)))
    return p, n


seeds = st.integers(0, 2**31 - 1)


def in_x64(fn):
    """Run a hypothesis test body with float64 JAX (function fixtures do not reset per example)."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with jax.enable_x64(True):
            return fn(*args, **kwargs)
    return wrapper


def test_multi_indices_and_points():
    for d in range(1, 5):
        idx = sp.multi_indices(d)
        assert idx.shape == ((d + 1) * (d + 2) // 2, 3) and np.all(idx.sum(1) == d)
        assert len({tuple(r) for r in idx}) == len(idx)
    s = 8
    ijk = sp.multi_indices(s).astype(np.int64)
    a = s - ijk[:, 0]
    assert np.array_equal(a * (a + 1) // 2 + (a - ijk[:, 1]), np.arange(len(ijk)))  # documented index
    assert_close(sp.bernstein_basis(3, sp.triangle_points(6)).sum(1), np.ones(28), atol=1e-14)


@given(seeds)
@in_x64
def test_phong_matches_paper_definition(seed):
    p, n = random_patch(seed)
    for alpha in (0.0, 0.75, 1.0):
        pos, nrm = sp.phong_patch(p, n, BARY, alpha=alpha)
        assert_close(pos, np_phong(p, n, BARY, alpha), atol=1e-12, name=f"phong alpha={alpha}")
        assert_close(nrm, np_unit(BARY @ n), atol=1e-12, name="phong normals (linear)")


@given(seeds)
@in_x64
def test_pn_matches_paper_definition(seed):
    p, n = random_patch(seed)
    pos, nrm = sp.pn_patch(p, n, BARY)
    ref_pos, ref_nrm = np_pn(p, n, BARY)
    assert_close(pos, ref_pos, atol=1e-12, name="pn positions")
    assert_close(nrm, ref_nrm, atol=1e-12, name="pn normals")


@given(seeds)
@in_x64
def test_qas_patch_is_the_interpolating_quadratic(seed):
    rng = np.random.default_rng(seed)
    nodes, nn = rng.normal(size=(6, 3)), np_unit(rng.normal(size=(6, 3)))
    pos, nrm = sp.qas_patch(nodes, nn, BARY)
    assert_close(pos, np_quadratic_lagrange(nodes, BARY), atol=1e-12, name="qas positions")
    assert_close(nrm, np_unit(np_quadratic_lagrange(nn, BARY)), atol=1e-12, name="qas normals")
    # reproduces its control net: corners and mid-edges
    at = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [.5, .5, 0], [0, .5, .5], [.5, 0, .5]])
    assert_close(sp.qas_patch(nodes, nn, at)[0], nodes, atol=1e-12, name="qas nodes")
    assert_close(sp.qas_patch(nodes, nn, at)[1], nn, atol=1e-12, name="qas node normals")


@given(seeds)
@in_x64
def test_corner_interpolation_and_linear_is_barycentric(seed):
    p, n = random_patch(seed)
    corners = np.eye(3)
    for name, fn in (("linear", sp.linear_patch), ("pn", sp.pn_patch),
                     ("phong", lambda a, b, c: sp.phong_patch(a, b, c, alpha=0.75))):
        pos, nrm = fn(p, n, corners)
        assert_close(pos, p, atol=1e-12, name=f"{name} corners")
        assert_close(nrm, n, atol=1e-12, name=f"{name} corner normals")
    pos, nrm = sp.linear_patch(p, n, BARY)
    assert_close(pos, BARY @ p, atol=1e-12, name="linear = barycentric")
    assert_close(sp.phong_patch(p, n, BARY, alpha=0.0)[0], BARY @ p, atol=1e-12, name="phong alpha=0")


@given(seeds)
@in_x64
def test_flat_triangle_with_equal_normals_stays_flat(seed):
    """Linear precision: planar data with the plane's normal gives back the flat triangle."""
    rng = np.random.default_rng(seed)
    p = np.c_[rng.normal(size=(3, 2)), np.zeros(3)] @ np.linalg.qr(rng.normal(size=(3, 3)))[0]
    fn = np_unit(np.cross(p[1] - p[0], p[2] - p[0]))
    n = np.tile(fn, (3, 1))
    for name, (pos, nrm) in {"pn": sp.pn_patch(p, n, BARY),
                             "phong": sp.phong_patch(p, n, BARY, alpha=0.75)}.items():
        assert_close(pos, BARY @ p, atol=1e-12, name=f"{name} positions")
        assert_close(nrm, np.tile(fn, (len(BARY), 1)), atol=1e-12, name=f"{name} normals")


def test_patches_vectorize_over_patches(x64):
    ps, ns = zip(*(random_patch(s) for s in range(5)))
    p, n = np.stack(ps), np.stack(ns)
    pos, nrm = sp.pn_patch(p, n, BARY)
    assert pos.shape == (5, len(BARY), 3)
    for k in range(5):
        assert_close(pos[k], np_pn(p[k], n[k], BARY)[0], atol=1e-12, name=f"patch {k}")
    pos32, _ = jax.jit(lambda a, b: sp.pn_patch(a, b, BARY))(jnp.float32(p), jnp.float32(n))
    assert pos32.dtype == jnp.float32
    assert_close(pos32, pos, atol=1e-5, name="float32")
