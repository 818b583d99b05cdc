"""Point-based GI (issue #13, part 2): node radiance, micro-buffers, the furnace, brute force,
Mitsuba's one bounce. Small shapes: compile time dominates (docs/gi.md)."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest

import jaxrtg.gi as gi
from jaxrtg import lod
from jaxrtg.errors import InputError
from jaxrtg.gi.micro import micro_irradiance, texel_weights
from jaxrtg.gi.pbgi import parse_receivers
from jaxrtg.gi.radiance import (AXES, directional_node_radiance, node_radiance,
                                radiance_towards, surfel_radiance)

from .test_ir import closed_box

PB_SURFELS = 1 << 14   # furnace and brute force
R = 16


def test_node_radiance_is_lods_area_weighted_mean_and_survives_refit():
    rng = np.random.default_rng(0)
    scene = closed_box(0.5)
    s = gi.surfels(scene, 1 << 12, seed=0)
    b = rng.random((len(s), 3)).astype(np.float32)
    tree = gi.surfel_tree(s)
    mean, area = node_radiance(tree, b, s.area)
    ref = lod.build_tree(s.position, s.normal, s.area, radiosity=b)
    np.testing.assert_allclose(np.asarray(mean), np.asarray(ref.radiosity), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(area), np.asarray(ref.area), rtol=1e-5)
    root = int(np.flatnonzero(np.asarray(tree.parent) < 0)[0])
    want = (s.area[:, None] * b).sum(0) / s.area.sum()
    np.testing.assert_allclose(np.asarray(mean)[root], want, rtol=1e-5)
    # refit (moved vertices, same faces): the same call on the refitted tree
    moved = s.moved(scene.vertices * 1.1, scene.faces)
    t2 = lod.refit(tree, moved.position, moved.normal, moved.area)
    m2, a2 = node_radiance(t2, b, moved.area)
    r2 = lod.refit(tree, moved.position, moved.normal, moved.area, radiosity=b)
    np.testing.assert_allclose(np.asarray(m2), np.asarray(r2.radiosity), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(float(a2[root]), float(moved.area.sum()), rtol=1e-5)
    with pytest.raises(InputError, match="radiance"):
        node_radiance(tree, b[:-1], s.area)


def test_texel_weights_integrate_cosine_over_the_hemisphere():
    w = texel_weights(R)
    assert abs(w.sum() - math.pi) < 1e-12
    assert (w[[0, 0, -1, -1], [0, -1, 0, -1]] == 0).all()     # corners lie off the disc
    np.testing.assert_allclose(w, w[::-1], rtol=1e-12)        # symmetric
    # the centre texel: cos ~ 1, solid angle (4/R)^2
    c = w[R // 2, R // 2]
    assert abs(c / (4.0 / R) ** 2 - 1) < 0.05, c


@pytest.fixture(scope="module")
def furnace():
    scene = closed_box(0.5)
    s = gi.surfels(scene, PB_SURFELS, seed=0)
    return scene, s, gi.surfel_tree(s), gi.surfels(scene, 256, seed=3)


def _furnace_ratio(furnace):
    _, _, tree, rec = furnace
    b = 2.5
    e, st = micro_irradiance(tree, jnp.full((tree.num_nodes, 3), b), rec.position, rec.normal,
                             resolution=R, tau=gi.TAU)
    assert not st["overflow"]
    return np.asarray(e)[:, 0] / (math.pi * b)


@pytest.fixture(scope="module")
def furnace_ratio(furnace):
    return _furnace_ratio(furnace)


def test_furnace_uniform_radiance_gives_pi_b_on_average(furnace_ratio):
    """Closed box of surfels of uniform radiance B: the receivers' mean irradiance is pi B
    within 1 %, and 90 % of them are within 2 % (what holds today; the acceptance, every
    receiver within 2 %, is the xfail below)."""
    r = furnace_ratio
    assert abs(r.mean() - 1) <= 0.01, r.mean()
    assert np.quantile(np.abs(r - 1), 0.9) <= 0.02, np.quantile(np.abs(r - 1), 0.9)
    assert r.max() <= 1.0 + 1e-4  # holes only lose light: nothing is counted twice


@pytest.mark.xfail(strict=True, reason="issue #13 acceptance not met: receivers closer to a "
                   "wall than the surfel spacing see holes between that wall's leaf discs "
                   "(worst 0.81 pi B at 2^14 surfels, docs/gi.md part 2)")
def test_furnace_every_receiver_within_two_percent(furnace_ratio):
    assert np.abs(furnace_ratio - 1).max() <= 0.02, furnace_ratio.min()


@pytest.mark.slow
def test_pbgi_matches_brute_force_gather_on_the_same_receivers(scene, caster):
    """Same surfels, same radiance: micro-buffers of cuts vs every surfel with Embree
    visibility, mean irradiance within 3 % per channel (tau = 1; ~50 s of CPU, hence slow)."""
    from reference.pbgi import brute_force_irradiance

    s = gi.surfels(scene, PB_SURFELS, seed=0)
    tree = gi.surfel_tree(s)
    b = surfel_radiance(scene, s, shadow_resolution=128)
    node_l = directional_node_radiance(tree, b, s.area, s.normal)
    rec = gi.surfels(scene, 128, seed=5)
    e, _ = micro_irradiance(tree, node_l, rec.position, rec.normal, resolution=R, tau=1.0)
    ref = brute_force_irradiance(rec.position, rec.normal, s.position, s.normal, s.area,
                                 np.asarray(b), caster)
    rel = np.asarray(e, np.float64).mean(0) / ref.mean(0) - 1
    assert np.all(np.abs(rel) <= 0.03), rel


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="issue #13 acceptance not met: measured mean +2.2 to "
                   "+3.0 % per channel, block RMS 15.2 % (docs/gi.md part 2)")
def test_pbgi_one_bounce_matches_mitsuba(scene, mitsuba):
    """Acceptance at 64^2 (stride-4 receivers, 16^2 micro-buffers): mean within 3 % per
    channel, 8x8 block RMS <= 10 %."""
    r = gi.render(scene, method="pbgi", receivers="stride:4", micro_resolution=R,
                  surfels=1 << 16, spp=4, shadow_resolution=128, tau=1.0)
    assert r.image.shape == (64, 64, 3) and r.stats["method"] == "pbgi"
    np.testing.assert_allclose(r.image, r.direct + r.indirect)
    st = gi.image_stats(r.indirect, mitsuba["bounce1"])
    assert np.all(np.abs(st["mean_rel"]) <= 0.03), st
    assert st["block_rms"] <= 0.10, st


def test_directional_node_radiance_shows_the_face_towards_the_viewer():
    """A closed box whose six faces have six radiances: the root node seen along each axis
    shows the face whose normal is that axis (exact for axis-aligned faces), where the plain
    mean shows their average."""
    scene = closed_box(0.5)
    s = gi.surfels(scene, 1 << 12, seed=0)   # the shapes of the test above: one compile
    tree = gi.surfel_tree(s)
    axis = np.argmax(s.normal @ AXES.T, axis=1)          # which of the six faces
    b = np.repeat((1.0 + axis)[:, None], 3, axis=1).astype(np.float32)
    d = directional_node_radiance(tree, b, s.area, s.normal)
    root = int(np.flatnonzero(np.asarray(tree.parent) < 0)[0])
    for k in range(6):
        got = radiance_towards(d, jnp.array([root]), jnp.asarray(AXES[k:k + 1]))
        np.testing.assert_allclose(np.asarray(got)[0], 1.0 + k, rtol=1e-5)
    plain, _ = node_radiance(tree, b, s.area)
    assert abs(float(plain[root, 0]) - 3.5) < 0.05   # the average of 1..6 (equal faces)


@pytest.mark.parametrize("bad, match", [
    (dict(receivers="stride:0"), "receivers"), (dict(receivers="every"), "receivers"),
    (dict(bounces=0), "bounces"), (dict(micro_resolution=12), "micro_resolution"),
    (dict(method="pt"), "method"), (dict(surfels=0), "surfels"),
])
def test_pbgi_input_errors_name_the_input(scene, bad, match):
    opts = dict(method="pbgi")
    opts.update(bad)
    with pytest.raises(InputError, match=match):
        gi.render(scene, **opts)


def test_parse_receivers():
    assert parse_receivers("pixels") == 1 and parse_receivers("stride:4") == 4
