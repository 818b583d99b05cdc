"""Hypothesis properties of the plan and of evaluate on random meshes.

Meshes come from ``tests.strategies`` (convex hulls, built-ins after random edge flips, and
open meshes with faces removed). Jit-heavy properties draw few examples: each new face set is a
new plan and a new compile.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st

import jaxrtg
from tests.helpers import assert_close
from tests.strategies import closed_triangle_meshes, manifold_meshes, open_meshes
from tests.subdiv.util import diagonal, igl_matrix, match, mesh, reference_subdivide

triangle_meshes = st.one_of(closed_triangle_meshes(), open_meshes().filter(lambda m: m.faces.shape[1] == 3))
# x64 is a fixture that stays on for the whole test, which is what these tests want.
X64 = [HealthCheck.function_scoped_fixture]
options = st.fixed_dictionaries({"beta": st.sampled_from(["warren", "loop"]),
                                 "boundary": st.sampled_from(["edge", "corner"]),
                                 "limit": st.booleans()})


@settings(max_examples=20)
@given(m=triangle_meshes, level=st.integers(1, 3), opts=options)
def test_partition_of_unity_of_every_table_row_and_stencil(m, level, opts):
    p = jaxrtg.subdiv.plan(m.faces, level=level, **opts)
    for stencil in (p.stencil, p.vertex_stencil):   # the initial steps, the coarse vertices' points
        sums = np.add.reduceat(stencil.weights, stencil.offsets[:-1])
        assert np.abs(sums - 1).max() < 1e-12
    for t in p.tables:
        assert np.abs(t.weights.sum(1) - 1).max() < 1e-12
    assert np.abs(p.to_scipy().sum(1) - 1).max() < 1e-12
    # Every output vertex is written exactly once: the coarse vertices, then the groups.
    counts = len(p.vertices) + sum(g.size for g in p.groups)
    assert counts == p.num_vertices == len(np.unique(p.faces))
    assert len(np.unique(p.coarse_faces)) == len(p.vertices)


def _random_affine(seed):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(3, 3)) + 2 * np.eye(3)
    return A, rng.normal(size=3)


@settings(max_examples=5)
@given(m=triangle_meshes, level=st.integers(1, 2), seed=st.integers(0, 2**16))
def test_affine_invariance(m, level, seed):
    """Subdivision commutes with affine maps (the plan's host twin, float64, random meshes)."""
    A, t = _random_affine(seed)
    S = jaxrtg.subdiv.plan(m.faces, level=level).to_scipy()
    V = np.asarray(m.vertices)
    assert_close(S @ (V @ A.T + t), (S @ V) @ A.T + t, atol=1e-12 * diagonal(V @ A.T), rtol=0, name="affine")


def test_affine_invariance_of_evaluate(x64):
    m = mesh("irregular")
    A, t = _random_affine(7)
    p = jaxrtg.subdiv.plan(m.faces, level=2)
    V = np.asarray(m.vertices)
    a = np.asarray(jaxrtg.subdiv.evaluate(p, V @ A.T + t).positions)
    b = np.asarray(jaxrtg.subdiv.evaluate(p, V).positions) @ A.T + t
    assert_close(a, b, atol=1e-12 * diagonal(b), rtol=0, name="affine")


@settings(max_examples=3, suppress_health_check=X64)
@given(nx=st.integers(2, 5), ny=st.integers(2, 5), level=st.integers(1, 2), seed=st.integers(0, 2**16),
       opts=options)
def test_planar_mesh_stays_in_its_plane(nx, ny, level, seed, opts, x64):
    rng = np.random.default_rng(seed)
    g = jaxrtg.mesh.grid(nx, ny)
    V = np.asarray(g.vertices, np.float64).copy()
    V[:, :2] += rng.uniform(-0.2, 0.2, size=(len(V), 2)) / max(nx, ny)
    V[:, 2] = 0
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    p = jaxrtg.subdiv.plan(g.faces, level=level, **opts)
    out = jaxrtg.subdiv.evaluate(p, V @ Q.T + 1.5)
    normal = Q[:, 2]
    dist = (np.asarray(out.positions) - 1.5) @ normal
    assert np.abs(dist).max() < 1e-12
    # Shading normals of a plane are the plane's normal (up to the faces' orientation).
    assert np.abs(np.abs(np.asarray(out.normals) @ normal) - 1).max() < 1e-9


@functools.lru_cache(maxsize=None)
def _vmapped(p):
    """jit(vmap(evaluate)) of a plan, shared by the examples (eager vmap runs op by op)."""
    return jax.jit(jax.vmap(lambda v: jaxrtg.subdiv.evaluate(p, v)))


@settings(max_examples=3)
@given(seed=st.integers(0, 2**16))
def test_vmap_equals_loop_over_frames(seed):
    """vmap of evaluate, and a (T, V, 3) batch, equal a loop over the frames (one plan: the
    frames vary, the compiled programs are shared)."""
    m = mesh("irregular")
    rng = np.random.default_rng(seed)
    V = np.asarray(m.vertices, np.float32)
    frames = V[None] + rng.normal(scale=0.05, size=(3,) + V.shape).astype(np.float32)
    p = jaxrtg.subdiv.plan(m.faces, level=2)
    vm = _vmapped(p)(jnp.asarray(frames))
    batched = jaxrtg.subdiv.evaluate(p, frames)
    for k in range(len(frames)):
        one = jaxrtg.subdiv.evaluate(p, frames[k])
        for a, name in ((vm, "vmap"), (batched, "batched")):
            assert_close(a.positions[k], one.positions, atol=1e-5, rtol=1e-5, name=name)
            assert_close(a.normals[k], one.normals, atol=1e-5, rtol=1e-5, name=name + " normals")


@settings(max_examples=2, suppress_health_check=X64)
@given(m=closed_triangle_meshes(), level=st.integers(1, 2), seed=st.integers(0, 2**16))
def test_grad_equals_igl_matrix_transpose(m, level, seed, x64):
    """d/dV sum(G * positions) = S^T G, S = libigl's loop_matrix composed L times (rows matched)."""
    V = np.asarray(m.vertices, np.float64)
    p = jaxrtg.subdiv.plan(m.faces, level=level)
    S = igl_matrix(m.faces, len(V), level)
    idx = match(np.asarray(jaxrtg.subdiv.evaluate(p, V).positions), S @ V, 1e-10 * diagonal(V))
    G = np.random.default_rng(seed).normal(size=(p.num_vertices, 3))
    grad = jax.jit(jax.grad(lambda v, g: jnp.sum(jaxrtg.subdiv.evaluate(p, v).positions * g)))(
        jnp.asarray(V), jnp.asarray(G))
    expected = S[idx].T @ G
    assert_close(np.asarray(grad), expected, atol=1e-10, rtol=1e-10, name="grad")


def test_grad_of_normals_is_finite(x64):
    m = mesh("octahedron")
    p = jaxrtg.subdiv.plan(m.faces, level=1)
    g = jax.jit(jax.grad(lambda v: jnp.sum(jaxrtg.subdiv.evaluate(p, v).normals[:, 2])))(jnp.asarray(m.vertices))
    assert np.all(np.isfinite(np.asarray(g))) and np.abs(np.asarray(g)).max() > 0


@settings(max_examples=6, suppress_health_check=X64)
@given(m=triangle_meshes, level=st.integers(1, 2), opts=options)
def test_random_meshes_match_reference(m, level, opts):
    """Random closed and open meshes, every option: the plan (host twin) == reference.subdiv.plan."""
    p = jaxrtg.subdiv.plan(m.faces, level=level, **opts)
    P = p.to_scipy() @ np.asarray(m.vertices)
    Vr, Fr = reference_subdivide(m.faces, m.vertices, level, **opts)
    match(P, Vr, 1e-12 * diagonal(m.vertices))


def test_pinned_flipped_octahedron_with_coincident_points(x64):
    """Hypothesis found it: an octahedron after two edge flips whose level-1 mesh has two
    coincident vertices (a matching by position alone is then ambiguous, see util.match)."""
    F = np.array([[1, 4, 0], [0, 4, 2], [4, 3, 2], [3, 5, 2], [0, 2, 5], [1, 0, 5], [1, 5, 4], [5, 3, 4]])
    V = np.asarray(jaxrtg.mesh.octahedron().vertices)
    for level, opts in ((1, {"limit": True}), (2, {"beta": "loop"})):
        p = jaxrtg.subdiv.plan(F, level=level, **opts)
        P = np.asarray(jaxrtg.subdiv.evaluate(p, V).positions)
        Vr, _ = reference_subdivide(F, V, level, **opts)
        match(P, Vr, 1e-12 * diagonal(V))


def test_pinned_unused_input_vertex_is_dropped(x64):
    """Hypothesis found it: a hull whose vertex array has a vertex no face uses. The output
    holds only vertices that faces use (libigl and the reference carry it along unchanged)."""
    from reference import subdiv as ref

    m = mesh("tetrahedron")
    V = np.concatenate([[[9.0, 9.0, 9.0]], np.asarray(m.vertices)])
    F = np.asarray(m.faces) + 1
    for level in (1, 2):
        p = jaxrtg.subdiv.plan(F, level=level)
        P = np.asarray(jaxrtg.subdiv.evaluate(p, V).positions)
        r = ref.plan(F, level=level)
        assert np.allclose(ref.evaluate(r, V).positions[0], V[0])   # carried along, unused
        Vr, _ = reference_subdivide(F, V, level)
        match(P, Vr, 1e-12 * diagonal(V[1:]))
        assert len(np.unique(p.faces)) == p.num_vertices


@settings(max_examples=8)
@given(m=manifold_meshes(), level=st.integers(1, 2),
       boundary=st.sampled_from(["edge", "edgecorner"]), limit=st.booleans())
def test_catmark_on_random_meshes_matches_reference(m, level, boundary, limit):
    """Catmull-Clark of random closed and open triangle, quad and mixed polygon meshes: the plan
    (host twin) equals the reference twin; partition of unity."""
    p = jaxrtg.subdiv.plan(m, level=level, scheme="catmark", boundary=boundary, limit=limit)
    S = p.to_scipy()
    assert np.abs(S.sum(1) - 1).max() < 1e-12
    Vr, Fr = reference_subdivide(m, m.vertices, level, scheme="catmark", boundary=boundary,
                                 limit=limit)
    match(S @ np.asarray(m.vertices), Vr, 1e-12 * diagonal(m.vertices))
    assert p.faces.shape == Fr.shape
