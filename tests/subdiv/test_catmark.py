"""Catmull-Clark and bilinear on the shared quad meshes (../shared/data/meshes/quad: BigGuy,
MonsterFrog, Spot, ...) against the reference twin, levels 1-3 (every mesh and level in the
exhaustive sweep, ``slow``, ``JAXRTG_SLOW=full``; in every run the small meshes at levels 1-2 and
the others at level 1), through the plan's host twin, plus the jit evaluation on two meshes."""

from __future__ import annotations

import numpy as np
import pytest

import jaxrtg
from tests.conftest import shared_path
from tests.subdiv.util import assert_same_faces, diagonal, reference_subdivide

QUAD = ["bigguy.obj", "chamfer-cube.off", "fandisk_quads.off", "hole_capsule.off", "horse_quad.obj",
        "monsterfrog.obj", "quadknot.obj", "rabbit_wings3d.obj", "spot_control_mesh.obj",
        "spot_quadrangulated.obj", "suzanne_pmp.obj"]
#: The reference is plain Python: in every run the small meshes go to level 2, the large to 1.
SMALL = {"chamfer-cube.off", "hole_capsule.off", "spot_control_mesh.obj", "suzanne_pmp.obj",
         "rabbit_wings3d.obj"}
EVERY = [(n, L) for n in QUAD for L in (1, 2, 3)]
BOUNDED = [(n, L) for n in QUAD for L in ((1, 2) if n in SMALL else (1,))]


def _mesh(name):
    return jaxrtg.mesh.load(shared_path("meshes", "quad", name))


@pytest.mark.slow
@pytest.mark.parametrize("name,level", EVERY)
def test_catmark_equals_reference_every_level(name, level):
    test_catmark_equals_reference(name, level)


@pytest.mark.parametrize("name,level", BOUNDED)
def test_catmark_equals_reference(name, level):
    m = _mesh(name)
    p = jaxrtg.subdiv.plan(m, level=level, scheme="catmark")
    ours = p.to_scipy() @ np.asarray(m.vertices)
    Vr, Fr = reference_subdivide(m, m.vertices, level, scheme="catmark")
    assert p.num_vertices == len(Vr) and p.faces.shape == Fr.shape
    assert_same_faces(p.faces, ours, Fr, Vr, 1e-12 * diagonal(m.vertices))


@pytest.mark.parametrize("name", ["spot_control_mesh.obj", "chamfer-cube.off"])
def test_bilinear_and_limit_equal_reference(name):
    m = _mesh(name)
    for opts in (dict(scheme="bilinear"), dict(scheme="catmark", limit=True, boundary="edgecorner")):
        p = jaxrtg.subdiv.plan(m, level=2, **opts)
        Vr, Fr = reference_subdivide(m, m.vertices, 2, **opts)
        assert_same_faces(p.faces, p.to_scipy() @ np.asarray(m.vertices), Fr, Vr,
                          1e-12 * diagonal(m.vertices))


@pytest.mark.parametrize("name,level", [("bigguy.obj", 2), ("spot_control_mesh.obj", 3)])
def test_jit_evaluate_equals_host_twin(name, level, x64):
    m = _mesh(name)
    p = jaxrtg.subdiv.plan(m, level=level, scheme="catmark")
    out = jaxrtg.subdiv.evaluate(p, np.asarray(m.vertices))
    host = p.to_scipy() @ np.asarray(m.vertices)
    assert np.abs(np.asarray(out.positions) - host).max() <= 1e-13 * diagonal(m.vertices)


def test_catmark_face_counts_follow_the_polygons():
    """One step turns an n-gon into n quads; each later step multiplies by 4."""
    m = _mesh("rabbit_wings3d.obj")
    for level in (1, 2, 3):
        p = jaxrtg.subdiv.plan(m, level=level, scheme="catmark")
        assert len(p.faces) == int(m.face_sizes.sum()) * 4 ** (level - 1)
