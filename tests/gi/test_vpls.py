"""Reflective shadow maps and VPLs: solid angles, flux balance, unbiasedness vs photons."""

from __future__ import annotations

import math

import numpy as np

import jaxrtg.gi as gi
import reference.gi as ref
from tests.gi.conftest import ISM_VPLS, MAPS


def test_cube_texel_solid_angles_sum_to_the_sphere():
    for s in (1, 7, 64):
        w = gi.texel_solid_angles(s)
        assert abs(6 * w.sum() - 4 * math.pi) < 1e-9
        assert np.allclose(w, w[::-1]) and np.allclose(w, w.T)


def test_rsm_flux_and_vpls_agree_with_photon_shooting(scene):
    rsm = gi.reflective_shadow_maps(scene, resolution=MAPS)
    total = np.asarray(rsm.flux).reshape(-1, 3).sum(0)
    for coherent in (False, True):
        flux = np.asarray(gi.sample_vpls(rsm, 256, seed=0, coherent=coherent).flux, np.float64)
        # importance by the channel mean: every VPL carries exactly the mean total / n there
        np.testing.assert_allclose(flux.mean(1), total.mean() / 256, rtol=1e-4)
        np.testing.assert_allclose(flux.sum(0), total, rtol=0.03)
    vpls = gi.sample_vpls(rsm, 256, seed=0)
    photons = ref.shoot_vpls(scene, 1 << 15, seed=0)
    np.testing.assert_allclose(photons.flux.sum(0), total, rtol=0.01)
    # the VPLs lie on surfaces lit by the light and face it
    lp = scene.lights[0].position
    assert (np.sum(np.asarray(vpls.normal) * (lp - np.asarray(vpls.position)), axis=1) > 0).all()


def test_vpl_strata_and_seeds(scene):
    rsm = gi.reflective_shadow_maps(scene, resolution=MAPS)
    a, ia = gi.sample_vpls(rsm, ISM_VPLS, seed=0, return_texels=True)
    b, ib = gi.sample_vpls(rsm, ISM_VPLS, seed=0, return_texels=True)
    c = gi.sample_vpls(rsm, ISM_VPLS, seed=1)
    np.testing.assert_array_equal(np.asarray(ia), np.asarray(ib))
    assert not np.array_equal(np.asarray(a.position), np.asarray(c.position))
    # stratified on the flux CDF: texel indices are sorted (one draw per stratum); coherent:
    # on the rows' flux CDF, so rows are sorted
    assert (np.diff(np.asarray(ia)) >= 0).all()
    _, ic = gi.sample_vpls(rsm, ISM_VPLS, seed=0, coherent=True, return_texels=True)
    assert (np.diff(np.asarray(ic) // MAPS) >= 0).all()


def test_vpls_move_a_little_when_the_light_moves_a_little(scene):
    """Same seed, the light 2 mm lower: the VPLs stay near their previous places (the
    renderer's dynamic frames update their cuts instead of cutting afresh). The flat sampling
    (one inverse CDF over the texels in row-major order) fails this: a small change of the flux
    CDF moves its draws along the rows, across the faces."""
    light = scene.lights[0]
    moved = scene.replace(lights=(type(light)(light.position - [0.0, 2.0, 0.0], light.color,
                                              light.intensity),))
    maps = [gi.reflective_shadow_maps(s, resolution=MAPS) for s in (scene, moved)]

    def motion(coherent):
        a, b = (gi.sample_vpls(m, ISM_VPLS, seed=0, coherent=coherent) for m in maps)
        d = np.linalg.norm(np.asarray(b.position) - np.asarray(a.position), axis=1)
        turned = np.sum(np.asarray(a.normal) * np.asarray(b.normal), axis=1) < 0.999
        return np.percentile(d, 90), turned.mean()

    p90, turned = motion(True)
    assert p90 < 15.0 and turned < 0.05, (p90, turned)
    assert motion(False)[0] > 50.0   # (the flat sampling's VPLs jump)
