"""Any Scene of diffuse triangles: the shared bunny on a floor, lit from above.

The full frame comparison (every stage compiled anew for the bunny's triangles, ~1/3 of the
room's test time) is ``slow``; its bounded form checks the part that is specific to the scene's
geometry, the ISMs, at the session's shapes (tree size, VPL count, R, receivers), with VPLs
shot by the NumPy/Embree twin: no program compiled for the bunny's triangles."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import jaxrtg.gi as gi
import reference.gi as ref
from jaxrtg.mesh import load
from jaxrtg.scene import Camera, Material, PointLight, Scene

from tests.conftest import shared_path
from tests.gi.conftest import ISM_VPLS, OPTS, R, SIZE, SPP, SURFELS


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


@pytest.fixture(scope="module")
def bunny():
    return bunny_on_floor()


def test_bunny_isms_agree_with_exact_visibility(bunny):
    """Bounded form: ISMs of the bunny's surfel tree (cut points) against Embree shadow rays:
    >= 95 % of the shadow tests agree over the pairs that carry light, and at least half of
    the pairs the bunny shadows are shadowed in the ISMs."""
    caster = gi.RayCaster(bunny.vertices, bunny.faces)
    shot = ref.shoot_vpls(bunny, 4 * ISM_VPLS, seed=0, caster=caster)
    pick = np.linspace(0, len(shot.position) - 1, ISM_VPLS).astype(int)
    vpls = gi.VPLs(*(jnp.asarray(getattr(shot, k)[pick], jnp.float32)
                     for k in ("position", "normal", "flux")))
    tree = gi.surfel_tree(gi.surfels(bunny, SURFELS, seed=0))
    rec = gi.surfels(bunny, 2048, seed=5)
    exact = gi.exact_visibility(caster, vpls, rec.position, rec.normal)
    mask = np.asarray(gi.pair_mask(rec.position, rec.normal, vpls.position, vpls.normal))
    m = gi.ism(tree, vpls, R)
    vis = gi.ism_pair_visibility(m.depth, vpls.position, vpls.normal, jnp.asarray(rec.position),
                                 jnp.asarray(rec.normal), resolution=R)
    a = gi.agreement(np.asarray(vis), exact, mask)
    shadowed = mask & (exact == 0)
    assert a["pairs"] > 10000 and shadowed.sum() > 200, (a, shadowed.sum())
    assert a["agree"] >= 0.95, a
    # and not by calling everything lit: most pairs the bunny shadows are shadowed in the ISMs
    caught = float((np.asarray(vis)[shadowed] < 0.5).mean())
    assert caught >= 0.5, (caught, a)
    assert m.stats["empty_after"] == 0.0


@pytest.mark.slow
def test_bunny_on_a_floor_ism_matches_exact(bunny):
    scene = bunny
    ism = gi.render(scene, vpls=ISM_VPLS, spp=SPP, **OPTS)
    exact = gi.render(scene, vpls=ISM_VPLS, spp=SPP, visibility="exact", **OPTS)
    assert ism.indirect.mean() > 0 and exact.direct.mean() > 0
    st = gi.image_stats(ism.image, exact.image)
    assert np.all(np.abs(st["mean_rel"]) <= 0.05), st
    assert st["block_rms"] <= 0.10, st
    d = gi.image_stats(ism.direct, exact.direct)
    assert np.all(np.abs(d["mean_rel"]) <= 0.01), d
