"""Instant radiosity with exact visibility against Mitsuba's one bounce; the furnace; the clamp."""

from __future__ import annotations

import math

import numpy as np

import jaxrtg.gi as gi
from jaxrtg.scene import Material, PointLight, Scene


def test_ir_exact_matches_mitsuba_one_bounce(frame_exact, mitsuba):
    """Acceptance (~900 VPLs): mean within 1 % per channel, 8x8 block RMS <= 8 %."""
    st = gi.image_stats(frame_exact.indirect, mitsuba["bounce1"])
    assert frame_exact.stats["vpls"] == 900
    assert np.all(np.abs(st["mean_rel"]) <= 0.01), st
    assert st["block_rms"] <= 0.08, st


def test_clamp_costs_at_most_two_percent(scene, frame_exact_few):
    unclamped = gi.render(scene, vpls=frame_exact_few.stats["vpls"], visibility="exact",
                          clamp=0.0, spp=4)
    lost = 1 - frame_exact_few.indirect.mean() / unclamped.indirect.mean()
    assert 0 <= lost <= 0.02, lost


def closed_box(rho: float, intensity: float = 1.0e4) -> Scene:
    """A closed 1 m cube (faces inward, uniform albedo) with a point light inside."""
    c = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                  [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], np.float64) * 1000
    quads = [[0, 1, 2, 3], [4, 7, 6, 5], [0, 4, 5, 1], [3, 2, 6, 7], [0, 3, 7, 4], [1, 5, 6, 2]]
    faces = np.array([[q[0], q[1], q[2]] for q in quads] + [[q[0], q[2], q[3]] for q in quads])
    from jaxrtg.scene import Camera
    cam = Camera.look_at([500, 500, 500], [500, 500, 1000], [0, 1, 0], 90.0, 16, 16, near=1.0,
                         far=5000.0)
    return Scene(c, faces, np.zeros(len(faces), np.int32), (Material(diffuse=(rho,) * 3),),
                 (PointLight((400.0, 550.0, 450.0), intensity=intensity),), camera=cam,
                 name="furnace")


def test_furnace_power_after_one_and_two_bounces():
    """Closed box, albedo rho, light power Phi = 4 pi I: the VPLs carry rho Phi exactly, and
    the second bounce (the VPLs' light gathered over every surface) carries rho^2 Phi, i.e.
    direct + one bounce = rho Phi (1 - rho^2) / (1 - rho) (E (1 - rho^k) / (1 - rho), k = 2)."""
    rho, intensity = 0.5, 1.0e4
    scene = closed_box(rho, intensity)
    phi = 4 * math.pi * intensity
    vpls = gi.sample_vpls(gi.reflective_shadow_maps(scene, resolution=64), 512, seed=1)
    first = np.asarray(vpls.flux).sum(0)
    np.testing.assert_allclose(first, rho * phi, rtol=1e-4)
    s = gi.surfels(scene, 6144, seed=2)
    caster = gi.RayCaster(scene.vertices, scene.faces)
    vis = gi.exact_visibility(caster, vpls, s.position, s.normal)
    # a convex room: every pair that carries light sees itself (up to float-coplanar pairs)
    carries = np.asarray(gi.pair_mask(s.position, s.normal, vpls.position, vpls.normal))
    assert vis[carries].mean() > 0.999
    radiance = np.asarray(gi.gather(s.position, s.normal, s.albedo, vpls, visibility="exact",
                                    data=vis, clamp=1.0))
    second = math.pi * (radiance * s.area[:, None]).sum(0)      # radiosity x area = flux
    np.testing.assert_allclose(second, rho * rho * phi, rtol=0.03)
    total = first + second
    np.testing.assert_allclose(total, rho * phi * (1 - rho**2) / (1 - rho), rtol=0.02)
