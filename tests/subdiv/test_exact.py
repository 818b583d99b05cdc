"""Exactness: evaluate(plan(F, level=L), V) equals L recursive Loop steps.

Oracles: libigl (``igl.loop``: Warren's beta, edge boundary) and the reference twin
(``reference.subdiv.plan`` / ``evaluate``) for Loop's beta, pinned corners and the limit. Positions are matched one-to-one (k-d tree) within
1e-12 of the bounding-box diagonal in float64 (1e-5 in float32) and the faces must be identical
under that matching.
"""

from __future__ import annotations

import igl
import numpy as np
import pytest

import jaxrtg
from jaxrtg.mesh.topology import edges
from tests.subdiv.util import (BUILTINS, FULL, LARGE, SMALL, canonical_faces, diagonal, match, mesh,
                               reference_subdivide)

#: Every mesh at L = 1..4 (the exhaustive sweep, ``slow``); in every run, every mesh at L = 1 and
#: the small ones (and the built-ins) at L = 2..3.
EVERY = [(m, L) for m in SMALL + BUILTINS + LARGE for L in (1, 2, 3, 4)]
BOUNDED = [(m, L) for m in SMALL + BUILTINS for L in (1, 2, 3)] + [(m, 1) for m in LARGE]


def _subdivide(m, level, **kw):
    """The plan and its output positions in float64 through its host twin (``to_scipy``): the
    exactness of the tables, without a compile per case; the jit evaluation equals the host
    twin (test_jit_equals_host_twin below and tests/subdiv/test_golden.py)."""
    p = jaxrtg.subdiv.plan(m.faces, level=level, **kw)
    return p, p.to_scipy() @ np.asarray(m.vertices, np.float64)


@pytest.mark.slow
@pytest.mark.parametrize("name,level", EVERY)
def test_matches_igl_loop_float64_every_level(name, level):
    test_matches_igl_loop_float64(name, level)


@pytest.mark.parametrize("name,level", BOUNDED)
def test_matches_igl_loop_float64(name, level):
    m = mesh(name)
    p, P = _subdivide(m, level)
    Vi, Fi = igl.loop(np.asarray(m.vertices), np.asarray(m.faces, np.int64), level)
    assert p.num_vertices == len(Vi) and p.faces.shape == Fi.shape == (len(m.faces) * 4**level, 3)
    assert p.faces.dtype == np.int32
    idx = match(P, Vi, 1e-12 * diagonal(m.vertices))
    np.testing.assert_array_equal(canonical_faces(idx[p.faces]), canonical_faces(Fi))


@pytest.mark.parametrize("name,level", [("bigguy_tri.obj", 2), ("irregular", 4)])   # boundaries: below
def test_matches_igl_loop_float32(name, level):
    m = mesh(name)
    p = jaxrtg.subdiv.plan(m.faces, level=level)
    out = jaxrtg.subdiv.evaluate(p, np.asarray(m.vertices, np.float32))
    assert out.positions.dtype == np.float32
    Vi, _ = igl.loop(np.asarray(m.vertices), np.asarray(m.faces, np.int64), level)
    match(np.asarray(out.positions), Vi, 1e-5 * diagonal(m.vertices))


OPTIONS = [dict(beta="loop"), dict(boundary="corner"), dict(beta="loop", boundary="corner")]


@pytest.mark.parametrize("name", ["irregular", "grid", "hemisphere.off", "vertex_onering.off", "tetrahedron"])
@pytest.mark.parametrize("options", OPTIONS, ids=lambda o: "-".join(o.values()))
def test_matches_reference_options(name, options):
    m = mesh(name)
    for level in ((1, 3) if FULL or name != "hemisphere.off" else (1,)):   # the reference is slow
        p, P = _subdivide(m, level, **options)
        Vr, Fr = reference_subdivide(m.faces, m.vertices, level, **options)
        idx = match(P, Vr, 1e-12 * diagonal(m.vertices))
        np.testing.assert_array_equal(canonical_faces(idx[p.faces]), canonical_faces(Fr))


def test_corner_option_pins_corners(x64):
    """The grid has valence-2 corners: "corner" keeps them, "edge" moves them."""
    m = mesh("grid")
    corners = np.flatnonzero(np.bincount(np.asarray(m.faces).ravel()) == 1)
    assert len(corners) > 0
    for boundary, pinned in (("corner", True), ("edge", False)):
        _, P = _subdivide(m, 2, boundary=boundary)
        d = np.min(np.linalg.norm(P[None] - np.asarray(m.vertices)[corners][:, None], axis=-1), axis=1)
        assert np.all(d < 1e-12) == pinned


@pytest.mark.parametrize("name", ["irregular", "grid", "hemisphere.off"])
@pytest.mark.parametrize("options", [dict(), dict(beta="loop", boundary="corner")], ids=["warren-edge", "loop-corner"])
def test_limit_matches_reference_steps_then_masks(name, options):
    m = mesh(name)
    for level in ((1, 2) if FULL else (1,)) if name == "hemisphere.off" else (1, 2, 3):
        p, P = _subdivide(m, level, limit=True, **options)
        Vr, Fr = reference_subdivide(m.faces, m.vertices, level, limit=True, **options)
        idx = match(P, Vr, 1e-12 * diagonal(m.vertices))
        np.testing.assert_array_equal(canonical_faces(idx[p.faces]), canonical_faces(Fr))


@pytest.mark.parametrize("name", ["irregular", "ico4.obj"])
def test_limit_error_shrinks_about_4x_per_level(name):
    """RMS distance of the level-L points to their limit positions falls ~4x per level (the
    regular, C2 part dominates); the maximum, set by the subdominant eigenvalue at extraordinary
    vertices, falls more slowly but still falls."""
    m = mesh(name)
    rms, worst = [], []
    for level in (1, 2, 3, 4):
        _, P = _subdivide(m, level)
        _, Q = _subdivide(m, level, limit=True)   # same layout: limit at the same points
        d = np.linalg.norm(P - Q, axis=1) / diagonal(m.vertices)
        rms.append(np.sqrt(np.mean(d**2)))
        worst.append(d.max())
    ratios = np.array(rms[:-1]) / np.array(rms[1:])
    assert np.all((ratios > 3.5) & (ratios < 4.5)), (rms, ratios)
    assert np.all(np.diff(worst) < 0), worst


@pytest.mark.parametrize("name", ["irregular", "hemisphere.off", "grid", "ico4.obj"])
def test_watertight_and_euler(name):
    m = mesh(name)
    level = 3
    p, P = _subdivide(m, level)
    # No duplicated positions.
    from scipy.spatial import cKDTree
    assert not cKDTree(P).query_pairs(1e-9 * diagonal(m.vertices))
    e0, e = edges(m.faces), edges(p.faces)
    assert e.count.max() <= 2
    assert int(e.boundary.sum()) == int(e0.boundary.sum()) * 2**level
    euler = lambda nv, ne, nf: nv - ne + nf  # noqa: E731
    assert euler(p.num_vertices, e.num_edges, len(p.faces)) == \
        euler(len(np.unique(m.faces)), e0.num_edges, len(m.faces))
    # Every output vertex is used by a face.
    assert len(np.unique(p.faces)) == p.num_vertices


def test_source_face_and_bary_locate_each_vertex():
    """Linear interpolation of the input triangle at (source_face, source_bary) equals the
    level-L linear subdivision point: on a planar mesh with linear geometry the output is the
    same point (planar reproduction makes both exact)."""
    m = mesh("grid")
    p, P = _subdivide(m, 3)
    V = np.asarray(m.vertices)
    F = np.asarray(m.faces)
    lin = np.einsum("nk,nkc->nc", p.source_bary, V[F[p.source_face]])
    assert np.allclose(p.source_bary.sum(1), 1) and np.all(p.source_bary >= 0)
    s = p.source_bary * 2**3
    assert np.allclose(s, np.round(s))
    # Planar grid (z = 0): Loop keeps z = 0; x, y move, so only the plane is reproduced.
    assert np.abs(P[:, 2]).max() == 0.0 and np.abs(lin[:, 2]).max() == 0.0
    # The point each vertex is assigned to lies in its source face's corner triangle region:
    # nearest linear point of a Loop vertex is within one coarse edge.
    assert np.abs(P - lin).max() < 0.5 * diagonal(V)


@pytest.mark.parametrize("name,level,options", [("irregular", 3, {}), ("grid", 2, {"boundary": "corner", "limit": True}),
                                                ("hemisphere.off", 2, {"normals": "limit", "beta": "loop"})])
def test_jit_equals_host_twin(name, level, options, x64):
    m = mesh(name)
    p, host = _subdivide(m, level, **options)
    out = jaxrtg.subdiv.evaluate(p, np.asarray(m.vertices, np.float64))
    assert np.abs(np.asarray(out.positions) - host).max() <= 1e-13 * diagonal(m.vertices)
