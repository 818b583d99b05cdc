"""The committed Mitsuba references and the camera convention, against the rasterizer."""

from __future__ import annotations

import numpy as np

import jaxrtg.gi as gi
from jaxrtg.gi.frame import sample_receivers as _receivers
from jaxrtg.gi.materials import albedo_table
from jaxrtg.raster import gbuffer


def test_references_record_spp_seeds_and_noise(mitsuba):
    meta = mitsuba["meta"]
    assert meta["spp"] >= 4096 and len(meta["seeds"]) == 2
    for key in ("64_direct", "64_bounce1", "128_direct", "128_bounce1"):
        assert key in meta["noise"]
    # the two seeds are independent renders of one image: their noise is what was recorded
    a, b = mitsuba["bounce1_seeds"]
    rec = meta["noise"]["64_bounce1"]["block8_rms_rel"]
    assert abs(gi.block_rms(a, b) / np.sqrt(2) - rec) < 1e-6
    assert rec < 0.01  # one bounce at 64^2 converges to < 1 % block noise
    assert (mitsuba["bounce1"] >= -1e-6).all()  # max_depth 3 minus 2: the same first vertex


def test_camera_convention_rasterizer_and_exact_shadows_match_mitsuba(scene, caster, mitsuba):
    """A direct image from the rasterizer's G-buffer and exact shadow rays matches Mitsuba's
    direct within 0.1 % mean per channel (16 samples per pixel, as the box filter)."""
    g = gbuffer(scene, spp=16)
    x, n, rho = (np.asarray(a) for a in _receivers(g, albedo_table(scene)))
    pos, power = gi.cubemap.light_arrays(scene)
    vis = caster.visible(x, np.broadcast_to(pos[0], x.shape)).astype(np.float32)[None]
    d = np.asarray(gi.direct_radiance(pos.astype(np.float32), power.astype(np.float32), x, n,
                                      rho, vis)).reshape(64, 64, 16, 3).mean(2)
    st = gi.image_stats(d, mitsuba["direct"])
    assert np.all(np.abs(st["mean_rel"]) < 1e-3), st
    # mirrored, the image would be far off: the check can fail
    assert gi.image_stats(d[:, ::-1], mitsuba["direct"])["block_rms"] > 0.1
