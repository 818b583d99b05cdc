"""Adaptive tessellation: crack-free (closed inputs stay closed 2-manifolds, no T-junctions),
every vertex equal to the uniform result at its parameter, every template a valid triangulation
of its face, the criteria monotone, and its errors."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import jaxrtg
from jaxrtg.mesh.topology import edges
from jaxrtg.subdiv.adaptive import adaptive
from jaxrtg.subdiv.tessellate import template
from jaxrtg.subdiv.tables import dyadic_points
from tests.conftest import shared_path
from tests.subdiv.util import mesh

CASES = [("icosahedron", "loop", 3), ("irregular", "loop", 3), ("cube", "catmark", 3),
         ("irregular", "catmark", 2)]


def _mesh(name):
    return jaxrtg.mesh.cube(quads=True) if name == "cube" else mesh(name)


@pytest.mark.parametrize("d,steps", [(3, 3), (4, 3)])
def test_every_template_is_a_positive_triangulation_of_its_face(d, steps):
    """In parameter space every triangle is counter-clockwise and the areas add up to the face:
    snapping side points to a coarser level never flips or drops a piece."""
    pts = dyadic_points(2 ** steps, d).astype(float)
    full = (2 ** steps) ** 2 * (0.5 if d == 3 else 1.0)
    for lf in range(steps + 1):
        for sides in itertools.product(range(lf + 1), repeat=d):
            if max(sides) != lf:
                continue
            P = pts[template(d, steps, lf, sides)]
            cross = (P[:, 1, 0] - P[:, 0, 0]) * (P[:, 2, 1] - P[:, 0, 1]) \
                - (P[:, 1, 1] - P[:, 0, 1]) * (P[:, 2, 0] - P[:, 0, 0])
            assert (cross > 0).all() and abs(0.5 * cross.sum() - full) < 1e-9, (lf, sides)


@pytest.mark.parametrize("name,scheme,level", CASES)
def test_random_levels_stay_closed_and_equal_the_uniform_points(name, scheme, level, x64):
    m = _mesh(name)
    p = jaxrtg.subdiv.plan(m, level=level, scheme=scheme)
    V = np.asarray(m.vertices, np.float64)
    u = jaxrtg.subdiv.evaluate(p, V)
    uniform, uniform_normals = np.asarray(u.positions), np.asarray(u.normals)
    rng = np.random.default_rng(3)
    for _ in range(2):
        lev = rng.integers(p.initial_steps, level + 1, size=len(p.coarse_edges))
        t = adaptive(p, V, levels=lev)
        e = edges(t.faces)
        assert np.all(e.count == 2)                    # closed: every edge has two faces
        assert len(t.positions) - e.num_edges + len(t.faces) == \
            len(p.vertices) - len(p.coarse_edges) + len(p.coarse_faces)   # Euler characteristic
        assert np.abs(np.asarray(t.positions) - uniform[t.vertex_ids]).max() < 1e-12 * np.ptp(V)
        # Normals too (issue 14: every vertex equal to the uniform result at its parameter).
        assert np.abs(np.asarray(t.normals) - uniform_normals[t.vertex_ids]).max() < 1e-12
        assert len(np.unique(t.vertex_ids)) == len(t.vertex_ids)
        assert t.faces.dtype == np.int32 and t.faces.shape[1] == 3


@pytest.mark.parametrize("name,scheme", [("catmark_cube_creases1", "catmark"),
                                         ("loop_cubes_semisharp", "loop")])
def test_limit_normals_on_sharp_creases_equal_the_uniform_ones(name, scheme, x64):
    """On a crease still sharp at the plan's level the faces on either side have different
    one-sided limit normals; adaptive took a vertex's normal from whichever face used it last
    (up to 1.41 away from evaluate's on catmark_cube_creases1), now from evaluate's owner face."""
    m = jaxrtg.mesh.load(shared_path("meshes", "creases", "opensubdiv", name + ".obj"))
    p = jaxrtg.subdiv.plan(m, level=3, scheme=scheme, limit=True, normals="limit")
    V = np.asarray(m.vertices, np.float64)
    u = jaxrtg.subdiv.evaluate(p, V)
    rng = np.random.default_rng(5)
    for lev in (rng.integers(p.initial_steps, 4, size=len(p.coarse_edges)), np.full(len(p.coarse_edges), 3)):
        t = adaptive(p, V, levels=lev)
        assert np.abs(np.asarray(t.positions) - np.asarray(u.positions)[t.vertex_ids]).max() < 1e-12 * np.ptp(V)
        assert np.abs(np.asarray(t.normals) - np.asarray(u.normals)[t.vertex_ids]).max() < 1e-12


def test_uniform_levels_give_the_uniform_mesh():
    m = mesh("irregular")
    p = jaxrtg.subdiv.plan(m.faces, level=3)
    t = adaptive(p, m.vertices, levels=np.full(len(p.coarse_edges), 3))
    assert len(t.faces) == len(p.faces) and len(t.positions) == p.num_vertices
    t1 = adaptive(p, m.vertices, levels=np.full(len(p.coarse_edges), 1))
    assert len(t1.faces) == len(p.coarse_faces)


def test_camera_criteria_refine_near_edges_more():
    m = mesh("irregular")
    p = jaxrtg.subdiv.plan(m.faces, level=4)
    V = np.asarray(m.vertices, np.float32)
    c = V.mean(0)
    r = float(np.ptp(V, axis=0).max())
    cam = jaxrtg.scene.Camera.look_at(c + np.array([0.0, -1.2 * r, 0.3 * r]), c, [0, 0, 1], 50.0, 320, 240)
    coarse = adaptive(p, V, camera=cam, edge_pixels=40.0)
    fine = adaptive(p, V, camera=cam, edge_pixels=5.0)
    assert np.all(fine.levels >= coarse.levels) and fine.levels.max() > coarse.levels.min()
    assert len(fine.faces) > len(coarse.faces)
    assert np.all(edges(fine.faces).count == 2)
    flat = adaptive(p, V, max_error=1e-3 * r)
    flatter = adaptive(p, V, max_error=1e-5 * r)
    assert np.all(flatter.levels >= flat.levels) and len(flatter.faces) > len(flat.faces)
    both = adaptive(p, V, camera=cam, edge_pixels=40.0, max_error=0.5, max_level=3)
    assert both.levels.max() <= 3


def test_adaptive_errors():
    m = mesh("irregular")
    p = jaxrtg.subdiv.plan(m.faces, level=2)
    V = m.vertices
    E = len(p.coarse_edges)
    with pytest.raises(jaxrtg.InputError, match="give levels=, or a criterion"):
        adaptive(p, V)
    with pytest.raises(jaxrtg.InputError, match="edge_pixels needs camera"):
        adaptive(p, V, edge_pixels=4.0)
    with pytest.raises(jaxrtg.InputError, match="max_error must be > 0"):
        adaptive(p, V, max_error=0.0)
    with pytest.raises(jaxrtg.InputError, match=r"levels\[3\] = 5 is outside \[1, 2\]"):
        adaptive(p, V, levels=np.where(np.arange(E) == 3, 5, 1))
    with pytest.raises(jaxrtg.InputError, match="one per plan.coarse_edges"):
        adaptive(p, V, levels=np.ones(E - 1, int))
    with pytest.raises(jaxrtg.InputError, match=r"max_level must be in \[1, 2\]"):
        adaptive(p, V, max_error=1.0, max_level=3)
    with pytest.raises(jaxrtg.InputError, match="one frame"):
        adaptive(p, np.stack([V, V]), levels=np.ones(E, int))


def test_frames_with_one_level_pattern_share_one_program():
    """Shapes are static under jit: the faces are bucketed by (configuration, level) with
    power-of-two capacities, so moving vertices (same levels) never compiles again, and the
    result follows the vertices."""
    import importlib

    A = importlib.import_module("jaxrtg.subdiv.points")
    m = mesh("irregular")
    p = jaxrtg.subdiv.plan(m.faces, level=2)
    lev = np.where(np.arange(len(p.coarse_edges)) % 2 == 0, 2, 1)
    V = np.asarray(m.vertices, np.float32)
    first = adaptive(p, V, levels=lev)
    size = A._buckets_jit._cache_size()
    moved = adaptive(p, 2.0 * V + 1.0, levels=lev)
    assert A._buckets_jit._cache_size() == size
    np.testing.assert_array_equal(first.faces, moved.faces)
    np.testing.assert_allclose(np.asarray(moved.positions), 2.0 * np.asarray(first.positions) + 1.0,
                               rtol=1e-5, atol=1e-5)
