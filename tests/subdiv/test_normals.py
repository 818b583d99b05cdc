"""Normals: unit length, outward, close to a sphere's, and exact limit normals."""

from __future__ import annotations

import numpy as np
import pytest

import jaxrtg
from reference.subdiv import limit_masks, loop
from tests.subdiv.util import diagonal, match, mesh


def _angle_deg(a, b):
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(a * b, -1), -1, 1)))


@pytest.mark.parametrize("normals", ["shading", "limit"])
def test_normals_unit_and_outward_on_closed_meshes(normals):
    for name in ("ico4.obj", "irregular", "tetrahedron"):
        m = mesh(name)
        p = jaxrtg.subdiv.plan(m.faces, level=2, normals=normals)
        out = jaxrtg.subdiv.evaluate(p, np.asarray(m.vertices, np.float32))
        N, P = np.asarray(out.normals, np.float64), np.asarray(out.positions, np.float64)
        assert np.abs(np.linalg.norm(N, axis=1) - 1).max() < 1e-5
        # Outward: the normals agree with the output faces' orientation (closed, outward input).
        F = p.faces
        fn = np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
        assert np.all(np.einsum("ij,ij->i", fn, N[F[:, 0]]) > 0)


@pytest.mark.parametrize("normals,tol", [("shading", 2.0), ("limit", 2.0)])
def test_normals_near_sphere_normals(normals, tol):
    """ico4's vertices lie on a sphere; its Loop surface is a slightly shrunk sphere, so the
    surface normal is within a couple of degrees of the radial direction."""
    m = mesh("ico4.obj")
    c = np.asarray(m.vertices).mean(0)
    V = np.asarray(m.vertices) - c
    r = np.linalg.norm(V, axis=1)
    assert r.std() < 1e-3 * r.mean()
    p = jaxrtg.subdiv.plan(m.faces, level=3, normals=normals, limit=normals == "limit")
    out = jaxrtg.subdiv.evaluate(p, V.astype(np.float32))
    ang = _angle_deg(np.asarray(out.normals, np.float64), np.asarray(out.positions, np.float64))
    assert ang.max() < tol, ang.max()


@pytest.mark.parametrize("name", ["irregular", "hemisphere.off", "vertex_onering.off"])
def test_limit_normals_orthogonal_to_reference_limit_tangents(name, x64):
    """normals="limit" against the reference's L steps followed by the limit tangent masks."""
    m = mesh(name)
    level = 2
    p = jaxrtg.subdiv.plan(m.faces, level=level, limit=True, normals="limit")
    out = jaxrtg.subdiv.evaluate(p, np.asarray(m.vertices))
    Vr, Fr = loop(m.vertices, m.faces, level)
    pos, t1, t2 = limit_masks(Vr, Fr)
    idx = match(np.asarray(out.positions), pos, 1e-12 * diagonal(m.vertices))
    N = np.asarray(out.normals)
    for t in (t1[idx], t2[idx]):
        t = t / np.linalg.norm(t, axis=1, keepdims=True)
        assert np.abs(np.sum(N * t, 1)).max() < 1e-9
    # And they point to the same side as the faces.
    F = p.faces
    P = np.asarray(out.positions)
    fn = np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
    assert np.mean(np.einsum("ij,ij->i", fn, N[F[:, 0]]) > 0) > 0.99


def test_shading_normals_stay_close_to_limit_normals(x64):
    """Subdivision shading subdivides the M1 normal field, which converges to a smooth field
    close to (not equal to) the limit surface's normals: a degree or so on average, up to ~10
    degrees next to the valence-3 and valence-8 vertices of this mesh."""
    m = mesh("irregular")
    for level in (1, 2, 3):
        a = jaxrtg.subdiv.evaluate(jaxrtg.subdiv.plan(m.faces, level=level), m.vertices).normals
        b = jaxrtg.subdiv.evaluate(jaxrtg.subdiv.plan(m.faces, level=level, normals="limit"), m.vertices).normals
        ang = _angle_deg(np.asarray(a), np.asarray(b))
        assert ang.mean() < 2.0 and ang.max() < 15.0, (level, ang.mean(), ang.max())
