"""Mip-mapped texture lookups: nearest, bilinear, trilinear and multi-probe anisotropic filtering.

Conventions (shared with ``reference/aa_shade.py`` and checked against OpenImageIO):

- A texture is (H, W, C) float32, row 0 at the top. ``uv`` follows OBJ (v up); it maps to
  OpenImageIO's ``(s, t) = (u, 1 - v)``, t = 0 being the top row, texel (x, y) centred at
  ``((x + 0.5) / W, (y + 0.5) / H)``.
- ``duv_dx`` / ``duv_dy`` are the uv changes per screen pixel (one pixel step in x / in y), so the
  pixel's footprint in texture space is the parallelogram ``uv + a * duv_dx + b * duv_dy`` for
  ``a, b`` in [-1/2, 1/2].
- The pyramid halves each axis with ``max(1, n // 2)`` (OpenGL's rounding) down to 1×1. Each coarser
  texel is the exact area average of the finer texels it covers: for odd sizes a texel covers
  ``n / (n // 2)`` finer texels with fractional weights at its ends, so every level keeps the mean
  of the texture (see :func:`box_downsample`). Level ``l`` stands for a footprint of ``2**l``
  level-0 texels; for non-power-of-two sizes that is the usual approximation.
- Levels are packed into one flat ``(sum h_l * w_l, C)`` texel array with static per-level widths,
  heights and offsets, so one gather serves lookups at any (traced) level.

Filters:

- ``nearest``: the level-0 texel containing (s, t). ``bilinear``: level 0, four taps.
- ``trilinear`` (OpenGL rule): ``rho = max(|J dx|, |J dy|)`` with J the Jacobian in level-0 texels,
  ``lod = log2(rho)`` clamped to [0, levels - 1], bilinear at ``floor(lod)`` and ``floor(lod) + 1``
  blended by the fraction.
- ``aniso`` (multi-probe rule, EXT_texture_filter_anisotropic style with the exact ellipse): the
  footprint ellipse ``J J^T`` has semi-axes' full lengths ``major >= minor`` (singular values of J)
  and major direction e. ``N = min(ceil(major / minor), max_aniso)`` trilinear probes at
  ``lod = log2(max(minor, major / N))`` are spaced evenly over the major axis, at offsets
  ``((i + 0.5) / N - 0.5) * major * e`` (the pixel's extent along e), and averaged with equal
  weights. Every lookup evaluates ``max_aniso`` probes (a fixed-count loop) and masks the unused
  ones, as SIMD hardware would.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.errors import InputError

MODES = ("nearest", "bilinear", "trilinear", "aniso")
WRAPS = ("periodic", "clamp")


def box_downsample_matrix(n: int) -> np.ndarray:
    """(max(1, n // 2), n) float64 area weights of the 1-D box filter from n to n // 2 texels.

    Output texel j covers the input interval ``[j r, (j + 1) r)`` with ``r = n / m``; each input
    texel contributes the length of its overlap divided by r, so every row sums to 1 and every
    column to ``m / n`` (the mean is preserved).
    """
    m = max(1, n // 2)
    r = n / m
    lo = np.arange(m)[:, None] * r
    hi = lo + r
    x = np.arange(n)[None, :]
    overlap = np.clip(np.minimum(hi, x + 1) - np.maximum(lo, x), 0.0, None)
    return overlap / r


def box_downsample(level: np.ndarray) -> np.ndarray:
    """One pyramid step of an (h, w, C) array: (max(1, h // 2), max(1, w // 2), C) area averages."""
    h, w = level.shape[:2]
    a = level.astype(np.float64)
    if h % 2 == 0 and w % 2 == 0:  # the common case: plain 2×2 means
        return a.reshape(h // 2, 2, w // 2, 2, -1).mean(axis=(1, 3))
    return np.einsum("ih,hwc,jw->ijc", box_downsample_matrix(h), a, box_downsample_matrix(w))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class MipMap:
    """A box-filtered mip pyramid packed for jit-able lookups.

    Attributes:
        texels: (T, C) float32, the levels' texels row-major one after another (level 0 first).
        widths, heights, offsets: static tuples, one entry per level: level l is
            ``texels[offsets[l]: offsets[l] + heights[l] * widths[l]].reshape(heights[l], widths[l], C)``.

    Example:
        >>> mip = build_mipmap(np.ones((5, 3, 3), np.float32))
        >>> mip.num_levels, mip.widths, mip.heights
        (3, (3, 1, 1), (5, 2, 1))
    """

    texels: jax.Array
    widths: tuple = dataclasses.field(metadata=dict(static=True))
    heights: tuple = dataclasses.field(metadata=dict(static=True))
    offsets: tuple = dataclasses.field(metadata=dict(static=True))

    @property
    def num_levels(self) -> int:
        return len(self.widths)

    @property
    def channels(self) -> int:
        return int(self.texels.shape[-1])

    def level(self, l: int) -> np.ndarray:
        """Level l as an (h, w, C) NumPy array (host side; for tests and references)."""
        h, w, o = self.heights[l], self.widths[l], self.offsets[l]
        return np.asarray(self.texels[o:o + h * w]).reshape(h, w, -1)

    def levels(self) -> list[np.ndarray]:
        """All levels as NumPy arrays, finest first (what ``reference.aa_shade.sample`` takes)."""
        return [self.level(l) for l in range(self.num_levels)]


def build_mipmap(texture) -> MipMap:
    """Build the box-filtered pyramid of a texture on the host.

    Args:
        texture: (H, W, C) or (H, W) array of finite linear values, row 0 at the top.

    Returns:
        :class:`MipMap` with ``1 + floor(log2(max(H, W)))`` levels, the last one 1×1.

    Raises:
        InputError: wrong rank, empty, or non-finite texels.

    Example:
        >>> mip = build_mipmap(np.random.rand(64, 64, 3).astype(np.float32))
        >>> mip.num_levels
        7
    """
    t = np.asarray(texture)
    if t.ndim == 2:
        t = t[..., None]
    if t.ndim != 3 or t.shape[0] < 1 or t.shape[1] < 1 or t.shape[2] < 1:
        raise InputError(f"build_mipmap: texture must be (H, W, C) with H, W, C >= 1, got shape {t.shape}")
    if not np.issubdtype(t.dtype, np.number) or not np.all(np.isfinite(t)):
        raise InputError("build_mipmap: texture has NaN, inf or non-numeric texels")
    levels = [t.astype(np.float64)]
    while levels[-1].shape[0] > 1 or levels[-1].shape[1] > 1:
        levels.append(box_downsample(levels[-1]))
    sizes = [lv.shape[0] * lv.shape[1] for lv in levels]
    offsets = tuple(int(o) for o in np.concatenate([[0], np.cumsum(sizes)[:-1]]))
    flat = np.concatenate([lv.reshape(-1, t.shape[2]) for lv in levels]).astype(np.float32)
    return MipMap(jnp.asarray(flat), tuple(lv.shape[1] for lv in levels),
                  tuple(lv.shape[0] for lv in levels), offsets)


def _wrap(i, n, wrap):
    return jnp.mod(i, n) if wrap == "periodic" else jnp.clip(i, 0, n - 1)


def _level_table(mip: MipMap, level):
    """(width, height, offset) of integer levels (...,): one gather from a (levels, 3) table."""
    table = jnp.asarray(np.stack([mip.widths, mip.heights, mip.offsets], axis=1).astype(np.int32))
    row = jnp.take(table, level, axis=0, mode="clip")
    return row[..., 0], row[..., 1], row[..., 2]


def _bilinear(mip: MipMap, s, t, level, wrap):
    """Bilinear lookups at (s, t) (...,) on integer levels (...,); returns (..., C)."""
    w, h, o = _level_table(mip, level)
    x = s * w.astype(s.dtype) - 0.5
    y = t * h.astype(t.dtype) - 0.5
    x0f, y0f = jnp.floor(x), jnp.floor(y)
    fx, fy = (x - x0f)[..., None], (y - y0f)[..., None]
    x0, y0 = x0f.astype(jnp.int32), y0f.astype(jnp.int32)
    xa, xb = _wrap(x0, w, wrap), _wrap(x0 + 1, w, wrap)
    ya, yb = _wrap(y0, h, wrap), _wrap(y0 + 1, h, wrap)
    # The four taps in one gather (one index computation and one kernel instead of four of each;
    # the indices are in range by construction).
    index = jnp.stack([o + ya * w + xa, o + ya * w + xb, o + yb * w + xa, o + yb * w + xb], axis=-1)
    taps = mip.texels.at[index].get(mode="promise_in_bounds").astype(s.dtype)  # (..., 4, C)
    top = taps[..., 0, :] * (1 - fx) + taps[..., 1, :] * fx
    bottom = taps[..., 2, :] * (1 - fx) + taps[..., 3, :] * fx
    return top * (1 - fy) + bottom * fy


def _trilinear(mip: MipMap, s, t, lod, wrap):
    lod = jnp.clip(lod, 0.0, mip.num_levels - 1)
    l0 = jnp.floor(lod)
    frac = (lod - l0)[..., None]
    l0 = l0.astype(jnp.int32)
    l1 = jnp.minimum(l0 + 1, mip.num_levels - 1)
    return _bilinear(mip, s, t, l0, wrap) * (1 - frac) + _bilinear(mip, s, t, l1, wrap) * frac


def _log2(x):
    return jnp.log2(jnp.maximum(x, jnp.finfo(x.dtype).tiny))


def footprint_axes(jx, jy):
    """Ellipse of a footprint given its two texel-space pixel steps jx, jy (..., 2).

    Returns (major, minor, direction): full axis lengths (singular values of ``[jx jy]``) and the
    unit major direction (..., 2).
    """
    a = jx[..., 0] ** 2 + jy[..., 0] ** 2
    b = jx[..., 0] * jx[..., 1] + jy[..., 0] * jy[..., 1]
    c = jx[..., 1] ** 2 + jy[..., 1] ** 2
    # Clamped away from 0 (and atan2 away from (0, 0)) so that gradients stay finite for round
    # and degenerate footprints; inputs are clipped to 1e8 texels, so the squares cannot overflow.
    tiny = jnp.finfo(a.dtype).tiny
    root = jnp.sqrt(jnp.maximum((0.5 * (a - c)) ** 2 + b * b, tiny))
    major = jnp.sqrt(jnp.maximum(0.5 * (a + c) + root, tiny))
    minor = jnp.sqrt(jnp.maximum(0.5 * (a + c) - root, tiny))
    round_ = (b == 0) & (a == c)
    theta = 0.5 * jnp.arctan2(jnp.where(round_, 0.0, 2.0 * b), jnp.where(round_, 1.0, a - c))
    return major, minor, jnp.stack([jnp.cos(theta), jnp.sin(theta)], axis=-1)


def _check_sample_args(mip, uv, duv_dx, duv_dy, mode, max_aniso, wrap):
    if not isinstance(mip, MipMap):
        raise InputError(f"sample: mip must be a MipMap (see build_mipmap), got {type(mip).__name__}")
    if mode not in MODES:
        raise InputError(f"sample: mode must be one of {MODES}, got {mode!r}")
    if wrap not in WRAPS:
        raise InputError(f"sample: wrap must be one of {WRAPS}, got {wrap!r}")
    if not isinstance(max_aniso, (int, np.integer)) or isinstance(max_aniso, bool) or max_aniso < 1:
        raise InputError(f"sample: max_aniso must be an integer >= 1, got {max_aniso!r}")
    for name, a in (("uv", uv), ("duv_dx", duv_dx), ("duv_dy", duv_dy)):
        if jnp.shape(a)[-1:] != (2,):
            raise InputError(f"sample: {name} must have shape (..., 2), got {jnp.shape(a)}")
    try:
        np.broadcast_shapes(jnp.shape(uv), jnp.shape(duv_dx), jnp.shape(duv_dy))
    except ValueError:
        raise InputError(f"sample: uv {jnp.shape(uv)}, duv_dx {jnp.shape(duv_dx)} and duv_dy "
                         f"{jnp.shape(duv_dy)} do not broadcast") from None


def sample(mip: MipMap, uv, duv_dx, duv_dy, *, mode: str = "trilinear", max_aniso: int = 16,
           wrap: str = "periodic") -> jax.Array:
    """Filtered texture lookups for any batch of (uv, derivative) triples.

    Args:
        mip: the texture's pyramid from :func:`build_mipmap`.
        uv: (..., 2) OBJ texture coordinates (v up).
        duv_dx, duv_dy: (..., 2) uv change per screen pixel in x and y (broadcast against uv);
            ignored by ``nearest`` and ``bilinear``.
        mode: ``"nearest"``, ``"bilinear"`` (level 0), ``"trilinear"`` or ``"aniso"`` (see the
            module docstring for the rules).
        max_aniso: the most probes an anisotropic lookup takes (static).
        wrap: ``"periodic"`` (repeat) or ``"clamp"`` (edge texels extend).

    Returns:
        (..., C) filtered values in the dtype of uv (float32 by default).

    Raises:
        InputError: unknown mode or wrap, bad max_aniso, shapes that are not (..., 2) or do not
            broadcast.

    Example:
        >>> mip = build_mipmap(np.full((8, 8, 3), 0.25, np.float32))
        >>> sample(mip, jnp.array([[0.3, 0.6]]), jnp.array([[0.1, 0.0]]), jnp.array([[0.0, 0.1]]))
        Array([[0.25, 0.25, 0.25]], dtype=float32)
    """
    _check_sample_args(mip, uv, duv_dx, duv_dy, mode, max_aniso, wrap)
    return _sample(mip, uv, duv_dx, duv_dy, mode, int(max_aniso), wrap)


def _sample(mip, uv, duv_dx, duv_dy, mode, max_aniso, wrap):
    uv = jnp.asarray(uv)
    if not jnp.issubdtype(uv.dtype, jnp.floating):
        uv = uv.astype(jnp.float32)
    dt = uv.dtype
    duv_dx = jnp.asarray(duv_dx, dt)
    duv_dy = jnp.asarray(duv_dy, dt)
    shape = jnp.broadcast_shapes(uv.shape, duv_dx.shape, duv_dy.shape)
    uv, duv_dx, duv_dy = (jnp.broadcast_to(a, shape) for a in (uv, duv_dx, duv_dy))
    s, t = uv[..., 0], 1.0 - uv[..., 1]
    if mode == "nearest":
        w, h = mip.widths[0], mip.heights[0]
        x = _wrap(jnp.floor(s * w).astype(jnp.int32), w, wrap)
        y = _wrap(jnp.floor(t * h).astype(jnp.int32), h, wrap)
        return mip.texels[y * w + x].astype(dt)
    zero = jnp.zeros(s.shape, jnp.int32)
    if mode == "bilinear":
        return _bilinear(mip, s, t, zero, wrap)
    # Texel-space pixel steps at level 0; t runs down, so dt = -dv.
    scale = jnp.asarray([mip.widths[0], -mip.heights[0]], dt).reshape((1,) * (len(shape) - 1) + (2,))
    # Clipped so that squaring an absurd footprint (horizon, degenerate uv) cannot overflow float32;
    # 1e8 texels is far beyond the coarsest level anyway.
    jx, jy = (jnp.clip(d * scale, -1e8, 1e8) for d in (duv_dx, duv_dy))
    if mode == "trilinear":
        tiny = jnp.finfo(dt).tiny
        rho = jnp.sqrt(jnp.maximum(jnp.maximum(jnp.sum(jx * jx, -1), jnp.sum(jy * jy, -1)), tiny))
        return _trilinear(mip, s, t, _log2(rho), wrap)
    major, minor, e = footprint_axes(jx, jy)
    ratio = major / jnp.maximum(minor, jnp.finfo(dt).tiny)
    n = jnp.clip(jnp.ceil(ratio), 1.0, float(max_aniso))
    lod = _log2(jnp.maximum(minor, major / n))
    step = (major / n)[..., None] * e / jnp.abs(scale)  # probe spacing in (s, t)
    # A fixed-count loop over probes, those beyond n masked: 2.6x faster on CPU than one call
    # on a (..., max_aniso) probe axis, and it keeps memory at the size of the batch.
    def probe(i, acc):
        pos = (i + 0.5) - 0.5 * n
        value = _trilinear(mip, s + pos * step[..., 0], t + pos * step[..., 1], lod, wrap)
        return acc + jnp.where((i < n)[..., None], value, 0.0)

    acc = jax.lax.fori_loop(0, max_aniso, probe, jnp.zeros(shape[:-1] + (mip.channels,), dt))
    return acc / n[..., None]


def widen_footprint(uv, duv_dx, duv_dy, *, centroid, spread, sample_width=1.0):
    """Re-centre and widen a lookup that stands for several samples of a pixel.

    A shaded sample that represents a set of k samples (a cluster) must filter the texture over
    the area those samples cover, otherwise a minified texture aliases. The represented samples
    sit at screen offsets ``o_j`` (pixels, relative to the representative sample) and each one
    covers a box of ``sample_width`` pixels. Their union is replaced by one box per screen axis
    with the same mean and variance: centre ``mean(o_j)``, width
    ``sqrt(sample_width**2 + 12 * var(o_j))`` (a box of width w has variance w²/12). For all 16
    samples of a 4×4 grid with sample_width 1/4 this gives exactly one pixel. Screen-space
    covariance between x and y is ignored (the footprint stays a parallelogram spanned by the
    scaled derivatives).

    Args:
        uv: (..., 2) uv of the representative sample.
        duv_dx, duv_dy: (..., 2) uv change per screen pixel.
        centroid: (..., 2) mean screen offset of the represented samples from the representative
            one, in pixels (x, y), with y pointing the same way as the ``duv_dy`` step.
        spread: (..., 2) standard deviation of the represented offsets per screen axis, pixels.
        sample_width: footprint of one sample in pixels (``1 / sqrt(spp)`` for an spp-sample
            grid; 1.0 when the derivatives already describe one sample).

    Returns:
        (uv, duv_dx, duv_dy) of the widened lookup, each (..., 2).

    Example:
        >>> uv, dx, dy = widen_footprint(jnp.zeros(2), jnp.array([0.01, 0.0]), jnp.array([0.0, 0.01]),
        ...                              centroid=jnp.zeros(2), spread=jnp.full(2, 0.0), sample_width=0.25)
        >>> round(float(dx[0]), 6)
        0.0025
    """
    centroid = jnp.asarray(centroid)
    spread = jnp.asarray(spread)
    for name, a in (("centroid", centroid), ("spread", spread)):
        if a.shape[-1:] != (2,):
            raise InputError(f"widen_footprint: {name} must have shape (..., 2), got {a.shape}")
    width = jnp.sqrt(sample_width ** 2 + 12.0 * spread ** 2)
    uv = uv + duv_dx * centroid[..., :1] + duv_dy * centroid[..., 1:]
    return uv, duv_dx * width[..., :1], duv_dy * width[..., 1:]


def represented_footprint(offsets, members, representative):
    """Centroid and spread of the samples a representative stands for (feeds :func:`widen_footprint`).

    Args:
        offsets: (..., S, 2) screen offsets of a pixel's samples, pixels.
        members: (..., S) bool, the samples the representative stands for (at least one).
        representative: (...,) int index in [0, S) of the representative sample.

    Returns:
        (centroid, spread), each (..., 2): mean offset of the members relative to the
        representative and their per-axis standard deviation (population), pixels.
    """
    offsets = jnp.asarray(offsets)
    wts = jnp.asarray(members, offsets.dtype)[..., None]
    k = jnp.maximum(wts.sum(axis=-2), 1.0)
    mean = (offsets * wts).sum(axis=-2) / k
    var = (((offsets - mean[..., None, :]) ** 2) * wts).sum(axis=-2) / k
    rep = jnp.take_along_axis(offsets, jnp.asarray(representative)[..., None, None], axis=-2)[..., 0, :]
    return mean - rep, jnp.sqrt(var)

