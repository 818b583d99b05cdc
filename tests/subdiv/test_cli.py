"""``jaxrtg subdivide`` and the demo part."""

from __future__ import annotations


import igl
import numpy as np

import jaxrtg
from jaxrtg.cli import main
from tests.subdiv.util import diagonal, match


def test_subdivide_command_matches_igl(tmp_path, capsys):
    m = jaxrtg.mesh.irregular()
    src, dst = tmp_path / "in.obj", tmp_path / "out.obj"
    jaxrtg.mesh.save(src, m)
    assert main(["subdivide", str(src), str(dst), "--level", "2"]) == 0
    out = jaxrtg.mesh.load(dst)
    Vi, Fi = igl.loop(np.asarray(m.vertices), np.asarray(m.faces, np.int64), 2)
    match(out.vertices, Vi, 1e-9 * diagonal(Vi))
    assert out.faces.shape == Fi.shape
    assert "-> " in capsys.readouterr().out


def test_subdivide_command_schemes_limit_and_errors(tmp_path, capsys):
    src = tmp_path / "quads.obj"
    jaxrtg.mesh.save(src, jaxrtg.mesh.cube(quads=True))
    assert main(["subdivide", str(src), str(tmp_path / "o.obj"), "--level", "1"]) == 2
    assert "needs triangles" in capsys.readouterr().err
    assert main(["subdivide", str(src), str(tmp_path / "o.obj"), "-L", "2", "--scheme", "catmark"]) == 0
    assert jaxrtg.mesh.load(tmp_path / "o.obj").faces.shape == (96, 4)
    assert main(["subdivide", str(src), str(tmp_path / "o.stl"), "-L", "1", "--scheme", "catmark"]) == 0
    tri = tmp_path / "tri.off"
    jaxrtg.mesh.save(tri, jaxrtg.mesh.icosahedron())
    assert main(["subdivide", str(tri), str(tmp_path / "o.off"), "-L", "1", "--limit"]) == 0
    assert main(["subdivide", str(tri), str(tmp_path / "o.off"), "-L", "0"]) == 2
    assert "level must be >= 1" in capsys.readouterr().err


def test_subdivide_checks_the_output_before_any_work(tmp_path, capsys):
    """The bug: ``jaxrtg subdivide bunny.off o.xyz --level 4`` failed on the extension after
    83 s of work. Now a bad extension or a missing folder is refused before the input is read
    (here the input does not even exist, so reading it first would give another error)."""
    assert main(["subdivide", str(tmp_path / "missing.off"), str(tmp_path / "o.xyz"), "-L", "4"]) == 2
    assert "unsupported mesh format 'xyz'" in capsys.readouterr().err
    assert main(["subdivide", str(tmp_path / "missing.off"), "/nonexistent/o.obj", "-L", "1"]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_demo_part_writes_image_and_mesh(tmp_path, monkeypatch):
    from jaxrtg.demos import subdiv as part

    monkeypatch.setattr(part, "LEVELS", (0, 1))   # the real demo renders 0..3; keep the test short
    monkeypatch.setattr(part, "SIZE", 48)
    rows = part.run(tmp_path)
    img = jaxrtg.image.read(tmp_path / "subdiv_levels.png")
    assert img.shape[0] >= 48 and img.std() > 0.05
    obj = jaxrtg.mesh.load(tmp_path / "subdiv_level1.obj")
    assert obj.faces.shape == (len(jaxrtg.mesh.irregular().faces) * 4, 3)
    assert any("configurations" in r["what"] for r in rows)


def test_demo_creases_picture(tmp_path, monkeypatch):
    """demos.subdiv_schemes.creases (the docs' subdiv_creases.png): every panel rendered, titles
    with the shape's name and singular counts ('1 corner', not '1 corners')."""
    from jaxrtg.demos import subdiv as base
    from jaxrtg.demos import subdiv_schemes as part

    assert part._count(1, "corner") == "1 corner" and part._count(0, "corner") == "0 corners"
    titles = []
    monkeypatch.setattr(part, "SIZE", 64)
    monkeypatch.setattr(part, "figure", lambda panels, t, path, **kw: titles.extend(t) or
                        base.figure(panels, t, path, **kw))
    img = jaxrtg.image.read(part.creases(tmp_path))
    assert img.std() > 0.05 and len(titles) == len(part.CREASES)
    assert "(catmark_cube_corner3)\n0 crease edges, 1 corner\nsharpness 3" in titles[1]
