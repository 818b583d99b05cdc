"""Dynamic frames: the Renderer's updated cuts give the same ISMs as fresh cuts; where the VPLs
jump it cuts afresh."""

from __future__ import annotations

import numpy as np
import pytest

import jaxrtg
import jaxrtg.gi as gi


from tests.gi.conftest import ISM_VPLS, OPTS, SPP

#: the shapes of the session's ISM frame (conftest): its first frame's programs are shared
SMALL = dict(vpls=ISM_VPLS, spp=SPP, **OPTS)


@pytest.fixture(scope="module")
def small(scene):
    return scene


def _moved_light(scene, dy):
    light = scene.lights[0]
    return scene.replace(lights=(type(light)(light.position + [0.0, dy, 0.0], light.color,
                                             light.intensity),))


def test_frames_with_update_equal_fresh_frames(small):
    r = gi.Renderer(**SMALL)
    res0, state = r.frame(small)
    assert not res0.stats["cut_update"]
    # the light moves
    s1 = _moved_light(small, -2.0)
    res1, state = r.frame(s1, state=state)
    assert res1.stats["cut_update"]
    fresh1, _ = r.frame(s1)
    np.testing.assert_allclose(res1.image, fresh1.image, rtol=1e-5, atol=1e-7)
    # the short block moves (faces 20..29 in the GI box), the tree is refitted
    v = s1.vertices.copy()
    block = np.unique(s1.faces[20:30])
    v[block] += [3.0, 0.0, 2.0]
    s2 = s1.replace(vertices=v)
    res2, state = r.frame(s2, state=state)
    assert res2.stats["cut_update"] and "refit" in res2.stats["ms"]
    fresh2, _ = r.frame(s2)
    # surfels moved with their faces vs sampled anew: the same point set only up to rounding
    np.testing.assert_allclose(res2.direct, fresh2.direct, rtol=1e-5, atol=1e-7)
    assert gi.image_stats(res2.indirect, fresh2.indirect)["block_rms"] < 0.02
    # the light jumps (15 cm): the VPLs jump, the renderer takes a fresh cut (over the
    # previous cut's buffers) instead of an update, and the frame equals a fresh frame
    s3 = _moved_light(s2, -150.0)
    res3, state = r.frame(s3, state=state)
    assert not res3.stats["cut_update"]
    fresh3, _ = r.frame(s3, state=gi.FrameState(state.vertices, state.faces, state.surfels,
                                                 state.tree, None))
    np.testing.assert_allclose(res3.image, fresh3.image, rtol=1e-5, atol=1e-7)
    # and a small move again: an update
    res4, state = r.frame(_moved_light(s3, -2.0), state=state)
    assert res4.stats["cut_update"]


def test_state_of_another_topology_is_refused(small):
    # (refused before any work: a state of the full faces, no frame needed to make it)
    r = gi.Renderer(**SMALL)
    state = gi.FrameState(small.vertices, small.faces, None, None, None)
    other = small.replace(faces=small.faces[:-2], face_material=small.face_material[:-2])
    with pytest.raises(jaxrtg.InputError, match="same faces"):
        r.frame(other, state=state)


def test_interleaved_sampling_keeps_the_mean(small, frame_ism):
    """2 x 2 interleaving: each pixel gathers a quarter of the VPLs (weighted 4), then the
    geometry-aware blur; the image mean stays (the estimate is unbiased), the work drops.
    (``frame_ism``: the session's frame of the same options, without interleaving.)"""
    full = frame_ism
    inter, _ = gi.Renderer(interleave=2, coherent_vpls=False, **SMALL).frame(small)
    st = gi.image_stats(inter.indirect, full.indirect)
    assert np.all(np.abs(st["mean_rel"]) <= 0.05), st
    assert not np.allclose(inter.indirect, full.indirect)


def test_geometry_blur_keeps_edges():
    v = np.zeros((4, 4, 1, 1), np.float32)
    v[:, 2:] = 1.0
    n = np.zeros((4, 4, 1, 3), np.float32)
    n[:, :2, :, 2] = 1.0              # two planes meeting at x = 2
    n[:, 2:, :, 0] = 1.0
    out = np.asarray(gi.geometry_blur(v, n, np.ones((4, 4, 1), np.float32), radius=1))
    np.testing.assert_array_equal(out, v)      # no value crosses the crease
    flat = np.asarray(gi.geometry_blur(v, np.broadcast_to([0, 0, 1.0], n.shape).astype(np.float32),
                                       np.ones((4, 4, 1), np.float32), radius=1))
    assert 0 < flat[0, 1, 0, 0] < 1            # on one plane it blurs
