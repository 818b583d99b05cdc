"""rasterize(..., out=previous): the previous G-buffer is donated (consumed, its memory holds the
new one), the result equals a fresh call's, and a wrong ``out`` is refused before any work."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxrtg
from jaxrtg.raster import GBuffer, rasterize
from jaxrtg.scene import stack_cameras

from .conftest import PAD, camera

EYES = ([0.3, 0.4, 3.0], [2.5, 0.5, 1.5], [-1.0, 2.0, 2.0])


def _fields(g):
    return [np.asarray(a) for a in (g.tri_id, g.depth, g.bary, g.sample_offsets)]


def _assert_same(g, fresh):
    a, b = _fields(g), _fields(fresh)
    np.testing.assert_array_equal(a[0], b[0])  # ids exactly
    for x, y in zip(a[1:], b[1:]):  # floats of two compiled programs: last bits may differ
        np.testing.assert_allclose(x, y, rtol=1e-6, atol=1e-6)


def test_frame_loop_into_donated_memory_equals_fresh_calls(torus_tri):
    v, f = torus_tri
    g = rasterize(v, f, camera(EYES[0]), spp=4, **PAD)
    for eye in EYES[1:]:
        prev = g
        pointer = prev.tri_id.unsafe_buffer_pointer()
        g = rasterize(v, f, camera(eye), spp=4, out=prev, **PAD)
        assert prev.tri_id.is_deleted() and prev.depth.is_deleted() and prev.bary.is_deleted()
        assert g.tri_id.unsafe_buffer_pointer() == pointer  # the result lives in out's memory
        _assert_same(g, rasterize(v, f, camera(eye), spp=4, **PAD))
        assert (np.asarray(g.tri_id) >= 0).any()


def test_stacked_cameras_donate_too(torus_tri):
    v, f = torus_tri
    cams = stack_cameras([camera(e) for e in EYES[:2]])
    g = rasterize(v, f, cams, spp=4, **PAD)
    again = rasterize(v, f, cams, spp=4, out=g, **PAD)
    assert g.tri_id.is_deleted()
    _assert_same(again, rasterize(v, f, cams, spp=4, **PAD))


def _wrong_outs(g):
    """(case, out, message) of outs that must be refused (each field type is checked, so no two
    fields can be one array: their shapes or dtypes differ)."""
    yield "not a GBuffer", (g.tri_id, g.depth), "out must be a jaxrtg.raster.GBuffer"
    yield "other spp", dataclasses.replace(g, tri_id=jnp.zeros(g.tri_id.shape[:2] + (1,), jnp.int32)), \
        r"out.tri_id is \(24, 32, 1\) int32, but this call returns \(24, 32, 4\) int32"
    yield "other dtype", dataclasses.replace(g, depth=g.depth.astype(jnp.float16)), "out.depth is .* float16"
    yield "numpy field", dataclasses.replace(g, bary=np.asarray(g.bary)), "out.bary must be a concrete jax.Array"
    yield "batch mismatch", GBuffer(g.tri_id[None], g.depth[None], g.bary[None], g.sample_offsets), \
        r"out.tri_id is \(1, 24, 32, 4\)"


@pytest.mark.parametrize("case", ["not a GBuffer", "other spp", "other dtype", "numpy field", "batch mismatch"])
def test_wrong_out_is_refused_before_any_work(torus_tri, case):
    v, f = torus_tri
    g = rasterize(v, f, camera(EYES[0]), spp=4, **PAD)
    out, message = next((o, m) for name, o, m in _wrong_outs(g) if name == case)
    with pytest.raises(jaxrtg.InputError, match=message):
        rasterize(v, f, camera(EYES[1]), spp=4, out=out, **PAD)
    assert not g.tri_id.is_deleted()  # nothing was donated


def test_a_consumed_out_is_refused(torus_tri):
    v, f = torus_tri
    g = rasterize(v, f, camera(EYES[0]), spp=1, **PAD)
    rasterize(v, f, camera(EYES[1]), spp=1, out=g, **PAD)
    with pytest.raises(jaxrtg.InputError, match="out.tri_id has been deleted"):
        rasterize(v, f, camera(EYES[1]), spp=1, out=g, **PAD)


def test_traced_out_is_refused(torus_tri):
    """A traced out cannot be donated (and rasterize plans on the host: no jit around it)."""
    v, f = torus_tri
    g, cam = rasterize(v, f, camera(EYES[0]), spp=1, **PAD), camera(EYES[1])
    with pytest.raises(jaxrtg.InputError, match="out.tri_id must be a concrete jax.Array"):
        jax.jit(lambda out: rasterize(v, f, cam, spp=1, out=out, **PAD))(g)
    assert not g.tri_id.is_deleted()
