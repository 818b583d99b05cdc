"""Image and visibility comparisons used by the GI tests, benchmark and demo."""

from __future__ import annotations

import numpy as np

__all__ = ["block_rms", "image_stats", "agreement"]


def block_rms(test, ref, *, block: int = 8) -> float:
    """RMS over ``block`` x ``block``-pixel blocks of (block mean of ``test`` - block mean of
    ``ref``), all channels pooled, relative to ``ref``'s mean (images (H, W, C); a partial
    block at the right or bottom edge is left out)."""
    a, b = np.asarray(test, np.float64), np.asarray(ref, np.float64)
    h, w = a.shape[0] // block, a.shape[1] // block
    ba = a[:h * block, :w * block].reshape(h, block, w, block, -1).mean(axis=(1, 3))
    bb = b[:h * block, :w * block].reshape(h, block, w, block, -1).mean(axis=(1, 3))
    return float(np.sqrt(np.mean((ba - bb) ** 2)) / np.mean(b))


def image_stats(test, ref, *, block: int = 8) -> dict:
    """Figures of ``test`` against ``ref`` (images (H, W, C)): ``mean_rel`` (C,) relative
    difference of the image means per channel, ``block_rms`` (:func:`block_rms` over ``block``
    x ``block`` pixels), ``pixel_rms`` (per-pixel RMS relative to ref's mean)."""
    a, b = np.asarray(test, np.float64), np.asarray(ref, np.float64)
    ma, mb = a.reshape(-1, a.shape[-1]).mean(0), b.reshape(-1, b.shape[-1]).mean(0)
    return dict(mean_rel=(ma - mb) / mb, block_rms=block_rms(a, b, block=block),
                pixel_rms=float(np.sqrt(np.mean((a - b) ** 2)) / np.mean(b)))


def agreement(test, exact, mask) -> dict:
    """Shadow-test agreement over the pairs of ``mask`` ((N, M) bool; ``test`` lit where
    >= 0.5, ``exact`` lit where nonzero): ``agree`` (fraction), ``false_lit``,
    ``false_shadowed`` (counts) and ``pairs``."""
    m = np.asarray(mask, bool)
    t = np.asarray(test)[m] >= 0.5
    e = np.asarray(exact)[m] != 0
    return dict(agree=float(np.mean(t == e)) if m.any() else 1.0,
                false_lit=int(np.sum(t & ~e)), false_shadowed=int(np.sum(~t & e)),
                pairs=int(m.sum()))
