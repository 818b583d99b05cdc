"""Topology against libigl and against brute-force definitions (tests/mesh/brute.py)."""

from __future__ import annotations

import igl
import numpy as np
import pytest

import jaxrtg.mesh as M
from jaxrtg import InputError
from tests.conftest import shared_path
from tests.mesh import brute

BUILT = {name: make() for name, make in M.BUILTINS.items()}
TRI_FILES = ["meshes/loop/bunny.off", "meshes/loop/hemisphere.off", "meshes/loop/vertex_onering.off",
             "meshes/creases/opensubdiv/loop_pole8.obj", "meshes/creases/opensubdiv/loop_xord_interior.obj"]
POLY_FILES = ["meshes/quad/suzanne_pmp.obj", "meshes/quad/hole_capsule.off",
              "meshes/creases/opensubdiv/catmark_nonquads.obj", "meshes/creases/opensubdiv/catmark_nonman_edges.obj",
              "meshes/creases/opensubdiv/loop_nonman_edges.obj", "meshes/creases/opensubdiv/catmark_val2_nonman.obj"]


def _mesh(key):
    return BUILT[key] if key in BUILT else M.load(shared_path(key))


def check_edges_brute(m):
    """edges() equals the dict-counting definition, field by field."""
    polys = brute.polygons(m)
    ef = brute.edge_faces(polys)
    e = M.edges(m)
    keys = sorted(ef)
    assert [tuple(r) for r in e.vertices.tolist()] == keys
    assert e.count.tolist() == [len(ef[k]) for k in keys]
    assert e.faces.tolist() == [[ef[k][0], ef[k][1] if len(ef[k]) > 1 else -1] for k in keys]
    assert e.boundary.tolist() == [len(ef[k]) == 1 for k in keys]
    assert e.nonmanifold.tolist() == [len(ef[k]) > 2 for k in keys]
    index = {k: i for i, k in enumerate(keys)}
    expect = np.full(m.faces.shape, -1)
    for f, i, a, b in brute.sides(polys):
        expect[f, i] = index[(min(a, b), max(a, b))]
    np.testing.assert_array_equal(e.face_edges, expect)


@pytest.mark.parametrize("key", list(BUILT) + TRI_FILES + POLY_FILES)
def test_edges_brute_force(key):
    check_edges_brute(_mesh(key))


@pytest.mark.parametrize("key", [k for k in BUILT if BUILT[k].is_triangle] + TRI_FILES)
def test_triangles_against_libigl(key):
    m = _mesh(key)
    f = m.faces.astype(np.int64)
    e = M.edges(m)
    # Unique edges.
    _, ue, _ = igl.unique_edge_map(f)[:3]
    assert {tuple(sorted(r)) for r in ue.tolist()} == {tuple(r) for r in e.vertices.tolist()}
    # Face adjacency: TT[f, i] is the face across side i (corner i -> i+1).
    tt, _ = igl.triangle_triangle_adjacency(f)
    other = np.where(e.faces[e.face_edges, 0] == np.arange(len(f))[:, None],
                     e.faces[e.face_edges, 1], e.faces[e.face_edges, 0])
    np.testing.assert_array_equal(other, tt)
    # Vertex-face incidence, both backends.
    vf, ni = igl.vertex_triangle_adjacency(f, m.num_vertices)
    for backend in ("igl", "numpy"):
        off, faces = M.vertex_faces(m.faces, num_vertices=m.num_vertices, _backend=backend)
        np.testing.assert_array_equal(off, ni)
        for v in range(m.num_vertices):
            assert sorted(faces[off[v]:off[v + 1]]) == sorted(vf[ni[v]:ni[v + 1]])
    # Boundary loops: same cycles, same direction.
    ours = {tuple(lp.tolist()) for lp in M.boundary_loops(m)}
    theirs = {tuple(np.roll(lp, -int(np.argmin(lp))).tolist()) for lp in igl.boundary_loop_all(f)}
    assert ours == theirs
    # Components by shared vertices; manifold vertices.
    labels, n = M.connected_components(m, _backend="numpy")
    vl = igl.vertex_components(f)[f[:, 0]]
    # The same partition of the faces: label pairs are a bijection.
    pairs = set(zip(labels.tolist(), vl.tolist()))
    assert n == len(np.unique(vl)) == len(pairs)
    assert len(M.nonmanifold_vertices(m)) == int((~igl.is_vertex_manifold(f)).sum())


@pytest.mark.parametrize("key", [k for k in BUILT if BUILT[k].is_triangle] + TRI_FILES)
def test_igl_and_numpy_backends_agree(key):
    m = _mesh(key)
    a, b = M.edges(m, _backend="igl"), M.edges(m, _backend="numpy")
    for field in ("vertices", "faces", "face_edges", "count"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    la, na = M.connected_components(m, _backend="igl")
    lb, nb = M.connected_components(m, _backend="numpy")
    assert na == nb and np.array_equal(la, lb)


@pytest.mark.parametrize("key", list(BUILT) + TRI_FILES + POLY_FILES)
def test_valences_components_extraordinary_brute(key):
    m = _mesh(key)
    polys = brute.polygons(m)
    nb = brute.neighbours(polys)
    val = M.valences(m)
    assert val.tolist() == [len(nb.get(v, ())) for v in range(m.num_vertices)]
    assert M.connected_components(m)[1] == brute.face_components(polys)
    ef = brute.edge_faces(polys)
    on_boundary = {v for k, f in ef.items() if len(f) == 1 for v in k}
    assert set(np.flatnonzero(M.boundary_vertices(m)).tolist()) == on_boundary
    used = {v for p in polys for v in p}
    tri = all(len(p) == 3 for p in polys)
    expect = [v for v in sorted(used)
              if len(nb.get(v, ())) != ((4 if tri else 3) if v in on_boundary else (6 if tri else 4))]
    assert M.extraordinary_vertices(m).tolist() == expect


@pytest.mark.parametrize("key", list(BUILT) + TRI_FILES + POLY_FILES)
def test_boundary_loops_cover_boundary_edges(key):
    m = _mesh(key)
    polys = brute.polygons(m)
    ef = brute.edge_faces(polys)
    boundary_half = {(a, b) for _, _, a, b in brute.sides(polys) if len(ef[(min(a, b), max(a, b))]) == 1}
    loops = M.boundary_loops(m)
    manifold = M.nonmanifold_vertices(m).size == 0
    walked = []
    for lp in loops:
        steps = [(int(lp[i]), int(lp[i + 1])) for i in range(len(lp) - 1)]
        wrap = (int(lp[-1]), int(lp[0]))
        if manifold or (wrap in boundary_half and wrap not in steps):
            steps.append(wrap)  # closed loop
        walked += steps
        if manifold:
            assert lp[0] == lp.min()
    # Every boundary side is walked once, in the direction of its face.
    assert len(walked) == len(set(walked))
    assert set(walked) == boundary_half


def test_builtin_topology_facts():
    # Euler characteristic V - E + F: 2 for the convex solids, 0 for tori, 1 for grids.
    for name, chi in [("tetrahedron", 2), ("octahedron", 2), ("icosahedron", 2), ("cube", 2), ("cube_tri", 2),
                      ("torus", 0), ("torus_tri", 0), ("grid", 1), ("grid_quad", 1), ("irregular", 0)]:
        m = BUILT[name]
        assert m.num_vertices - M.edges(m).num_edges + m.num_faces == chi, name
    assert set(M.valences(BUILT["irregular"]).tolist()) == {3, 4, 5, 6, 7, 8}
    assert M.extraordinary_vertices(BUILT["icosahedron"]).tolist() == list(range(12))
    assert M.extraordinary_vertices(BUILT["torus"]).size == 0


def test_nonmanifold_vertex_bowtie():
    # Two triangles sharing only vertex 0.
    bowtie = np.array([[0, 1, 2], [0, 3, 4]])
    assert M.nonmanifold_vertices(bowtie).tolist() == [0]
    assert M.nonmanifold_vertices(np.array([[0, 1, 2], [0, 2, 3]])).size == 0


def test_topology_input_errors():
    with pytest.raises(InputError, match=r"faces must be \(F, k\), got shape \(3,\)"):
        M.edges(np.array([0, 1, 2]))
    with pytest.raises(InputError, match=r"face_sizes must be \(2,\), got \(1,\)"):
        M.edges(np.array([[0, 1, 2], [0, 2, 3]]), np.array([3]))
    with pytest.raises(InputError, match="face 1 has a negative vertex index"):
        M.edges(np.array([[0, 1, 2], [0, -2, 3]]))
    with pytest.raises(InputError, match="faces index vertex 3 but num_vertices is 2"):
        M.valences(np.array([[0, 1, 3]]), num_vertices=2)


def test_empty_and_unused_vertices():
    e = M.edges(np.zeros((0, 3), np.int32))
    assert e.num_edges == 0 and e.face_edges.shape == (0, 3)
    labels, n = M.connected_components(np.zeros((0, 3), np.int32))
    assert labels.shape == (0,) and n == 0
    r = M.one_rings(np.array([[0, 1, 2]]), num_vertices=5)
    assert r.valence.tolist() == [2, 2, 2, 0, 0] and r.offsets.tolist() == [0, 2, 4, 6, 6, 6]
    assert M.extraordinary_vertices(np.array([[0, 1, 2]]), num_vertices=5).tolist() == [0, 1, 2]
