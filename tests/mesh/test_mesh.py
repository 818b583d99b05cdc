"""The Mesh dataclass and the built-in meshes."""

from __future__ import annotations

import numpy as np
import pytest

import jaxrtg.mesh as M
from jaxrtg import InputError


def signed_volume(m: M.Mesh) -> float:
    t = m.triangulated()
    p = t.vertices[t.faces]
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0)


def test_mesh_fields_and_properties():
    m = M.Mesh.from_polygons(np.eye(4, 3), [[0, 1, 2], [0, 2, 3, 1]][:1] + [[0, 2, 3]])
    assert m.is_triangle and not m.is_quad and not m.is_polygonal and m.faces.dtype == np.int32
    p = M.Mesh.from_polygons(np.zeros((6, 3)), [[0, 1, 2], [0, 2, 3, 4], [4, 3, 5]])
    assert p.faces.tolist() == [[0, 1, 2, -1], [0, 2, 3, 4], [4, 3, 5, -1]]
    assert p.face_sizes.tolist() == [3, 4, 3] and p.is_polygonal and not p.is_triangle
    assert [q.tolist() for q in p.polygons()] == [[0, 1, 2], [0, 2, 3, 4], [4, 3, 5]]
    assert p.num_vertices == 6 and p.num_faces == 3
    assert p.vertices.dtype == np.float64 and p.creases.shape == (0, 2) and p.corners.shape == (0,)
    with pytest.raises(ValueError):
        p.faces[0, 0] = 3  # read-only arrays: a frozen mesh stays frozen


def test_triangulated_fans_keep_area_and_orientation():
    m = M.torus(6, 4)
    t = m.triangulated()
    assert t.is_triangle and t.num_faces == 2 * m.num_faces
    assert np.array_equal(t.faces[0::2, 0], m.faces[:, 0])
    assert signed_volume(t) == pytest.approx(signed_volume(m))
    M.validate(t, scheme="loop")
    tris, parent = M.triangle_fans(np.array([[0, 1, 2, 3, 4], [5, 6, 7, -1, -1]]), np.array([5, 3]))
    assert tris.tolist() == [[0, 1, 2], [0, 2, 3], [0, 3, 4], [5, 6, 7]] and parent.tolist() == [0, 0, 0, 1]


def test_replace_resets_face_sizes():
    p = M.Mesh.from_polygons(np.zeros((5, 3)), [[0, 1, 2], [0, 2, 3, 4]])
    q = p.replace(faces=[[0, 1, 2]])
    assert q.face_sizes.tolist() == [3]


def test_mesh_input_errors():
    with pytest.raises(InputError, match=r"mesh 'mesh': vertices must be \(V, 3\), got shape \(3, 2\)"):
        M.Mesh(vertices=np.zeros((3, 2)), faces=[[0, 1, 2]])
    with pytest.raises(InputError, match=r"faces must be \(F, k\), got shape \(3,\)"):
        M.Mesh(vertices=np.zeros((3, 3)), faces=[0, 1, 2])
    with pytest.raises(InputError, match="faces must hold integer indices"):
        M.Mesh(vertices=np.zeros((3, 3)), faces=[[0, 1, 2.5]])
    with pytest.raises(InputError, match="faces contain negative indices \\(face 1\\); pass face_sizes"):
        M.Mesh(vertices=np.zeros((4, 3)), faces=[[0, 1, 2], [0, 2, -1]])
    with pytest.raises(InputError, match=r"face_sizes must be \(2,\), got \(3,\)"):
        M.Mesh(vertices=np.zeros((4, 3)), faces=[[0, 1, 2], [0, 2, 3]], face_sizes=[3, 3, 3])
    with pytest.raises(InputError, match=r"face 1 has size 5 outside \[1, 3\]"):
        M.Mesh(vertices=np.zeros((4, 3)), faces=[[0, 1, 2], [0, 2, 3]], face_sizes=[3, 5])
    with pytest.raises(InputError, match="face 0 has entries after its 2 corners that are not -1 padding"):
        M.Mesh(vertices=np.zeros((4, 3)), faces=[[0, 1, 2], [0, 2, 3]], face_sizes=[2, 3])
    with pytest.raises(InputError, match=r"uv must be \(3, 2\), got \(3, 3\)"):
        M.Mesh(vertices=np.zeros((3, 3)), faces=[[0, 1, 2]], uv=np.zeros((3, 3)))
    with pytest.raises(InputError, match=r"normals must be \(3, 3\), got \(2, 3\)"):
        M.Mesh(vertices=np.zeros((3, 3)), faces=[[0, 1, 2]], normals=np.zeros((2, 3)))
    with pytest.raises(InputError, match=r"crease_sharpness must be \(1,\), got \(2,\)"):
        M.Mesh(vertices=np.zeros((3, 3)), faces=[[0, 1, 2]], creases=[[0, 1]], crease_sharpness=[1, 2])
    with pytest.raises(InputError, match=r"corner_sharpness must be \(2,\), got \(1,\)"):
        M.Mesh(vertices=np.zeros((3, 3)), faces=[[0, 1, 2]], corners=[0, 1], corner_sharpness=[1])


def test_indices_beyond_int32_are_refused_not_wrapped():
    """Issue 14's int32 wrap: faces were checked, but face_sizes, crease and corner indices and
    the topology functions' faces were still cast with astype(np.int32), so 2**32 + 1 became a
    valid index 1 silently (a crease (0, 2**32 + 1) tagged edge (0, 1)). Every reader refuses
    them now, naming the input's own entry."""
    V, F = np.eye(4, 3), np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    big = 2**32 + 1
    with pytest.raises(InputError, match=r"creases\[0, 1\] = 4294967297 is beyond the int32 range"):
        M.Mesh(vertices=V, faces=F, creases=np.array([[0, big]]), crease_sharpness=[1.0])
    with pytest.raises(InputError, match=r"corners\[1\] = 4294967297 is beyond the int32 range"):
        M.Mesh(vertices=V, faces=F, corners=np.array([0, big]), corner_sharpness=[1.0, 2.0])
    with pytest.raises(InputError, match=r"face_sizes\[2\] = 4294967299 is beyond the int32 range"):
        M.Mesh(vertices=V, faces=F, face_sizes=np.array([3, 3, 2**32 + 3, 3]))
    with pytest.raises(InputError, match=r"corners must hold integers"):
        M.Mesh(vertices=V, faces=F, corners=[1.5], corner_sharpness=[1.0])
    wrapped = np.array([[0, 1, 2], [0, 2, big]])
    for f in (M.edges, M.one_rings, M.valences):
        with pytest.raises(InputError, match=r"faces\[1, 2\] = 4294967297 is beyond the int32 range"):
            f(wrapped)
    with pytest.raises(InputError, match=r"face_sizes\[0\] = 4294967299 is beyond the int32 range"):
        M.edges(F, np.array([2**32 + 3, 3, 3, 3]))
    m = M.Mesh(vertices=V, faces=F, creases=np.array([[0, 1]], np.int64), corners=np.array([3], np.uint64),
               crease_sharpness=[1.0], corner_sharpness=[2.0])
    assert m.creases.tolist() == [[0, 1]] and m.corners.tolist() == [3] and m.creases.dtype == np.int32


def test_builtin_parameter_errors():
    with pytest.raises(InputError, match="torus needs n_major >= 3 and n_minor >= 3, got 2, 8"):
        M.torus(2, 8)
    with pytest.raises(InputError, match="torus needs major > minor > 0, got major=1.0, minor=1.5"):
        M.torus(major=1.0, minor=1.5)
    with pytest.raises(InputError, match="grid needs nx >= 1 and ny >= 1, got 0, 3"):
        M.grid(0, 3)


CLOSED = ["tetrahedron", "octahedron", "icosahedron", "cube", "cube_tri", "torus", "torus_tri", "irregular"]


@pytest.mark.parametrize("name", CLOSED)
def test_closed_builtins_face_outward(name):
    m = M.BUILTINS[name]()
    assert M.edges(m).boundary.sum() == 0
    assert signed_volume(m) > 0
    t = m.triangulated()
    p = t.vertices[t.faces]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    c = p.mean(axis=1)
    if name.startswith(("torus", "irregular")):
        # Outward from the tube's centre circle.
        ring = c.copy()
        ring[:, 2] = 0
        ring *= (1.0 / np.linalg.norm(ring, axis=1))[:, None]
        out = c - ring
    else:
        out = c
    assert np.all(np.einsum("ij,ij->i", n, out) > 0)


def test_builtin_exact_properties():
    assert np.allclose(np.linalg.norm(M.icosahedron().vertices, axis=1), 1.0)
    assert np.allclose(np.linalg.norm(M.tetrahedron().vertices, axis=1), 1.0)
    t = M.torus(16, 8, 1.0, 0.35)
    r = np.hypot(np.hypot(t.vertices[:, 0], t.vertices[:, 1]) - 1.0, t.vertices[:, 2])
    assert np.allclose(r, 0.35)
    g = M.grid(4, 3)
    assert np.all(g.vertices[:, 2] == 0) and g.num_vertices == 20 and g.num_faces == 24
    assert M.grid(4, 3, quads=True).num_faces == 12
    assert M.cube(quads=False).num_faces == 12 and M.cube().num_faces == 6
    irr = M.irregular()
    assert irr.num_faces <= 400 and irr.is_triangle
    # Deterministic.
    for make in M.BUILTINS.values():
        a, b = make(), make()
        assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)


def test_docstring_examples_run_and_public_api_documented():
    import doctest
    import importlib

    for name in ["jaxrtg.mesh", "jaxrtg.mesh.mesh", "jaxrtg.mesh.builtin", "jaxrtg.mesh.topology",
                 "jaxrtg.mesh.io", "jaxrtg.mesh.obj", "jaxrtg.mesh.validate", "jaxrtg.mesh.info"]:
        result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
        assert result.failed == 0, name
    for symbol in M.__all__:
        obj = getattr(M, symbol)
        if callable(obj):
            assert obj.__doc__ and obj.__doc__.strip(), symbol
