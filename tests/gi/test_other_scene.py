"""Any Scene of diffuse triangles: the shared bunny on a floor, lit from above."""

from __future__ import annotations

import numpy as np

import jaxrtg.gi as gi
from jaxrtg.mesh import load
from jaxrtg.scene import Camera, Material, PointLight, Scene

from tests.conftest import shared_path
from tests.gi.conftest import ISM_VPLS, OPTS, SIZE, SPP


def bunny_on_floor() -> Scene:
    m = load(shared_path("meshes", "loop", "bunny.off"))
    v = (np.asarray(m.vertices) - [0.0, 0.033, 0.0]) * 1000.0      # metres -> mm, feet at y = 0
    f = np.asarray(m.faces, np.int32)
    floor = np.array([[-400, 0, -400], [400, 0, -400], [400, 0, 400], [-400, 0, 400]], float)
    verts = np.concatenate([v, floor])
    k = len(v)
    faces = np.concatenate([f, [[k, k + 2, k + 1], [k, k + 3, k + 2]]])
    mat = np.concatenate([np.zeros(len(f), np.int32), np.ones(2, np.int32)])
    cam = Camera.look_at([0, 150, 450], [0, 80, 0], [0, 1, 0], 45.0, SIZE, SIZE, near=1.0,
                         far=5e3)
    return Scene(verts, faces, mat, (Material(diffuse=(0.8, 0.6, 0.4), name="bunny"),
                                     Material(diffuse=(0.5, 0.5, 0.5), name="floor")),
                 (PointLight((150.0, 350.0, 150.0), intensity=2.0e5),), camera=cam, name="bunny")


def test_bunny_on_a_floor_ism_matches_exact():
    scene = bunny_on_floor()
    ism = gi.render(scene, vpls=ISM_VPLS, spp=SPP, **OPTS)
    exact = gi.render(scene, vpls=ISM_VPLS, spp=SPP, visibility="exact", **OPTS)
    assert ism.indirect.mean() > 0 and exact.direct.mean() > 0
    st = gi.image_stats(ism.image, exact.image)
    assert np.all(np.abs(st["mean_rel"]) <= 0.05), st
    assert st["block_rms"] <= 0.10, st
    d = gi.image_stats(ism.direct, exact.direct)
    assert np.all(np.abs(d["mean_rel"]) <= 0.01), d
