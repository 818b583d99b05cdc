"""FXAA: JAX == per-pixel NumPy reference, and properties that hold for any correct FXAA."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from hypothesis import given
from hypothesis import strategies as st

import reference.aa as ref
from jaxrtg.aa import fxaa
from tests.helpers import assert_close

SHAPE = (9, 12, 3)


@given(st.integers(0, 2**31 - 1), st.sampled_from([0.0, 0.75]))
def test_matches_reference(seed, subpix):
    x = np.random.default_rng(seed).random(SHAPE).astype(np.float32)
    out = np.asarray(fxaa(jnp.asarray(x), subpix=subpix))
    assert_close(out, ref.fxaa(x.astype(np.float64), subpix=subpix), atol=1e-5, rtol=1e-5, name="fxaa")


def test_constant_and_low_contrast_images_are_unchanged():
    x = np.full(SHAPE, 0.3, np.float32)
    np.testing.assert_array_equal(np.asarray(fxaa(jnp.asarray(x))), x)
    x = x + 0.001 * np.random.default_rng(0).random(SHAPE).astype(np.float32)  # below the threshold
    np.testing.assert_array_equal(np.asarray(fxaa(jnp.asarray(x))), x)


@given(st.integers(0, 2**31 - 1))
def test_output_stays_within_the_neighbourhood(seed):
    # Every output is a bilinear tap at most one pixel away: inside the 3x3 neighbourhood's range.
    x = np.random.default_rng(seed).random(SHAPE).astype(np.float32)
    out = np.asarray(fxaa(jnp.asarray(x)))
    pad = np.pad(x, ((1, 1), (1, 1), (0, 0)), mode="edge")
    win = np.stack([pad[dy:dy + SHAPE[0], dx:dx + SHAPE[1]] for dy in range(3) for dx in range(3)])
    assert np.all(out >= win.min(axis=0) - 1e-6) and np.all(out <= win.max(axis=0) + 1e-6)


def test_reduces_aliasing_of_a_slanted_edge():
    # A half-plane edge at a shallow slope: 1-sample rendering vs exact area coverage (256 spp).
    h, w = 24, 32

    def render(n):
        o = (np.arange(n) + 0.5) / n
        yy, xx = np.mgrid[0:h, 0:w]
        px = xx[..., None, None] + o[None, None, None, :]
        py = yy[..., None, None] + o[None, None, :, None]
        inside = py > 0.23 * px + 6.3
        return np.repeat(inside.mean(axis=(2, 3))[..., None], 3, axis=2).astype(np.float32)

    aliased, truth = render(1), render(16)
    out = np.asarray(fxaa(jnp.asarray(aliased)))
    err_before = np.mean((aliased - truth) ** 2)
    err_after = np.mean((out - truth) ** 2)
    assert err_after < 0.5 * err_before, (err_before, err_after)
