"""Shared GI fixtures: the 64^2 GI Cornell box, its committed Mitsuba references, and the
frames the comparisons share (one render each per session: compile time dominates)."""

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
SURFELS = 1 << 14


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
    return gi.render(scene, vpls=VPLS, visibility="exact", spp=SPP)


@pytest.fixture(scope="session")
def frame_exact_few(scene):
    return gi.render(scene, vpls=ISM_VPLS, visibility="exact", spp=SPP)


@pytest.fixture(scope="session")
def frame_ism(scene):
    return gi.render(scene, vpls=ISM_VPLS, visibility="ism", spp=SPP, surfels=SURFELS)
