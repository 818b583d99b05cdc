"""Prefix counts of masks for compaction: ``exclusive_ranks``, a faster ``cumsum`` on CPU.

``jnp.cumsum`` lowers to an associative scan (dozens of strided slices and pads) and runs at
~3-4 ns per element on this CPU; it was the largest single cost of a cut pass. Here the masks
are cut into blocks of :data:`BLOCK` elements along the minor axis and scanned by an unrolled
running sum over the block's columns (one fused loop), twice (elements within blocks, then block
totals within groups of blocks), leaving a cumsum over 1/256 of the elements: ~4x faster at
32k elements, the same result. Nothing here is CPU-specific: it is plain elementwise XLA.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["BLOCK", "exclusive_ranks"]

BLOCK = 16


def _inclusive_blocks(x):
    """(M, n) int32, n % BLOCK == 0 -> (inclusive scan within each block (M, n), block totals
    (M, n / BLOCK))."""
    m, n = x.shape
    a = x.reshape(m, n // BLOCK, BLOCK)
    acc = a[..., 0]
    cols = [acc]
    for k in range(1, BLOCK):
        acc = acc + a[..., k]
        cols.append(acc)
    s = jnp.stack(cols, -1)
    return s.reshape(m, n), acc


def _inclusive(x):
    """Inclusive prefix sums along the last axis of (M, n) int32."""
    n = x.shape[1]
    if n % BLOCK or n <= 4 * BLOCK:
        return jnp.cumsum(x, axis=1, dtype=jnp.int32)
    within, totals = _inclusive_blocks(x)
    before = _inclusive(totals) - totals  # (M, n / BLOCK) sums of the earlier blocks
    return within + jnp.repeat(before, BLOCK, axis=1)


def exclusive_ranks(masks: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Exclusive prefix counts of boolean rows.

    Args:
        masks: (M, n) bool (or 0/1 ints); n a multiple of ``BLOCK**2`` is fastest.

    Returns:
        (ranks (M, n) int32: set elements before each element in its row, totals (M,) int32).

    Example:
        >>> import jax.numpy as jnp
        >>> r, t = exclusive_ranks(jnp.array([[True, False, True, True]]))
        >>> r.tolist(), t.tolist()
        ([[0, 1, 1, 2]], [3])
    """
    x = masks.astype(jnp.int32)
    inc = _inclusive(x)
    return inc - x, inc[:, -1]
