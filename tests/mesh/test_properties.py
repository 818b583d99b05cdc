"""Property tests: topology invariants on generated meshes (tests/strategies/mesh.py)."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import jaxrtg.mesh as M
from jaxrtg import InputError
from tests.mesh.rings import check_ccw_geometry, check_rings
from tests.mesh.test_topology import check_edges_brute
from tests.strategies import (
    cameras_looking_at,
    convex_hulls,
    flipped_meshes,
    manifold_meshes,
    mixed_meshes,
    open_meshes,
    quad_meshes,
)


def euler(m: M.Mesh) -> int:
    return m.num_vertices - M.edges(m).num_edges + m.num_faces


@given(manifold_meshes())
def test_topology_matches_definitions(m):
    M.validate(m)
    check_edges_brute(m)
    r = check_rings(m)
    e = M.edges(m)
    assert int(r.valence.sum()) == 2 * e.num_edges  # each edge is in two rings
    np.testing.assert_array_equal(r.valence, M.valences(m))
    walked = sum(len(lp) for lp in M.boundary_loops(m))
    assert walked == int(e.boundary.sum())  # manifold: loops are closed, one vertex per edge
    d = M.describe(m)
    assert d["nonmanifold_edges"] == d["nonmanifold_vertices"] == 0


@given(manifold_meshes())
def test_obj_round_trip(m):
    with tempfile.TemporaryDirectory() as tmp:
        M.save(Path(tmp) / "m.obj", m)
        r = M.load(Path(tmp) / "m.obj")
    np.testing.assert_array_equal(r.vertices, m.vertices)
    np.testing.assert_array_equal(r.faces, m.faces)
    np.testing.assert_array_equal(r.face_sizes, m.face_sizes)


@given(convex_hulls())
def test_convex_hulls_are_spheres_facing_out(m):
    M.validate(m, scheme="loop")
    assert euler(m) == 2 and M.connected_components(m)[1] == 1
    c = m.vertices.mean(axis=0)
    p = m.vertices[m.faces]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    assert np.all(np.einsum("ij,ij->i", n, p.mean(axis=1) - c) > 0)
    check_ccw_geometry(m, m.vertices - c)


@given(flipped_meshes())
def test_edge_flips_keep_topology_type(m):
    M.validate(m, scheme="loop")
    chi = {"icosahedron": 2, "octahedron": 2, "irregular": 0, "torus": 0}[m.name.split("_")[0]]
    assert euler(m) == chi
    assert M.valences(m).min() >= 3


@given(open_meshes())
def test_open_meshes_have_boundary_rings(m):
    M.validate(m)
    r = M.one_rings(m)
    loops = M.boundary_loops(m)
    assert all(len(lp) >= 3 for lp in loops)
    on_loop = np.zeros(m.num_vertices, bool)
    for lp in loops:
        on_loop[lp] = True
    np.testing.assert_array_equal(r.boundary, on_loop)
    np.testing.assert_array_equal(r.boundary, M.boundary_vertices(m, num_vertices=m.num_vertices))


@given(quad_meshes())
def test_quad_and_mixed_triangulation_keeps_euler(m):
    for mesh in (m, m.triangulated()):
        M.validate(mesh)
    assert euler(m.triangulated()) == euler(m)
    assert m.is_quad


@given(mixed_meshes())
def test_mixed_meshes(m):
    M.validate(m, scheme="catmark")
    assert euler(m.triangulated()) == euler(m)
    assert set(np.unique(m.face_sizes).tolist()) <= {3, 4}
    # Regular valence counts: quad-mesh rule for mixed meshes.
    xo = M.extraordinary_vertices(m)
    val, bnd = M.valences(m), M.boundary_vertices(m)
    regular = np.where(bnd, 3, 4) if not m.is_triangle else np.where(bnd, 4, 6)
    np.testing.assert_array_equal(xo, np.flatnonzero(val != regular))


@given(cameras_looking_at())
def test_camera_looks_at_mesh(mesh_camera):
    mesh, cam = mesh_camera
    center = 0.5 * (mesh.vertices.min(0) + mesh.vertices.max(0))
    xy, depth = cam.project(np.asarray([center], np.float32))
    np.testing.assert_allclose(np.asarray(xy[0]), [cam.width / 2, cam.height / 2], atol=1e-3)
    _, depths = cam.project(np.asarray(mesh.vertices, np.float32))
    assert float(np.min(depths)) > 0  # the whole mesh is in front of the camera


@given(st.one_of(convex_hulls(), flipped_meshes()), st.data())
def test_reversing_one_face_is_inconsistent(m, data):
    f = data.draw(st.integers(0, m.num_faces - 1))
    faces = np.array(m.faces)
    faces[f] = faces[f, ::-1]
    with pytest.raises(InputError, match=r"faces \d+ and \d+ traverse edge .* inconsistent orientation"):
        M.validate(m.replace(faces=faces))


@given(manifold_meshes(), st.data())
def test_duplicated_face_is_nonmanifold(m, data):
    f = data.draw(st.integers(0, m.num_faces - 1))
    polys = m.polygons()
    polys.insert(f, polys[f])
    bad = M.Mesh.from_polygons(m.vertices, polys, name="dup")
    # Each side of the copy either joins a third face or runs the same way as the original.
    with pytest.raises(InputError, match=r"mesh 'dup': (edge .* is non-manifold|faces .* inconsistent orientation)"):
        M.validate(bad)
