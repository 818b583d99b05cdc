"""Direct light: cube shadow maps vs exact shadow rays and vs Mitsuba."""

from __future__ import annotations

import numpy as np
import jax.numpy as jnp

import jaxrtg.gi as gi
import reference.gi as ref


def test_shadow_maps_agree_with_exact_visibility_on_surfels(scene, caster):
    s = gi.surfels(scene, 8192, seed=3)
    maps = gi.shadow_maps(scene, resolution=512)
    vis = np.asarray(gi.cube_visibility(maps, jnp.asarray(s.position), jnp.asarray(s.normal)))[0]
    pos = scene.lights[0].position
    exact = caster.visible(s.position, np.broadcast_to(pos, s.position.shape))
    facing = np.sum(s.normal * (pos - s.position), axis=1) > 0
    assert (vis[facing] == exact[facing]).mean() >= 0.995


def test_direct_radiance_matches_the_numpy_twin(scene, caster):
    s = gi.surfels(scene, 2048, seed=4)
    pos, power = gi.cubemap.light_arrays(scene)
    vis = caster.visible(s.position, np.broadcast_to(pos[0], s.position.shape))
    ours = np.asarray(gi.direct_radiance(pos, power, s.position, s.normal, s.albedo,
                                         vis[None].astype(np.float32)))
    theirs = ref.direct(scene, s.position.astype(np.float64), s.normal.astype(np.float64),
                        s.albedo.astype(np.float64), caster)
    np.testing.assert_allclose(ours, theirs, rtol=2e-4, atol=1e-6)


def test_shadow_map_direct_matches_mitsuba(frame_ism, mitsuba):
    """Acceptance: mean within 0.5 % per channel, 8x8 block RMS <= 3 %."""
    st = gi.image_stats(frame_ism.direct, mitsuba["direct"])
    assert np.all(np.abs(st["mean_rel"]) <= 0.005), st
    assert st["block_rms"] <= 0.03, st
