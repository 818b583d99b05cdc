"""Every validate error path, with its message; valid meshes pass unchanged."""

from __future__ import annotations

import numpy as np
import pytest

import jaxrtg.mesh as M
from jaxrtg import InputError
from tests.conftest import shared_path

SQUARE = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)


def tri(faces, vertices=SQUARE, **kw):
    return M.Mesh(vertices=vertices, faces=np.array(faces), name="t", **kw)


@pytest.mark.parametrize("name", list(M.BUILTINS))
def test_builtins_are_valid(name):
    m = M.BUILTINS[name]()
    assert M.validate(m) is m
    M.validate(m, scheme="catmark")
    if m.is_triangle:
        M.validate(m, scheme="loop")


def test_polygons_valid_for_catmark_and_bilinear_not_loop():
    m = M.load(shared_path("meshes/creases/opensubdiv/catmark_nonquads.obj"))
    M.validate(m, scheme="catmark")
    M.validate(m, scheme="bilinear")
    with pytest.raises(InputError, match=r"mesh 'catmark_nonquads': face \d+ has [4-9] corners; "
                                         "scheme 'loop' needs triangles"):
        M.validate(m, scheme="loop")


def test_unreferenced_vertices_allowed():
    v = np.concatenate([SQUARE, [[5.0, 5.0, 5.0]]])
    M.validate(tri([[0, 1, 2], [0, 2, 3]], vertices=v))


def test_unknown_scheme():
    with pytest.raises(InputError, match="unknown scheme 'butterfly'; use one of loop, catmark, bilinear"):
        M.validate(M.cube(), scheme="butterfly")


@pytest.mark.parametrize("key,width", [("vertices", 3), ("uv", 2), ("normals", 3)])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite(key, width, bad):
    a = np.zeros((4, width)) if key != "vertices" else SQUARE.copy()
    a[2, width - 1] = bad
    kw = {"vertices": a} if key == "vertices" else {key: a}
    m = tri([[0, 1, 2], [0, 2, 3]], **kw) if key != "vertices" else tri([[0, 1, 2], [0, 2, 3]], vertices=a)
    with pytest.raises(InputError, match=rf"mesh 't': {key} of vertex 2 contain NaN or inf"):
        M.validate(m)


def test_face_with_too_few_corners():
    m = M.Mesh(vertices=SQUARE, faces=[[0, 1, 2], [0, 2, -1]], face_sizes=[3, 2], name="t")
    with pytest.raises(InputError, match=r"mesh 't': face 1 has 2 corners \(need at least 3\)"):
        M.validate(m)


def test_negative_index():
    m = M.Mesh(vertices=SQUARE, faces=[[0, 1, 2, -1], [0, 2, -3, 3]], face_sizes=[3, 4], name="t")
    with pytest.raises(InputError, match=r"mesh 't': face 1 corner 2 has a negative index \(-3\)"):
        M.validate(m)


def test_index_out_of_range():
    with pytest.raises(InputError, match=r"mesh 't': face 1 corner 1 has an index >= 4 vertices \(9\)"):
        M.validate(tri([[0, 1, 2], [0, 9, 3]]))


def test_repeated_index():
    with pytest.raises(InputError, match="mesh 't': face 1 repeats vertex 2"):
        M.validate(tri([[0, 1, 2], [2, 3, 2]]))
    m = M.Mesh(vertices=SQUARE, faces=[[0, 1, 2, -1], [0, 2, 3, 2]], face_sizes=[3, 4], name="t")
    with pytest.raises(InputError, match="mesh 't': face 1 repeats vertex 2"):
        M.validate(m)


def test_degenerate_face():
    v = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]], float)  # 0, 1, 2 collinear
    with pytest.raises(InputError, match=r"mesh 't': face 1 is degenerate \(area 0\)"):
        M.validate(tri([[0, 3, 1], [0, 1, 2]], vertices=v))
    # A tiny but proper triangle passes: the threshold is relative to the mesh size.
    M.validate(tri([[0, 1, 2]], vertices=SQUARE * 1e-6))


def test_nonmanifold_edge():
    v = np.concatenate([SQUARE, [[0.5, 0.5, 1.0]]])
    with pytest.raises(InputError, match=r"mesh 't': edge \(0, 2\) is non-manifold: shared by 3 faces \(0, 1, 2\)"):
        M.validate(tri([[0, 1, 2], [0, 2, 3], [2, 0, 4]], vertices=v))


def test_inconsistent_orientation():
    with pytest.raises(InputError, match=r"mesh 't': faces 0 and 1 traverse edge \(0, 2\) in the same "
                                         "direction: inconsistent orientation"):
        M.validate(tri([[0, 1, 2], [0, 3, 2]]))


def test_nonmanifold_vertex():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], float)
    with pytest.raises(InputError, match="mesh 't': vertex 0 is non-manifold: its faces form 2 separate fans"):
        M.validate(tri([[0, 1, 2], [0, 3, 4]], vertices=v))
    tet = M.tetrahedron()
    v2 = np.concatenate([tet.vertices, tet.vertices[1:] + [0, 0, -3.0]])
    two = M.Mesh(vertices=v2, faces=np.concatenate([tet.faces, np.where(tet.faces == 0, 0, tet.faces + 3)]),
                 name="two")
    with pytest.raises(InputError, match="mesh 'two': vertex 0 is non-manifold: its faces form more than one fan"):
        M.validate(two)


def test_crease_and_corner_tags():
    ok = dict(creases=[[0, 1]], crease_sharpness=[2.0], corners=[3], corner_sharpness=[1.0])
    M.validate(tri([[0, 1, 2], [0, 2, 3]], **ok))
    with pytest.raises(InputError, match=r"mesh 't': crease 0 names vertex outside \[0, 4\): \[0, 7\]"):
        M.validate(tri([[0, 1, 2], [0, 2, 3]], creases=[[0, 7]], crease_sharpness=[1.0]))
    with pytest.raises(InputError, match=r"mesh 't': corner 1 names vertex outside \[0, 4\): \[-1\]"):
        M.validate(tri([[0, 1, 2], [0, 2, 3]], corners=[0, -1], corner_sharpness=[1.0, 1.0]))
    with pytest.raises(InputError, match="mesh 't': crease 0 has sharpness -1.0 \\(need >= 0\\)"):
        M.validate(tri([[0, 1, 2], [0, 2, 3]], creases=[[0, 1]], crease_sharpness=[-1.0]))
    with pytest.raises(InputError, match="mesh 't': corner 0 has sharpness nan"):
        M.validate(tri([[0, 1, 2], [0, 2, 3]], corners=[0], corner_sharpness=[np.nan]))
    with pytest.raises(InputError, match=r"mesh 't': crease 1 \(1, 3\) is not an edge of the mesh"):
        M.validate(tri([[0, 1, 2], [0, 2, 3]], creases=[[0, 1], [1, 3]], crease_sharpness=[1.0, 1.0]))


def test_loop_needs_triangles():
    with pytest.raises(InputError, match="mesh 'cube': face 0 has 4 corners; scheme 'loop' needs triangles"):
        M.validate(M.cube(), scheme="loop")


def test_shared_nonmanifold_meshes_rejected():
    for rel, pattern in [("catmark_nonman_edge100.obj", r"edge \(200, 201\) is non-manifold: shared by 100 faces"),
                         ("loop_nonman_verts.obj", "vertex 1 is non-manifold"),
                         ("catmark_nonman_quadpole8.obj", "face 1 repeats vertex 4")]:
        with pytest.raises(InputError, match=pattern):
            M.validate(M.load(shared_path("meshes/creases/opensubdiv", rel)))


def test_polygon_areas_against_triangle_fans():
    m = M.load(shared_path("meshes/quad/spot_control_mesh.obj"))
    tris, parent = M.triangle_fans(m.faces, m.face_sizes)
    p = m.vertices[tris]
    fan = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    per_face = np.bincount(parent, weights=fan, minlength=m.num_faces)
    planar = M.polygon_areas(m.vertices, m.faces, m.face_sizes)
    # Equal for planar faces; the Newell area is never larger than the fan's sum.
    assert np.all(planar <= per_face * (1 + 1e-12))
    tri = m.face_sizes == 3
    np.testing.assert_allclose(planar[tri], per_face[tri], rtol=1e-12)
