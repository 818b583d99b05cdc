"""Shared GI fixtures: the 64^2 GI Cornell box, its committed Mitsuba references, and the
frames the comparisons share (one render each per session: compile time dominates).

Compiles are most of the tests' time, so every pipeline test uses the shapes below (one
receiver count, two VPL counts, one surfel count, one ISM resolution, one cube-map
resolution for shadow maps and RSMs alike), and :func:`ism_inputs` builds surfels, tree and
VPLs exactly as ``Renderer.frame`` does, so its cut is the frames' cut (one compile)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import jaxrtg.gi as gi
from jaxrtg.image import read

REFS = Path(__file__).resolve().parents[2] / "benchmarks" / "references" / "gi"
SIZE = 64
VPLS = 900
SPP = 4           # the box filter's edges: a centre sample alone is 0.5 % off the mean
ISM_VPLS = 128    # ISM vs exact on the same VPLs (the cut of 900 VPLs is the benchmark's)
SURFELS = 1 << 16   # the ISM agreement test needs them: 94.98 % of shadow tests agree at 2^14
R = 32            # ISM resolution
MAPS = 128        # cube shadow maps and RSMs, texels per face (the Mitsuba checks pass at 128)
#: the Renderer options every ISM frame of the tests shares
OPTS = dict(surfels=SURFELS, ism_resolution=R, shadow_resolution=MAPS, rsm_resolution=MAPS)


@pytest.fixture(scope="session")
def scene():
    return gi.gi_cornell_box(width=SIZE, height=SIZE)


@pytest.fixture(scope="session")
def caster(scene):
    return gi.RayCaster(scene.vertices, scene.faces)


@pytest.fixture(scope="session")
def mitsuba():
    """The committed Mitsuba 3 references at 64^2: direct and bounce1, the mean of both seeds,
    and their metadata (spp, seeds, noise)."""
    meta = json.loads((REFS / "references.json").read_text())
    out = {"meta": meta}
    for kind in ("direct", "bounce1"):
        imgs = [read(REFS / f"cornell_{SIZE}_{kind}_seed{s}.exr") for s in meta["seeds"]]
        out[kind] = np.mean(imgs, axis=0)
        out[kind + "_seeds"] = imgs
    return out


@pytest.fixture(scope="session")
def frame_exact(scene):
    return gi.render(scene, vpls=VPLS, visibility="exact", spp=SPP, **OPTS)


@pytest.fixture(scope="session")
def frame_exact_few(scene):
    return gi.render(scene, vpls=ISM_VPLS, visibility="exact", spp=SPP, **OPTS)


@pytest.fixture(scope="session")
def frame_ism(scene):
    return gi.render(scene, vpls=ISM_VPLS, visibility="ism", spp=SPP, **OPTS)


@pytest.fixture(scope="session")
def ism_inputs(scene, caster):
    """The frames' surfels, tree and VPLs (as ``Renderer(**OPTS).frame`` makes them, seed 0),
    2048 receiver surfels, their exact visibility (N, M) and the pairs that carry light."""
    s = gi.surfels(scene, SURFELS, seed=0)
    tree = gi.surfel_tree(s)
    vpls = gi.sample_vpls(gi.reflective_shadow_maps(scene, resolution=MAPS), ISM_VPLS, seed=0)
    rec = gi.surfels(scene, 2048, seed=5)
    exact = gi.exact_visibility(caster, vpls, rec.position, rec.normal)
    mask = np.asarray(gi.pair_mask(rec.position, rec.normal, vpls.position, vpls.normal))
    return tree, vpls, rec, exact, mask
