"""Exactness against OpenSubdiv 3.5 on its regression shapes (../shared/data/golden/opensubdiv).

Every shape the plan accepts (every manifold one) equals OpenSubdiv's uniform refinement at
levels 1-3, interpolated and limit positions, within 1e-12 of the bounding-box diagonal in
float64, with the same vertex and face counts and the same faces as vertex cycles after matching
vertices (the vertex order differs: see docs/subdivision.md). The plan is checked through its
host twin ``Plan.to_scipy()``: on every shape at levels 1-3 by the exhaustive sweep (``slow``,
``JAXRTG_SLOW=full``), and on a representative set (one shape per feature, levels 1-2) in every
run; the jit evaluation equals the host twin on that set. The non-manifold shapes are refused
with an InputError naming the element.
"""

from __future__ import annotations

import numpy as np
import pytest

import jaxrtg
from tests.subdiv.util import assert_same_faces, golden, golden_levels, golden_names, match

#: Shapes OpenSubdiv refines that the plan refuses: non-manifold edges or vertices, faces that
#: repeat a vertex (OpenSubdiv's degenerate non-manifold faces).
REFUSED = {
    "catmark_fan": r"edge \(7, 8\) is non-manifold",
    "catmark_gregory_test4": "vertex 4 is non-manifold",
    "catmark_nonman_edge100": r"edge \(200, 201\) is non-manifold: shared by 100 faces",
    "catmark_nonman_edges": "face 24 repeats a vertex",
    "catmark_nonman_quadpole360": "face 1 repeats a vertex",
    "catmark_nonman_quadpole64": "face 1 repeats a vertex",
    "catmark_nonman_quadpole8": "face 1 repeats a vertex",
    "catmark_nonman_verts": "vertex 1 is non-manifold",
    "catmark_val2_nonman": r"edge \(0, 1\) is non-manifold: shared by 4 faces",
    "loop_nonman_edge100": r"edge \(100, 101\) is non-manifold",
    "loop_nonman_edges": "face 51 repeats a vertex",
    "loop_nonman_verts": "vertex 1 is non-manifold",
    "loop_val2_interior": r"edge \(10, 11\) is non-manifold",
}
ACCEPTED = [n for n in golden_names() if n not in REFUSED]


def _check(name, level, limit):
    m, z = golden(name)
    assert f"vertices_{level}" in z.files, f"no level {level} in {name}'s golden data"
    p = jaxrtg.subdiv.plan(m, level=level, scheme=str(z["scheme"]), beta="loop", limit=limit)
    assert p.boundary == str(z["boundary"])
    ours = p.to_scipy() @ np.asarray(m.vertices)
    theirs = z[f"limit_{level}" if limit else f"vertices_{level}"]
    faces = z[f"faces_{level}"]
    used = np.unique(faces)            # OpenSubdiv keeps the vertices of hole faces
    tol = 1e-12 * float(np.linalg.norm(np.ptp(theirs[used], axis=0)))
    assert p.num_vertices == len(used) and len(p.faces) == len(faces)
    match(ours, theirs[used], tol)
    if not limit:
        remap = np.full(len(theirs), -1)
        remap[used] = np.arange(len(used))
        assert_same_faces(p.faces, ours, remap[faces], theirs[used], tol)
    return p, m, ours


@pytest.mark.parametrize("name", sorted(REFUSED))
def test_nonmanifold_shapes_are_refused_naming_the_element(name):
    m, z = golden(name)
    with pytest.raises(jaxrtg.InputError, match=REFUSED[name]):
        jaxrtg.subdiv.plan(m, level=1, scheme=str(z["scheme"]))


def test_every_shape_is_accepted_or_refused_by_name():
    assert set(REFUSED) <= set(golden_names()) and len(ACCEPTED) == 95


#: One shape per feature: semi-sharp creases, Chaikin, corners, holes, boundary "none" and
#: "edgecorner", polygons, smooth triangles, bilinear, loop creases, a valence-360 pole.
DEVICE = [("catmark_cube_creases1", 2), ("catmark_chaikin1", 2), ("catmark_cube_corner3", 2),
          ("catmark_hole_test2", 2), ("catmark_edgenone", 2), ("catmark_nonquads", 2),
          ("catmark_smoothtris1", 2), ("bilinear_nonquads1", 2), ("loop_icos_semisharp", 2),
          ("loop_pole360", 1), ("catmark_dart_edgecorner", 3)]


#: Every level 1-3 that OpenSubdiv's golden data holds (7 shapes stop at level 2).
EVERY = [(n, lv) for n, levels in golden_levels().items() if n not in REFUSED
         for lv in levels if lv <= 3]


@pytest.mark.slow
@pytest.mark.parametrize("limit", [False, True], ids=["points", "limit"])
@pytest.mark.parametrize("name,level", EVERY)
def test_equals_opensubdiv_every_shape(name, level, limit):
    _check(name, level, limit)


@pytest.mark.parametrize("limit", [False, True], ids=["points", "limit"])
@pytest.mark.parametrize("level", (1, 2))
@pytest.mark.parametrize("name", sorted({n for n, _ in DEVICE}))
def test_equals_opensubdiv(name, level, limit):
    _check(name, level, limit)


@pytest.mark.parametrize("name,level", DEVICE)
def test_jit_evaluate_equals_the_host_twin(name, level, x64):
    p, m, host = _check(name, level, False)
    out = jaxrtg.subdiv.evaluate(p, np.asarray(m.vertices))
    tol = 1e-12 * float(np.linalg.norm(np.ptp(host, axis=0)))
    assert np.abs(np.asarray(out.positions) - host).max() <= tol
