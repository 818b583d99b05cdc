"""Plan inputs (every InputError path), tables, caches, self-checks, and evaluate's jit behaviour."""

from __future__ import annotations

import dataclasses
import importlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxrtg
from jaxrtg.subdiv import BasisTable, Stencil, evaluate, plan
from tests.subdiv.util import mesh

E = importlib.import_module("jaxrtg.subdiv.evaluate")
T = importlib.import_module("jaxrtg.subdiv.tables")
TET = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
QUAD = np.array([[0, 1, 2, 3]])


@pytest.mark.parametrize("faces,kwargs,message", [
    (QUAD, {}, "scheme 'loop' needs triangles: face 0 has 4 corners"),
    (np.array([[0, 1, 2, -1], [0, 2, 3, 4]]), {}, "scheme 'loop' needs triangles"),
    (np.array([[0, 1, -1]]), {}, "face 0 has 2 corners"),
    (np.array([[0, -1, 1, 2]]), {"scheme": "catmark"}, "face 0 has a negative index -1 at corner 1"),
    (np.array([[0, 1, 1]]), {}, "face 0 repeats a vertex"),
    (np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]]), {}, r"edge \(0, 1\) is non-manifold: shared by 3 faces"),
    (np.array([[0, 1, 2], [0, 1, 3]]), {}, r"half-edge \(0 -> 1\) is used by faces 0 and 1"),
    (np.array([[0, 1, 2], [0, 3, 4]]), {}, "vertex 0 is non-manifold"),
    # The bug: this reported "half-edge (3 -> 4) is used twice" (indices of an internal mesh).
    (np.array([[0, 1, 2], [0, 2, 1]]), {"level": 2}, r"vertex 0 is interior with only 2 faces \[0, 1\]"),
    (TET, {"level": 0}, "level must be >= 1"),
    (TET, {"level": -2}, "level must be >= 1"),
    (TET, {"level": 1.5}, "level must be an integer"),
    (TET, {"level": True}, "level must be an integer"),
    (TET, {"scheme": "sqrt3"}, "scheme must be one of"),
    (TET, {"beta": "stam"}, "beta must be one of"),
    (TET, {"boundary": "crease"}, "boundary must be one of"),
    (TET, {"normals": "flat"}, "normals must be one of"),
    (TET, {"crease_method": "chaikins"}, "crease_method must be one of"),
    (TET, {"smooth_triangles": True}, "smooth_triangles applies to scheme 'catmark' only"),
    (TET, {"num_vertices": 3}, "faces index vertex 3 but num_vertices is 3"),
    (np.zeros((0, 3), int), {}, "faces is empty"),
    (TET.astype(float), {}, "must be integers"),
    (np.array([[0, 1, 2]], np.int64) + np.array([[0, 0, 2**32]]), {}, r"faces\[0, 2\] = 4294967298 is beyond the int32"),
    (TET, {"creases": ([[0, 1], [2, 9]], 1.0)}, r"crease 1 names a vertex outside \[0, 4\)"),
    (TET, {"creases": ([[0, 1]], -1.0)}, "crease 0 has sharpness -1.0"),
    (TET, {"creases": ([[0, 1]], np.nan)}, "crease 0 has sharpness nan"),
    (np.array([[0, 1, 2], [0, 2, 3]]), {"creases": ([[1, 3]], 1.0)}, r"crease 0 \(1, 3\) is not an edge"),
    (TET, {"corners": ([7], 2.0)}, r"corner 0 names a vertex outside \[0, 4\)"),
    (TET, {"holes": [4]}, r"hole 0 names face 4, outside \[0, 4\)"),
])
def test_plan_input_errors(faces, kwargs, message):
    kwargs = {"level": 1, **kwargs}
    with pytest.raises(jaxrtg.InputError, match=message):
        plan(faces, **kwargs)


def test_quads_and_polygons_are_catmark_input():
    p = plan(jaxrtg.mesh.cube(quads=True), level=2, scheme="catmark")
    assert p.faces.shape == (6 * 4 * 4, 4) and p.face_size == 4
    poly = plan([[0, 1, 2, 3, 4], [0, 4, 5]], level=1, scheme="catmark")
    assert p.faces.dtype == np.int32 and poly.faces.shape == (8, 4)


def test_teapot_nonmanifold_vertex_refused():
    """teapot_trimesh.stl has a vertex whose faces form two fans; libigl's rule there depends
    on its adjacency list order, so the plan refuses the mesh instead of guessing."""
    with pytest.raises(jaxrtg.InputError, match="vertex 115 is non-manifold"):
        plan(mesh("teapot_trimesh.stl").faces, level=1)


def test_level_too_large_reports_estimated_size(monkeypatch):
    with pytest.raises(jaxrtg.InputError, match=r"level 10 output would need about [\d.]+ GiB"):
        plan(mesh("bunny.off").faces, level=10)
    monkeypatch.setenv("JAXRTG_MEMORY_BUDGET", "64KiB")
    with pytest.raises(jaxrtg.InputError, match=r"level 4 output would need about .* GiB \(2,562 vertices"):
        plan(mesh("icosahedron").faces, level=4)
    with pytest.raises(jaxrtg.InputError, match="above the supported maximum"):
        plan(TET, level=11)


def test_levels_5_and_6_work():
    m = mesh("tetrahedron")
    for level in (5, 6):
        p = plan(m.faces, level=level)
        out = evaluate(p, m.vertices)
        assert p.faces.shape == (4 * 4**level, 3) and out.positions.shape == (p.num_vertices, 3)


@pytest.mark.parametrize("vertices,message", [
    (np.zeros((3, 3)), "has 3 rows but the plan was built for 4"),
    (np.zeros((2, 5, 3)), "has 5 rows"),
    (np.zeros((4, 2)), r"must be \(V, 3\) or \(T, V, 3\)"),
    (np.zeros((1, 2, 4, 3)), r"must be \(V, 3\) or \(T, V, 3\)"),
    (np.zeros((4, 3), int), "must be floating point"),
    (np.array([[0, 0, 0], [1, 0, 0], [0, np.nan, 0], [0, 0, 1.0]]), r"NaN or inf at index \(2, 1\)"),
    (np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, np.inf]]]), r"NaN or inf at index \(0, 3, 2\)"),
    (np.array([[0, 0, 0], [1e39, 0, 0], [0, 1, 0], [0, 0, 1.0]]), r"index \(1, 0\) .* beyond float32's range"),
])
def test_evaluate_input_errors(vertices, message):
    with pytest.raises(jaxrtg.InputError, match=message):
        evaluate(plan(TET, level=1), vertices)


def test_evaluate_refuses_non_plan():
    with pytest.raises(jaxrtg.InputError, match="must be a jaxrtg.subdiv.Plan"):
        evaluate("plan", np.zeros((4, 3)))


def test_empty_batch_works():
    p = plan(TET, level=1)
    out = evaluate(p, np.zeros((0, 4, 3), np.float32))
    assert out.positions.shape == out.normals.shape == (0, p.num_vertices, 3)


def test_no_retrace_between_frames():
    m = mesh("irregular")
    p = plan(m.faces, level=2)
    traces = []
    f = jax.jit(lambda v: (traces.append(1), evaluate(p, v))[1])
    rng = np.random.default_rng(0)
    program = E.program(jax.default_backend())
    before = program._cache_size()
    for _ in range(4):
        v = np.asarray(m.vertices, np.float32) + rng.normal(scale=0.01, size=m.vertices.shape).astype(np.float32)
        jax.block_until_ready(evaluate(p, v))
        jax.block_until_ready(f(jnp.asarray(v)))
    assert program._cache_size() - before <= 1
    assert len(traces) == 1


def test_plans_are_shared_frozen_and_self_checking():
    p = plan(TET, level=2)
    assert plan(TET.copy(), level=2) is p
    with pytest.raises(Exception):
        p.level = 3
    with pytest.raises(ValueError):
        p.faces[0, 0] = 1
    with pytest.raises(ValueError):
        p.tables[0].weights[0, 0] = 1.0
    with pytest.raises(AssertionError, match="output count"):
        dataclasses.replace(p, num_vertices=p.num_vertices + 1)
    with pytest.raises(AssertionError, match="groups"):
        dataclasses.replace(p, groups=p.groups[1:])
    with pytest.raises(AssertionError, match="table level"):
        dataclasses.replace(p, level=3)


def test_table_checks_its_rows():
    t = plan(TET, level=3).tables[0]
    bad = t.weights.copy()
    bad[0, 0] += 1e-6
    with pytest.raises(AssertionError, match="do not sum to 1"):
        BasisTable(key=t.key, faces=t.faces, points=t.points, weights=bad, tangent_u=None,
                   tangent_v=None, segments=t.segments, limit=False)
    with pytest.raises(AssertionError, match="table shape"):
        BasisTable(key=t.key, faces=t.faces, points=t.points, weights=t.weights[:-1], tangent_u=None,
                   tangent_v=None, segments=t.segments, limit=False)


def test_stencil_checks_its_rows():
    with pytest.raises(AssertionError, match="sums to"):
        Stencil.from_rows([[0, 1]], [[0.5, 0.6]], num_controls=2)
    with pytest.raises(AssertionError, match="out of range"):
        Stencil(sizes=[1], offsets=[0, 1], indices=[5], weights=[1.0], num_controls=2)


@pytest.mark.parametrize("scheme,name", [("loop", "ico4.obj"), ("catmark", "cube")])
def test_supports_follow_stams_count(scheme, name):
    """Interior patches: 12 (triangle) or 16 (quad) control points when regular, N + 6 or
    2N + 8 with one extraordinary vertex of valence N."""
    m = jaxrtg.mesh.cube(quads=True) if name == "cube" else mesh(name)
    p = plan(m.faces, level=2, scheme=scheme)
    F = p.coarse_faces
    val = np.bincount(F.ravel())
    ev = F[np.arange(len(F)), p.patches.rotation.astype(int)]
    if scheme == "loop":
        expected = np.where(val[ev] == 6, 12, val[ev] + 6)
    else:
        expected = np.where(val[ev] == 4, 16, 2 * val[ev] + 8)
    np.testing.assert_array_equal(p.patches.support, expected)


def test_disk_cache_round_trip(tmp_path):
    m = mesh("irregular")
    a = plan(m.faces, level=3, beta="loop", limit=True, normals="limit", cache_dir=tmp_path)
    files = list(tmp_path.glob("*.npz"))
    assert len(files) == len(a.tables) > 1
    T._MEMORY.clear()
    keys = [t.key for t in a.tables]
    b = T.tables(keys, d=3, tagged=False, rules=T.Rules(scheme="loop", beta="loop"), steps=2,
                 limit=True, tangents=True, cache_dir=tmp_path)
    c = T.build_tables(keys, d=3, tagged=False, rules=T.Rules(scheme="loop", beta="loop"), steps=2,
                       limit=True, tangents=True)
    for x, y, z in zip(a.tables, b, c):
        assert x is not y
        np.testing.assert_array_equal(x.weights, y.weights)
        np.testing.assert_array_equal(x.tangent_u, y.tangent_u)
        np.testing.assert_array_equal(z.weights, y.weights)


def test_table_stats_and_source_layout():
    m = mesh("bigguy_tri.obj")
    p = plan(m.faces, level=3)
    s = p.table_stats()
    assert s["configurations"] == len(p.tables) >= 2 and s["initial_steps"] == 1
    assert s["table_bytes"] == sum(t.weights.size * 4 for t in p.tables)
    assert p.source_face.shape == (p.num_vertices,) and p.source_bary.shape == (p.num_vertices, 3)
    assert p.coarse_faces.shape == (4 * len(m.faces), 3) and p.stencil.num_rows == p.coarse_faces.max() + 1
    q = plan(jaxrtg.mesh.cube(quads=True), level=2, scheme="catmark")
    assert q.source_bary is None and q.source_face.shape == (q.num_vertices,)


@pytest.mark.parametrize("normals", ["shading", "limit"])
def test_evaluate_under_strict_promotion(normals, strict_promotion):
    m = mesh("irregular")
    p = plan(m.faces, level=2, normals=normals)
    out = evaluate(p, jnp.asarray(m.vertices, jnp.float32))
    assert out.positions.dtype == jnp.float32 and out.normals.dtype == jnp.float32


def test_evaluate_float64_under_strict_promotion(x64, strict_promotion):
    m = mesh("irregular")
    out = evaluate(plan(m.faces, level=2), np.asarray(m.vertices, np.float64))
    assert out.positions.dtype == jnp.float64 and out.normals.dtype == jnp.float64


def test_beta_weights_agree_where_they_should():
    """Warren's and Loop's beta coincide at valence 3 and 6 only."""
    from jaxrtg.subdiv.refine import _beta

    n = np.arange(3, 13)
    same = np.isclose(_beta(n, "warren"), _beta(n, "loop"))
    assert same.tolist() == [k in (3, 6) for k in n]


def test_tessellation_and_weld_give_the_faces():
    for p in (plan(mesh("irregular").faces, level=3),
              plan(jaxrtg.mesh.cube(quads=True), level=3, scheme="catmark")):
        pts, faces = p.tessellation
        n = p.segments
        assert pts.shape == ((15, 2) if p.face_size == 3 else ((n + 1) ** 2, 2))
        np.testing.assert_array_equal(p.weld[:, faces].reshape(-1, p.face_size), p.faces)


def test_face_indices_beyond_int32_are_refused_before_any_cast():
    """The bug: int64 face indices >= 2**32 wrapped silently to int32 in Mesh and plan (the
    error then blamed the wrong element). Every reader checks the range first and names the
    input's own face and corner."""
    big = np.array([[0, 1, 2], [0, 2, 2**32 + 1]], np.int64)
    with pytest.raises(jaxrtg.InputError, match=r"face 1 corner 2 has index 4294967297, beyond the int32"):
        jaxrtg.mesh.Mesh(vertices=np.zeros((4, 3)), faces=big)
    with pytest.raises(jaxrtg.InputError, match=r"faces\[1, 2\] = 4294967297 is beyond the int32"):
        plan(big, level=1)
    with pytest.raises(jaxrtg.InputError, match=r"face 1 corner 2 has index 4294967297"):
        jaxrtg.subdiv.substitute(np.zeros((4, 3), np.float32), big, method="linear", level=1)


def test_memory_estimate_refuses_the_levels_that_ran_out_of_memory(monkeypatch):
    """The bug: with JAXRTG_MEMORY_BUDGET=1GiB BigGuy level 6 was accepted (estimate 0.63 GiB)
    while the process grew by 1.6 GB, and level 8 under the default budget (estimate 9.9 GiB)
    died allocating 4.25 GiB in the plan. The estimate now bounds the measured peak
    (benchmarks/results/subdiv_memory.md); both are refused before any work, and the estimate
    grows with the output like the measured bytes per vertex and face."""
    from jaxrtg.subdiv.memory import BASE_BYTES, BYTES_PER_FACE, BYTES_PER_VERTEX, estimate

    faces = mesh("bigguy_tri.obj").faces
    monkeypatch.setenv("JAXRTG_MEMORY_BUDGET", "1GiB")
    with pytest.raises(jaxrtg.InputError, match=r"level 6 output would need about 4\.23 GiB"):
        plan(faces, level=6)
    monkeypatch.delenv("JAXRTG_MEMORY_BUDGET")
    monkeypatch.setattr("jaxrtg.subdiv.memory.memory_budget", lambda: 12 << 30)
    with pytest.raises(jaxrtg.InputError, match=r"level 8 output would need about 63\.97 GiB"):
        plan(faces, level=8)
    assert estimate(10, 20) == BASE_BYTES + 10 * BYTES_PER_VERTEX + 20 * BYTES_PER_FACE


def test_valence_beyond_the_supported_limit_is_an_input_error():
    """Issue 14's high-valence bug (loop_pole360 crashed plan with a plain ValueError): high
    valence works (test_golden's loop_pole360 against OpenSubdiv); beyond the walks' limit
    (65,536) the plan refuses the vertex by name instead of failing inside NumPy."""
    n = 66_000
    fan = np.stack([np.zeros(n, int), np.arange(1, n + 1), np.arange(2, n + 2)], 1)
    with pytest.raises(jaxrtg.InputError, match="vertex 0 has valence 66000, above the supported 65536"):
        plan(fan, level=1)
    p = plan(fan[:300], level=1)                    # a 300-valence boundary pole works
    assert p.faces.shape == (4 * 300, 3)
