"""describe / mesh-info numbers against the SOURCES.md tables; the CLI and the demo part."""

from __future__ import annotations

import json

import pytest

import jaxrtg.mesh as M
from jaxrtg.cli import main
from tests.conftest import shared_path
from tests.mesh import brute
from tests.mesh.sources import mesh_rows, table

CLI_FILES = ["meshes/quad/suzanne_pmp.obj", "meshes/loop/teapot_trimesh.stl", "meshes/quad/hole_capsule.off",
             "meshes/creases/opensubdiv/catmark_nonman_edges.obj", "meshes/creases/opensubdiv/loop_val2_interior.obj",
             "meshes/quad/monsterfrog.obj"]


def _compare(info: dict, row: dict):
    assert info["vertices_used"] == row["V"]
    assert info["faces"] == row["F"]
    assert info["kind"] == row["kind"]
    assert info["face_sizes"] == row["sizes"]
    assert info["boundary_edges"] == row["boundary_edges"]
    assert (info["extraordinary_interior"], info["extraordinary_boundary"]) == (row["xo_interior"], row["xo_boundary"])
    assert info["components"] == row["comps"]
    assert info["nonmanifold_edges"] == row["nonmanifold_edges"]


def test_cli_mesh_info_matches_sources(capsys):
    assert main(["mesh-info", "--format", "json"] + [str(shared_path(f)) for f in CLI_FILES]) == 0
    infos = json.loads(capsys.readouterr().out)
    assert [d["name"] for d in infos] == [f.rsplit("/", 1)[1].rsplit(".", 1)[0] for f in CLI_FILES]
    for d, f in zip(infos, CLI_FILES):
        d["face_sizes"] = {int(k): v for k, v in d["face_sizes"].items()}  # JSON keys are strings
        _compare(d, table()[f])


@pytest.mark.parametrize("row", mesh_rows(), ids=lambda r: r["path"].rsplit("/", 1)[1])
def test_describe_matches_sources(row):
    _compare(M.describe(M.load(shared_path(row["path"]))), row)


def test_describe_brute_and_text():
    m = M.load(shared_path("meshes/quad/suzanne_pmp.obj"))
    d = M.describe(m)
    polys = brute.polygons(m)
    nb = brute.neighbours(polys)
    hist = {}
    for v in {v for p in polys for v in p}:
        hist[len(nb[v])] = hist.get(len(nb[v]), 0) + 1
    assert d["valences"] == dict(sorted(hist.items()))
    assert d["edges"] == len(brute.edge_faces(polys))
    assert d["boundary_loops"] == len(M.boundary_loops(m))
    assert d["euler"] == d["vertices_used"] - d["edges"] + d["faces"]
    text = M.format_info(d)
    assert text.splitlines()[0] == "suzanne_pmp"
    assert "500 mixed (3:32,4:468)" in text and f"{d['boundary_loops']}" in text
    table_md = M.markdown_table([d])
    assert table_md.count("\n") == 2 and "`suzanne_pmp`" in table_md


def test_describe_nonmanifold_counts():
    d = M.describe(M.load(shared_path("meshes/creases/opensubdiv/loop_nonman_verts.obj")))
    assert d["nonmanifold_vertices"] == len(M.nonmanifold_vertices(M.load(shared_path(
        "meshes/creases/opensubdiv/loop_nonman_verts.obj")))) > 0
    d = M.describe(M.load(shared_path("meshes/creases/opensubdiv/catmark_bishop.obj")))
    assert d["creases"] == 224 and d["tags"] == []


def test_cli_text_builtins_and_errors(capsys):
    assert main(["mesh-info", "--builtin", "cube", "irregular"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("cube\n") and "6 quad (4:6)" in out and "3:1,4:1,5:9,6:108,7:4,8:5" in out
    assert main(["mesh-info", "--builtin", "--format", "markdown"]) == 0
    assert capsys.readouterr().out.count("\n") == 2 + len(M.BUILTINS)
    assert main(["mesh-info", "--builtin", "teapot"]) == 2
    assert "unknown built-in mesh 'teapot'" in capsys.readouterr().err
    assert main(["mesh-info"]) == 2
    assert "give at least one FILE or --builtin" in capsys.readouterr().err
    assert main(["mesh-info", "missing.obj"]) == 2
    assert "missing.obj: no such mesh file" in capsys.readouterr().err


def test_demo_part_writes_table(tmp_path):
    from jaxrtg.demos import mesh as demo

    rows = demo.run(tmp_path)
    text = (tmp_path / "mesh_info.md").read_text()
    assert rows[0]["file"].endswith("mesh_info.md")
    for name, make in M.BUILTINS.items():
        # the table names each mesh as `mesh-info --builtin` accepts it
        assert make().name == name and f"`{name}`" in text
        assert main(["mesh-info", "--builtin", name]) == 0
