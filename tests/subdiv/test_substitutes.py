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


# ---------------------------------------------------------------------------------------------
# substitute(): layout, references, jit/vmap, errors to the limit surface, bad input.

import igl  # noqa: E402

import jaxrtg  # noqa: E402
from jaxrtg.errors import InputError  # noqa: E402
from jaxrtg.subdiv import plan as bft_plan, evaluate, substitute, substitute_plan, vertex_normals  # noqa: E402
from reference import subdiv as ref  # noqa: E402

METHODS = ("linear", "phong", "pn", "qas")
LEVEL = 2


@pytest.fixture(scope="module")
def irregular():
    m = jaxrtg.mesh.irregular()
    return np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int32)


def np_vertex_normals(V, F):
    return igl.per_vertex_normals(V, F.astype(np.int64), igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_AREA)


def np_qas_nodes(V, F):
    """Independent QAS data: the reference's one Loop step and limit masks; the edge vertex of
    input edge (a, b) is the one level-1 vertex adjacent to both a and b."""
    p1 = ref.plan(F, level=1, limit=True, normals="limit")
    out = ref.evaluate(p1, V)
    F1, P, N = p1.faces, out.positions, out.normals
    V1 = P
    nb = [set() for _ in range(len(V1))]
    for f in F1:
        for i in range(3):
            nb[f[i]].update((f[(i + 1) % 3], f[(i + 2) % 3]))

    def e(a, b):
        (c,) = nb[a] & nb[b]
        return c

    nodes = np.array([[a, b, c, e(a, b), e(b, c), e(c, a)] for a, b, c in F])
    return P[nodes], N[nodes]


def np_substitute(V, F, method, source_face, source_bary):
    """Each method evaluated with the papers' formulas at (source_face, source_bary), face by face."""
    pos = np.zeros((len(source_face), 3))
    nrm = np.zeros_like(pos)
    n = np_vertex_normals(V, F)
    if method == "qas":
        qp, qn = np_qas_nodes(V, F)
    for f in np.unique(source_face):
        sel = source_face == f
        b = source_bary[sel]
        p, nn = V[F[f]], n[F[f]]
        if method == "linear":
            pos[sel], nrm[sel] = b @ p, np_unit(b @ nn)
        elif method == "phong":
            pos[sel], nrm[sel] = np_phong(p, nn, b, 0.75), np_unit(b @ nn)
        elif method == "pn":
            pos[sel], nrm[sel] = np_pn(p, nn, b)
        else:
            pos[sel], nrm[sel] = np_quadratic_lagrange(qp[f], b), np_unit(np_quadratic_lagrange(qn[f], b))
    return pos, nrm


def test_vertex_normals_are_libigl_area_weighted(irregular):
    V, F = irregular
    with jax.enable_x64(True):
        assert_close(vertex_normals(jnp.asarray(V), F), np_vertex_normals(V, F), atol=1e-12, name="normals")


def test_layout_is_the_plan_layout(irregular):
    V, F = irregular
    plan = bft_plan(F, level=LEVEL)
    for method in METHODS:
        sp_ = substitute_plan(F, method=method, level=LEVEL)
        assert sp_.num_vertices == plan.num_vertices
        assert np.array_equal(sp_.faces, plan.faces), method
        out = substitute(np.float32(V), F, method=method, level=LEVEL)
        assert out.positions.shape == out.normals.shape == (plan.num_vertices, 3)
        assert out.positions.dtype == jnp.float32
        assert type(out) is type(evaluate(plan, np.float32(V)))


@pytest.mark.parametrize("method", METHODS)
def test_substitute_matches_numpy_reference(irregular, method):
    """Every output vertex equals the paper's formula at the plan's (source_face, source_bary)."""
    V, F = irregular
    plan = bft_plan(F, level=LEVEL)
    with jax.enable_x64(True):
        out = substitute(jnp.asarray(V), F, method=method, level=LEVEL)
        assert out.positions.dtype == jnp.float64
    pos, nrm = np_substitute(V, F, method, np.asarray(plan.source_face), np.asarray(plan.source_bary))
    assert_close(out.positions, pos, atol=1e-10, name=f"{method} positions")
    assert_close(out.normals, nrm, atol=1e-9, name=f"{method} normals")


def test_linear_is_barycentric_interpolation_at_source_bary(irregular):
    V, F = irregular
    plan = bft_plan(F, level=3)
    with jax.enable_x64(True):
        out = substitute(jnp.asarray(V), F, method="linear", level=3)
    expect = np.einsum("nk,nkc->nc", plan.source_bary, V[F[plan.source_face]])
    assert_close(out.positions, expect, atol=1e-12, name="linear positions")


def test_qas_interpolates_the_limit_at_level1_vertices(irregular):
    """QAS passes through the limit surface at the six level-1 vertices of every input face."""
    V, F = irregular
    truth = evaluate(bft_plan(F, level=LEVEL, limit=True, normals="limit"), np.float32(V))
    out = substitute(np.float32(V), F, method="qas", level=LEVEL)
    plan = bft_plan(F, level=LEVEL)
    on_m1 = np.all(np.isin(plan.source_bary * 2, [0.0, 1.0, 2.0]), axis=1)
    assert on_m1.sum() == len(V) + jaxrtg.mesh.edges(F).num_edges
    assert_close(np.asarray(out.positions)[on_m1], np.asarray(truth.positions)[on_m1], atol=2e-6,
                 name="qas at level-1 vertices")
    assert_close(np.asarray(out.normals)[on_m1], np.asarray(truth.normals)[on_m1], atol=2e-5,
                 name="qas normals at level-1 vertices")


@pytest.mark.parametrize("method", METHODS)
def test_jit_and_vmap_equal_a_loop(irregular, method):
    V, F = irregular
    rng = np.random.default_rng(1)
    frames = np.float32(V[None] + 0.02 * rng.normal(size=(3, *V.shape)))
    looped = [substitute(f, F, method=method, level=LEVEL) for f in frames]
    fn = lambda v: substitute(v, F, method=method, level=LEVEL)  # noqa: E731
    for name, out in (("vmap", jax.vmap(fn)(frames)), ("batched", fn(frames)),
                      ("jit+vmap", jax.jit(jax.vmap(fn))(frames))):
        for t in range(3):
            assert_close(out.positions[t], looped[t].positions, atol=2e-6, name=f"{name} positions {t}")
            assert_close(out.normals[t], looped[t].normals, atol=2e-6, name=f"{name} normals {t}")
    assert_close(jax.jit(fn)(frames[0]).positions, looped[0].positions, atol=2e-6, name="jit")


@pytest.fixture(scope="module")
def sphere():
    """A smooth closed mesh: the icosahedron refined twice (reference Loop), projected to the sphere."""
    m = jaxrtg.mesh.icosahedron()
    p2 = ref.plan(np.asarray(m.faces), level=2)
    return np_unit(ref.evaluate(p2, np.asarray(m.vertices)).positions), p2.faces.astype(np.int32)


def test_errors_to_the_limit_surface(sphere):
    """QAS is far closer to the Loop limit than linear; linear, Phong and PN interpolate the
    control vertices, so at those vertices their error is the same (the control point's distance
    to its limit point). PN and Phong are *not* closer than linear here: they bulge out of the
    control polyhedron towards the sphere while the limit surface shrinks inside it."""
    V, F = sphere
    diag = np.linalg.norm(V.max(0) - V.min(0))
    plan = bft_plan(F, level=LEVEL)
    with jax.enable_x64(True):
        Vj = jnp.asarray(V)
        truth = evaluate(bft_plan(F, level=LEVEL, limit=True, normals="limit"), Vj)
        errs = {}
        for method in METHODS:
            d = np.linalg.norm(np.asarray(substitute(Vj, F, method=method, level=LEVEL).positions)
                               - np.asarray(truth.positions), axis=1) / diag
            errs[method] = d
    for method, d in errs.items():
        print(f"{method:6s} max {d.max():.3e}  rms {np.sqrt(np.mean(d**2)):.3e}")
    rms = {m: np.sqrt(np.mean(d**2)) for m, d in errs.items()}
    assert errs["qas"].max() < 0.2 * errs["linear"].max() and rms["qas"] < 0.2 * rms["linear"]
    corner = np.isin(plan.source_bary, [1.0]).any(1)
    assert corner.sum() == len(V)
    for method in ("phong", "pn"):
        assert_close(errs[method][corner], errs["linear"][corner], atol=1e-12, name=f"{method} corners")
    assert np.all(errs["linear"][corner] > 0)  # the limit surface does not interpolate


@pytest.mark.parametrize("kwargs, match", [
    (dict(method="bezier", level=2), "method must be one of"),
    (dict(method="pn", level=0), "level must be an integer >= 1"),
    (dict(method="pn", level=-1), "level must be an integer >= 1"),
    (dict(method="pn", level=1.5), "level must be an integer >= 1"),
    (dict(method="pn", level=True), "level must be an integer >= 1"),
    (dict(method="phong", level=2, alpha=float("nan")), "alpha must be finite"),
])
def test_bad_options(irregular, kwargs, match):
    V, F = irregular
    with pytest.raises(InputError, match=match):
        substitute(V, F, **kwargs)


def test_bad_faces_and_vertices(irregular):
    V, F = irregular
    quads = np.array([[0, 1, 2, 3]])
    with pytest.raises(InputError, match=r"need triangles.*\(1, 4\).*quads"):
        substitute(V[:4], quads, method="linear", level=1)
    with pytest.raises(InputError, match="faces is empty"):
        substitute(V, np.zeros((0, 3), np.int32), method="linear", level=1)
    with pytest.raises(InputError, match="integer indices"):
        substitute(V, F.astype(np.float64), method="linear", level=1)
    with pytest.raises(InputError, match="negative index at face 0"):
        substitute(V, np.array([[0, -1, 2]]), method="linear", level=1)
    with pytest.raises(InputError, match=f"vertices has {len(V) - 1} rows but faces index {len(V)}"):
        substitute(V[:-1], F, method="linear", level=1)
    with pytest.raises(InputError, match=r"must be \(V, 3\) or \(T, V, 3\)"):
        substitute(V[:, :2], F, method="linear", level=1)
    with pytest.raises(InputError, match="floating point"):
        substitute(V.astype(np.int32), F, method="linear", level=1)
    bad = V.copy()
    bad[7, 1] = np.nan
    with pytest.raises(InputError, match=r"NaN or inf at index \(7, 1\)"):
        substitute(bad, F, method="linear", level=1)
    with pytest.raises(InputError, match="non-manifold|manifold"):
        substitute(V[:5], np.array([[0, 1, 2], [0, 1, 3], [0, 1, 4]]), method="linear", level=1)


@given(st.integers(0, 2**31 - 1), st.sampled_from(METHODS))
@in_x64
def test_similarity_invariance(seed, method):
    """Every substitute commutes with rotations, uniform scalings and translations (the normals
    rotate with the surface)."""
    m = jaxrtg.mesh.irregular()
    V, F = np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int32)
    rng = np.random.default_rng(seed)
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    R = q * np.sign(np.diag(r))
    if np.linalg.det(R) < 0:
        R[:, 0] *= -1
    s, t = float(rng.uniform(0.3, 3.0)), rng.normal(size=3)
    a = substitute(jnp.asarray(V), F, method=method, level=1)
    b = substitute(jnp.asarray(s * V @ R.T + t), F, method=method, level=1)
    assert_close(b.positions, s * np.asarray(a.positions) @ R.T + t, atol=1e-9, name=f"{method} positions")
    assert_close(b.normals, np.asarray(a.normals) @ R.T, atol=1e-9, name=f"{method} normals")


def test_no_retrace_between_frames(irregular):
    from jaxrtg.subdiv.substitutes import _jitted

    V, F = irregular
    plan = substitute_plan(F, method="pn", level=LEVEL)
    substitute(np.float32(V), F, method="pn", level=LEVEL)
    size = _jitted(plan)._cache_size()
    for k in range(1, 4):
        substitute(np.float32(V * (1 + 0.1 * k)), F, method="pn", level=LEVEL)
    assert _jitted(plan)._cache_size() == size


@pytest.mark.slow
@pytest.mark.parametrize("method", METHODS)
def test_gradient_matches_finite_differences_every_method(irregular, method):
    _check_gradient(irregular, (method,))


def test_gradient_matches_finite_differences(irregular):
    """Bounded form: the two nonlinear methods with the most terms (PN, QAS)."""
    _check_gradient(irregular, ("pn", "qas"))


def _check_gradient(irregular, methods):
    """substitute is differentiable in the vertices: jax.grad of a loss vs central differences."""
    V, F = irregular
    with jax.enable_x64(True):
        w = jnp.asarray(np.random.default_rng(3).normal(size=(bft_plan(F, level=1).num_vertices, 3)))

        def loss(v, method):
            out = substitute(v, F, method=method, level=1)
            return jnp.sum(w * out.positions) + jnp.sum(w * out.normals)

        for method in methods:
            g = np.asarray(jax.grad(loss)(jnp.asarray(V), method))
            for i, c in ((5, 0), (40, 2)):
                e = np.zeros_like(V)
                e[i, c] = 1e-6
                fd = (loss(jnp.asarray(V + e), method) - loss(jnp.asarray(V - e), method)) / 2e-6
                assert abs(g[i, c] - float(fd)) < 1e-5 * max(1.0, abs(float(fd))), (method, i, c, g[i, c], fd)


def test_open_planar_mesh_stays_in_its_plane():
    """An open planar grid (boundary rules in QAS's limit step): every substitute stays in the
    plane with the plane's normal; linear, Phong and PN reproduce the flat triangles exactly."""
    g = jaxrtg.mesh.grid(4, 4)
    rng = np.random.default_rng(7)
    V = np.asarray(g.vertices, np.float64).copy()
    V[:, :2] += 0.05 * rng.normal(size=(len(V), 2))                    # irregular but planar
    F = np.asarray(g.faces, np.int32)
    plan = bft_plan(F, level=LEVEL)
    flat = np.einsum("nk,nkc->nc", plan.source_bary, V[F[plan.source_face]])
    with jax.enable_x64(True):
        for method in METHODS:
            out = substitute(jnp.asarray(V), F, method=method, level=LEVEL)
            assert_close(np.asarray(out.positions)[:, 2], np.zeros(plan.num_vertices), atol=1e-12,
                         name=f"{method} z")
            assert_close(out.normals, np.tile([0.0, 0.0, 1.0], (plan.num_vertices, 1)), atol=1e-12,
                         name=f"{method} normals")
            if method != "qas":
                assert_close(out.positions, flat, atol=1e-12, name=f"{method} = flat")
