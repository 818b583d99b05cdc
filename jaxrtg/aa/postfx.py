"""FXAA 3.11 ("quality" variant, Lottes 2011) as a jit-able post-process.

Per pixel: local luma contrast over the 4-neighbourhood decides whether the pixel is on an edge
(``range >= max(edge_threshold_min, edge_threshold * luma_max)``); the 3×3 neighbourhood picks the
edge orientation; the pixel pair across the edge is searched along the edge in both directions
(fixed step schedule, bilinear luma taps between the two rows) until the luma leaves the pair's
mean by a quarter of the gradient; the pixel is re-sampled bilinearly, shifted towards the edge by
``0.5 - distance / span`` when the nearer end has the right sign, or by the sub-pixel aliasing
term ``subpix * ((3 - 2c) c²)²`` (c: the 3×3 low-pass contrast over the range) when that is
larger. Same constants as the reference shader.

Luma is computed on display-encoded values (``sqrt`` of the clamped Rec. 601 luma of the linear
input, the usual stand-in for gamma 2); the re-sampling blends the linear colours.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

#: Relative margin under which the edge orientation test counts as a tie.
TIE = 1e-4
# FXAA_QUALITY__PRESET 39 step schedule (12 steps along the edge in each direction).
_STEPS = (1.0, 1.0, 1.0, 1.0, 1.0, 1.5, 2.0, 2.0, 2.0, 2.0, 4.0, 8.0)


def luma(rgb: jax.Array) -> jax.Array:
    """(H, W, 3) linear RGB -> (H, W) perceptual luma in [0, 1]."""
    y = rgb[..., 0] * 0.299 + rgb[..., 1] * 0.587 + rgb[..., 2] * 0.114
    return jnp.sqrt(jnp.clip(y, 0.0, 1.0))


def _bilinear(img, x, y):
    """Bilinear taps of img (H, W[, C]) at continuous pixel coordinates (centres at i + 0.5), clamped."""
    h, w = img.shape[:2]
    fx, fy = x - 0.5, y - 0.5
    x0, y0 = jnp.floor(fx), jnp.floor(fy)
    ax, ay = fx - x0, fy - y0
    x0i = jnp.clip(x0.astype(jnp.int32), 0, w - 1)
    x1i = jnp.clip(x0.astype(jnp.int32) + 1, 0, w - 1)
    y0i = jnp.clip(y0.astype(jnp.int32), 0, h - 1)
    y1i = jnp.clip(y0.astype(jnp.int32) + 1, 0, h - 1)
    if img.ndim == 3:
        ax, ay = ax[..., None], ay[..., None]
    top = img[y0i, x0i] * (1 - ax) + img[y0i, x1i] * ax
    bot = img[y1i, x0i] * (1 - ax) + img[y1i, x1i] * ax
    return top * (1 - ay) + bot * ay


@jax.jit
def fxaa(rgb, *, edge_threshold=0.166, edge_threshold_min=0.0833, subpix=0.75):
    """Apply FXAA to a (H, W, 3) float image; returns (H, W, 3) in the input's dtype.

    Args:
        rgb: (H, W, 3) linear colours.
        edge_threshold: minimum local contrast relative to the brightest neighbour (0.166 default,
            0.125 high quality).
        edge_threshold_min: absolute contrast below which dark pixels are left alone (0.0833).
        subpix: amount of sub-pixel aliasing removal in [0, 1] (0.75 default).

    Example:
        >>> img = jnp.full((8, 8, 3), 0.5)
        >>> bool(jnp.all(fxaa(img) == img))   # no contrast, nothing to do
        True
    """
    h, w = rgb.shape[:2]
    lum = luma(rgb)
    pad = jnp.pad(lum, 1, mode="edge")
    at = lambda dy, dx: pad[1 + dy:1 + dy + h, 1 + dx:1 + dx + w]  # noqa: E731
    m, n, s, e, wst = at(0, 0), at(-1, 0), at(1, 0), at(0, 1), at(0, -1)
    nw, ne, sw, se = at(-1, -1), at(-1, 1), at(1, -1), at(1, 1)
    rmax = jnp.maximum(jnp.maximum(jnp.maximum(n, s), jnp.maximum(e, wst)), m)
    rmin = jnp.minimum(jnp.minimum(jnp.minimum(n, s), jnp.minimum(e, wst)), m)
    rng = rmax - rmin
    early = rng < jnp.maximum(edge_threshold_min, rmax * edge_threshold)

    edge_h = (jnp.abs(-2 * wst + nw + sw) + jnp.abs(-2 * m + n + s) * 2 + jnp.abs(-2 * e + ne + se))
    edge_v = (jnp.abs(-2 * s + sw + se) + jnp.abs(-2 * m + wst + e) * 2 + jnp.abs(-2 * n + nw + ne))
    # The edge runs along x (search in x, step across in y). The two sums are exactly equal for
    # whole sign patterns of the second differences, so ties are common: give them to "horizontal"
    # with a relative margin that float rounding cannot cross.
    horz = edge_h >= edge_v * (1.0 - TIE)
    subpix_a = (n + s + e + wst) * 2 + (nw + sw + ne + se)
    subpix_b = subpix_a / 12.0 - m
    l_n = jnp.where(horz, n, wst)
    l_s = jnp.where(horz, s, e)
    grad_n, grad_s = l_n - m, l_s - m
    pair_n = jnp.abs(grad_n) >= jnp.abs(grad_s)
    gradient = jnp.maximum(jnp.abs(grad_n), jnp.abs(grad_s))
    sign = jnp.where(pair_n, -1.0, 1.0)  # towards the neighbour with the larger gradient
    subpix_c = jnp.clip(jnp.abs(subpix_b) / jnp.maximum(rng, 1e-30), 0.0, 1.0)
    l_pair = jnp.where(pair_n, l_n + m, l_s + m)

    yy, xx = jnp.mgrid[0:h, 0:w]
    px, py = xx.astype(rgb.dtype) + 0.5, yy.astype(rgb.dtype) + 0.5
    bx = jnp.where(horz, px, px + sign * 0.5)
    by = jnp.where(horz, py + sign * 0.5, py)
    ox = jnp.where(horz, 1.0, 0.0)
    oy = 1.0 - ox
    scaled = gradient * 0.25
    mm = m - l_pair * 0.5
    mm_neg = mm < 0

    # Walk both ways along the edge until the pair's luma departs from its mean.
    nx, ny = bx - ox * _STEPS[0], by - oy * _STEPS[0]
    qx, qy = bx + ox * _STEPS[0], by + oy * _STEPS[0]
    end_n = _bilinear(lum, nx, ny) - l_pair * 0.5
    end_p = _bilinear(lum, qx, qy) - l_pair * 0.5
    done_n = jnp.abs(end_n) >= scaled
    done_p = jnp.abs(end_p) >= scaled
    def walk(state, step):
        nx, ny, qx, qy, end_n, end_p, done_n, done_p = state
        nx = jnp.where(done_n, nx, nx - ox * step)
        ny = jnp.where(done_n, ny, ny - oy * step)
        qx = jnp.where(done_p, qx, qx + ox * step)
        qy = jnp.where(done_p, qy, qy + oy * step)
        end_n = jnp.where(done_n, end_n, _bilinear(lum, nx, ny) - l_pair * 0.5)
        end_p = jnp.where(done_p, end_p, _bilinear(lum, qx, qy) - l_pair * 0.5)
        done_n = done_n | (jnp.abs(end_n) >= scaled)
        done_p = done_p | (jnp.abs(end_p) >= scaled)
        return (nx, ny, qx, qy, end_n, end_p, done_n, done_p), None

    # A scan, not an unrolled loop: same arithmetic, a fraction of the compile time.
    state = (nx, ny, qx, qy, end_n, end_p, done_n, done_p)
    state, _ = jax.lax.scan(walk, state, jnp.asarray(_STEPS[1:], rgb.dtype))
    nx, ny, qx, qy, end_n, end_p, done_n, done_p = state

    dst_n = jnp.where(horz, px - nx, py - ny)
    dst_p = jnp.where(horz, qx - px, qy - py)
    good_n = (end_n < 0) != mm_neg
    good_p = (end_p < 0) != mm_neg
    span = dst_p + dst_n
    towards_n = dst_n < dst_p
    dst = jnp.minimum(dst_n, dst_p)
    good = jnp.where(towards_n, good_n, good_p)
    offset = jnp.where(good, -dst / jnp.maximum(span, 1e-30) + 0.5, 0.0)
    subpix_f = (-2.0 * subpix_c + 3.0) * subpix_c * subpix_c
    offset = jnp.maximum(offset, subpix_f * subpix_f * subpix)
    fx = jnp.where(horz, px, px + offset * sign)
    fy = jnp.where(horz, py + offset * sign, py)
    out = _bilinear(rgb, fx, fy)
    return jnp.where(early[..., None], rgb, out).astype(rgb.dtype)
