"""Turning linear radiance and scalar fields into images people look at."""

from __future__ import annotations

import numpy as np

# Anchor points of the 'inferno' colour map (perceptually uniform, dark -> bright), sampled at
# 0, 1/8, ..., 1; interpolated linearly. Enough for error maps and heat maps.
_INFERNO = np.array([
    [0.001, 0.000, 0.014], [0.122, 0.047, 0.283], [0.316, 0.071, 0.485], [0.509, 0.129, 0.495],
    [0.698, 0.209, 0.418], [0.867, 0.317, 0.291], [0.974, 0.479, 0.130], [0.987, 0.686, 0.131],
    [0.988, 0.998, 0.645],
])


def to_srgb(linear) -> np.ndarray:
    """``linear`` values in [0, 1] -> sRGB-encoded [0, 1] (the IEC 61966-2-1 curve): an array of
    any shape to float32 of the same shape, values clamped to [0, 1] first."""
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055).astype(np.float32)


def to_display(radiance, *, exposure: float = 1.0) -> np.ndarray:
    """Linear radiance (H, W, 3) -> display-ready sRGB in [0, 1]: scale by ``exposure``, clamp, encode."""
    return to_srgb(np.asarray(radiance, dtype=np.float64) * exposure)


def colormap(values, *, vmin: float = 0.0, vmax: float | None = None) -> np.ndarray:
    """Scalar field ``values`` (H, W) -> (H, W, 3) float32 colours ('inferno'), ``vmin`` at the
    dark end and ``vmax`` (default: the largest value) at the bright end."""
    v = np.asarray(values, dtype=np.float64)
    hi = float(np.nanmax(v)) if vmax is None else float(vmax)
    t = np.clip((v - vmin) / max(hi - vmin, 1e-30), 0.0, 1.0)
    t = np.nan_to_num(t, nan=0.0) * (len(_INFERNO) - 1)
    i0 = np.minimum(t.astype(int), len(_INFERNO) - 2)
    f = (t - i0)[..., None]
    return ((1 - f) * _INFERNO[i0] + f * _INFERNO[i0 + 1]).astype(np.float32)


def error_map(reference, test, *, vmax: float | None = None) -> np.ndarray:
    """Per-pixel mean absolute error of two (H, W, C) images ``reference`` and ``test``,
    colour-mapped to (H, W, 3) by :func:`colormap` from 0 to ``vmax`` (default: the largest)."""
    ref = np.asarray(reference, dtype=np.float64)
    tst = np.asarray(test, dtype=np.float64)
    if ref.shape != tst.shape:
        from jaxrtg.errors import InputError

        raise InputError(f"error_map: shapes differ, {ref.shape} vs {tst.shape}")
    err = np.abs(ref - tst)
    err = err.mean(axis=-1) if err.ndim == 3 else err
    return colormap(err, vmax=vmax)
