"""Loading every shared mesh (counts, face sizes, tags as SOURCES.md states) and round trips."""

from __future__ import annotations

import numpy as np
import pytest

import jaxrtg.mesh as M
from jaxrtg import InputError
from tests.conftest import SHARED_DATA, shared_path
from tests.mesh import brute
from tests.mesh.sources import table

FILES = sorted(p.relative_to(SHARED_DATA).as_posix() for p in (SHARED_DATA / "meshes").rglob("*")
               if p.suffix.lower() in (".obj", ".off", ".ply", ".stl"))


def test_every_mesh_file_is_listed():
    shared_path("meshes")
    assert len(FILES) > 100
    assert set(FILES) <= set(table()), sorted(set(FILES) - set(table()))


@pytest.fixture(scope="module")
def loaded():
    return {rel: M.load(shared_path(rel)) for rel in FILES}


@pytest.mark.parametrize("rel", FILES)
def test_load_matches_sources(loaded, rel):
    row, m = table()[rel], loaded[rel]
    polys = brute.polygons(m)
    assert len(polys) == row["F"]
    assert len({v for p in polys for v in p}) == row["V"]
    sizes = {}
    for p in polys:
        sizes[len(p)] = sizes.get(len(p), 0) + 1
    assert sizes == row["sizes"]  # quads and polygons kept as stored
    if row["kind"] == "quad":
        assert m.is_quad and m.faces.shape[1] == 4
    if row["kind"] == "mixed":
        assert m.is_polygonal
    ef = brute.edge_faces(polys)
    assert sum(len(f) == 1 for f in ef.values()) == row["boundary_edges"]
    tags = row["tags"]
    assert len(m.creases) == tags.get("crease", 0)
    assert len(m.corners) == tags.get("corner", 0)
    other = {}
    for t in m.tags:
        other[t[0]] = other.get(t[0], 0) + 1
    assert other == {k: v for k, v in tags.items() if k not in ("crease", "corner")}


def test_obj_keeps_vertex_order_and_position_indices():
    # catmark_cube: 8 positions, 14 uvs (seams); the faces must index the 8 positions as written.
    path = shared_path("meshes/creases/opensubdiv/catmark_cube.obj")
    m = M.load(path)
    lines = [ln.split() for ln in path.read_text().splitlines()]
    v = np.array([[float(x) for x in ln[1:4]] for ln in lines if ln[:1] == ["v"]])
    f = [[int(c.split("/")[0]) - 1 for c in ln[1:]] for ln in lines if ln[:1] == ["f"]]
    np.testing.assert_array_equal(m.vertices, v)
    np.testing.assert_array_equal(m.faces, f)
    assert m.uv is None  # a position with two uvs: per-vertex uv would be wrong


def test_crease_values_parsed():
    m = M.load(shared_path("meshes/creases/opensubdiv/catmark_bishop.obj"))
    lines = [ln.split() for ln in shared_path("meshes/creases/opensubdiv/catmark_bishop.obj").read_text().splitlines()]
    tags = [ln for ln in lines if ln[:2] == ["t", "crease"]]
    np.testing.assert_array_equal(m.creases, [[int(t[3]), int(t[4])] for t in tags])
    np.testing.assert_array_equal(m.crease_sharpness, [float(t[5]) for t in tags])
    c = M.load(shared_path("meshes/creases/opensubdiv/catmark_cube_corner4.obj"))
    corner = [ln for ln in shared_path("meshes/creases/opensubdiv/catmark_cube_corner4.obj").read_text().splitlines()
              if ln.startswith("t corner")][0].split()
    assert c.corners.tolist() == [int(corner[3])] and c.corner_sharpness.tolist() == [float(corner[4])]


def test_stl_is_welded_in_first_appearance_order():
    import trimesh

    path = shared_path("meshes/loop/teapot_trimesh.stl")
    soup = trimesh.load(str(path), process=False)
    m = M.load(path)
    # Same triangles, point for point.
    np.testing.assert_array_equal(m.vertices[m.faces], np.asarray(soup.vertices)[np.asarray(soup.faces)])
    assert len(np.unique(m.vertices, axis=0)) == m.num_vertices
    first = [int(np.flatnonzero(m.faces.reshape(-1) == i)[0]) for i in range(m.num_vertices)]
    assert first == sorted(first)
    assert M.load(path, weld=False).num_vertices == 3 * m.num_faces


@pytest.mark.parametrize("ext", ["obj", "off", "ply"])
@pytest.mark.parametrize("rel", ["meshes/quad/rabbit_wings3d.obj", "meshes/creases/opensubdiv/catmark_bishop.obj",
                                 "meshes/loop/bunny.off", "meshes/creases/opensubdiv/catmark_nonman_bareverts.obj"])
def test_round_trip_exact(tmp_path, rel, ext):
    m = M.load(shared_path(rel))
    M.save(tmp_path / f"m.{ext}", m)
    r = M.load(tmp_path / f"m.{ext}")
    np.testing.assert_array_equal(r.vertices, m.vertices)  # float64 written with repr
    np.testing.assert_array_equal(r.faces, m.faces)
    np.testing.assert_array_equal(r.face_sizes, m.face_sizes)
    if ext == "obj":
        np.testing.assert_array_equal(r.creases, m.creases)
        np.testing.assert_array_equal(r.crease_sharpness, m.crease_sharpness)
        assert r.tags == m.tags


@pytest.mark.parametrize("rel", FILES)
def test_round_trip_every_file_obj(tmp_path, loaded, rel):
    m = loaded[rel]
    M.save(tmp_path / "m.obj", m)
    r = M.load(tmp_path / "m.obj")
    for key in ("vertices", "faces", "face_sizes", "creases", "crease_sharpness", "corners", "corner_sharpness"):
        np.testing.assert_array_equal(getattr(r, key), getattr(m, key), err_msg=key)
    assert r.tags == m.tags


def test_round_trip_uv_normals(tmp_path):
    m = M.torus(5, 4)
    rng = np.random.default_rng(0)
    m = m.replace(uv=rng.random((m.num_vertices, 2)), normals=rng.normal(size=(m.num_vertices, 3)))
    for ext in ("obj", "ply"):
        M.save(tmp_path / f"t.{ext}", m)
        r = M.load(tmp_path / f"t.{ext}")
        np.testing.assert_array_equal(r.uv, m.uv)
        np.testing.assert_array_equal(r.normals, m.normals)


def test_round_trip_stl_geometry(tmp_path):
    m = M.cube()  # quads: STL stores the fan triangulation
    M.save(tmp_path / "c.stl", m)
    r = M.load(tmp_path / "c.stl")
    t = m.triangulated()
    np.testing.assert_allclose(r.vertices[r.faces], t.vertices[t.faces], atol=1e-6)  # STL is float32


def test_binary_ply_triangles(tmp_path):
    import trimesh

    m = M.icosahedron()
    trimesh.Trimesh(m.vertices, m.faces, process=False).export(str(tmp_path / "i.ply"), encoding="binary")
    r = M.load(tmp_path / "i.ply")
    np.testing.assert_array_equal(r.faces, m.faces)
    np.testing.assert_allclose(r.vertices, m.vertices, atol=1e-6)


# ------------------------------------------------------------------------------ error paths

def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


TRI = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"


def test_load_errors(tmp_path):
    with pytest.raises(InputError, match="no such mesh file"):
        M.load(tmp_path / "missing.obj")
    with pytest.raises(InputError, match="unsupported mesh format 'xyz'"):
        M.load(_write(tmp_path, "a.xyz", ""))
    with pytest.raises(InputError, match="unsupported mesh format"):
        M.save(tmp_path / "a.fbx", M.cube())
    with pytest.raises(InputError, match=r"a.obj: no vertices"):
        M.load(_write(tmp_path, "a.obj", "# empty\n"))
    with pytest.raises(InputError, match=r"b.obj:2: cannot parse"):
        M.load(_write(tmp_path, "b.obj", "v 0 0 0\nv 1 x 0\n"))
    with pytest.raises(InputError, match=r"c.obj:4: face with 2 corners"):
        M.load(_write(tmp_path, "c.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n"))
    with pytest.raises(InputError, match=r"d.obj:4: face uses vertex 6 but the file has 3"):
        M.load(_write(tmp_path, "d.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 6\n"))
    with pytest.raises(InputError, match=r"e.obj:4: v index -4 out of range"):
        M.load(_write(tmp_path, "e.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -4\n"))
    with pytest.raises(InputError, match=r"f.obj:2: 'v' line has 2 values \(need 3 to 7\)"):
        M.load(_write(tmp_path, "f.obj", "v 0 0 0\nv 1 0\nv 0 1 0\nf 1 2 3\n"))
    with pytest.raises(InputError, match=r"g.obj:2: malformed tag line 't crease 2/1/0 0 1'"):
        M.load(_write(tmp_path, "g.obj", "v 0 0 0\nt crease 2/1/0 0 1\n"))
    with pytest.raises(InputError, match=r"h.obj: crease tag needs >= 2 vertices"):
        M.load(_write(tmp_path, "h.obj", TRI + "t crease 2/2/0 0 1 1.0 2.0\n"))
    with pytest.raises(InputError, match=r"i.obj: corner tag needs 1 or 2 sharpness values, got 3"):
        M.load(_write(tmp_path, "i.obj", TRI + "t corner 2/3/0 0 1 1 2 3\n"))


@pytest.mark.parametrize("text, message", [
    # index 0 does not exist in OBJ (it used to wrap to the last vertex)
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 0 1 2\n", r"z.obj:5: v index 0 is invalid"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/0 2/1 3/1\n", r"z.obj:5: vt index 0 is invalid"),
    # a file cut in the middle of a 'vn' line: the short record, then no faces
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0\n", r"z.obj:4: 'vn' line has 2 values \(need 3\)"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\n", r"z.obj: no faces"),
    ("v 0 0 0\nvn 0 0 1 1\n", r"z.obj:2: 'vn' line has 4 values"),
    ("v 0 0 0\nvt\n", r"z.obj:2: 'vt' line has 0 values \(need 1 to 3\)"),
    ("v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", r"z.obj:1: 'v' line has a NaN or infinite value"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3/4/5/6\n", r"z.obj:4: malformed face corner '3/4/5/6'"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/1 2/1 3/2\nvt 0 0\n", r"z.obj:4: face uses uv 2 but the file has 1"),
    # a continued line keeps the number of the line it starts on
    ("v 0 0 \\\n 0\nv 1 0 0\nv 0 1 0\nf 1 2 \\\n 9\n", r"z.obj:5: face uses vertex 9 but the file has 3"),
])
def test_obj_malformed_lines_name_their_line(tmp_path, text, message):
    with pytest.raises(InputError, match=message):
        M.load(_write(tmp_path, "z.obj", text))


def test_load_and_save_paths(tmp_path):
    (tmp_path / "d.obj").mkdir()
    with pytest.raises(InputError, match="is a directory, not a mesh file"):
        M.load(tmp_path / "d.obj")
    with pytest.raises(InputError, match="folder .*nowhere does not exist"):
        M.save(tmp_path / "nowhere" / "m.obj", M.cube())
    with pytest.raises(InputError, match="is a directory; give a file name"):
        M.save(tmp_path / "d.obj", M.cube())
    assert not (tmp_path / "nowhere").exists()


def test_obj_forward_references_and_extra_values_load(tmp_path):
    # faces may come before the vertices they use; 'v' may carry w or a colour
    m = M.load(_write(tmp_path, "fw.obj", "f 1 2 3\nv 0 0 0 1\nv 1 0 0 0.5 0.5 0.5\nv 0 1 0\n"))
    assert m.faces.tolist() == [[0, 1, 2]]
    np.testing.assert_array_equal(m.vertices[1], [1, 0, 0])


def test_obj_negative_indices_and_chains(tmp_path):
    m = M.load(_write(tmp_path, "n.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf -4 -3 -2 -1\n"
                      "t crease 3/1/0 0 1 2 2.5\nt crease 3/2/0 2 3 0 1.0 4.0\n"))
    assert m.faces.tolist() == [[0, 1, 2, 3]]
    assert m.creases.tolist() == [[0, 1], [1, 2], [2, 3], [3, 0]]
    assert m.crease_sharpness.tolist() == [2.5, 2.5, 1.0, 4.0]


def test_off_errors(tmp_path):
    with pytest.raises(InputError, match="not an OFF file"):
        M.load(_write(tmp_path, "a.off", "PLY\n"))
    with pytest.raises(InputError, match="OFF header says 4 vertices and 1 faces, file has 3 and 0"):
        M.load(_write(tmp_path, "b.off", "OFF\n4 1 0\n0 0 0\n1 0 0\n0 1 0\n"))
    with pytest.raises(InputError, match="malformed OFF .*face 0 declares 4 corners, has 3"):
        M.load(_write(tmp_path, "c.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n4 0 1 2\n"))
    with pytest.raises(InputError, match=r"d.off: face 0 indexes a vertex outside \[0, 3\)"):
        M.load(_write(tmp_path, "d.off", "OFF 3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n"))
    m = M.load(_write(tmp_path, "e.off", "OFF 3 1 0\n# comment\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2 255 0 0\n"))
    assert m.faces.tolist() == [[0, 1, 2]]


def test_ply_errors(tmp_path):
    with pytest.raises(InputError, match="not a PLY file"):
        M.load(_write(tmp_path, "a.ply", "OFF\n"))
    header = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n" \
             "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
    with pytest.raises(InputError, match=r"b.ply: face 0 indexes a vertex outside \[0, 3\)"):
        M.load(_write(tmp_path, "b.ply", header + "0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n"))
    with pytest.raises(InputError, match="malformed ASCII PLY"):
        M.load(_write(tmp_path, "c.ply", header + "0 0 0\n1 0 0\n0 1 q\n3 0 1 2\n"))
    with pytest.raises(InputError, match="PLY has no vertex element"):
        M.load(_write(tmp_path, "d.ply", "ply\nformat ascii 1.0\nend_header\n"))
    import struct

    binary = header.replace("ascii", "binary_little_endian").replace("vertex 3", "vertex 4").encode()
    body = struct.pack("<12f", 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0) + struct.pack("<B4i", 4, 0, 1, 2, 3)
    (tmp_path / "q.ply").write_bytes(binary + body)
    with pytest.raises(InputError, match="binary PLY with non-triangle faces is not supported"):
        M.load(tmp_path / "q.ply")
    (tmp_path / "r.ply").write_bytes(binary + body[:-3])
    with pytest.raises(InputError, match="trimesh cannot read it"):
        M.load(tmp_path / "r.ply")
