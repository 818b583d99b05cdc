"""Prefix counts of masks for compaction: ``exclusive_ranks``, a faster ``cumsum`` on CPU.

``jnp.cumsum`` lowers to an associative scan (dozens of strided slices and pads) and runs at
~3-4 ns per element on this CPU; it was the largest single cost of a cut pass. Here up to three
masks are packed into one int32 per element (10 bits each), cut into blocks of :data:`BLOCK`
along the minor axis and scanned by an unrolled running sum over the block's columns, twice
(elements within blocks, then block totals within groups of blocks: sums of at most
``BLOCK**2`` = 256 fit a 10-bit field), leaving a cumsum over 1/256 of the elements per mask.
Nothing here is CPU-specific: it is plain elementwise XLA.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["BLOCK", "exclusive_ranks"]

BLOCK = 16
_BITS = 10  # a field holds a count up to BLOCK**2 = 256 < 2**10
_MAX_MASKS = 3


def _scan_blocks(x):
    """(n,) int32, n % BLOCK == 0 -> (inclusive scan within each block (n,), block totals)."""
    a = x.reshape(-1, BLOCK)
    acc = a[:, 0]
    cols = [acc]
    for k in range(1, BLOCK):
        acc = acc + a[:, k]
        cols.append(acc)
    return jnp.stack(cols, -1).reshape(-1), acc


def exclusive_ranks(masks: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Exclusive prefix counts of boolean rows.

    Args:
        masks: (M, n) bool, M <= 3; n a multiple of ``BLOCK**2`` (256) is fastest.

    Returns:
        (ranks (M, n) int32: set elements before each element in its row, totals (M,) int32).

    Example:
        >>> import jax.numpy as jnp
        >>> r, t = exclusive_ranks(jnp.array([[True, False, True, True]]))
        >>> r.tolist(), t.tolist()
        ([[0, 1, 1, 2]], [3])
    """
    m, n = masks.shape
    x = masks.astype(jnp.int32)
    if m > _MAX_MASKS or n % (BLOCK * BLOCK) or n < 4 * BLOCK * BLOCK:
        inc = jnp.cumsum(x, axis=1, dtype=jnp.int32)
        return inc - x, inc[:, -1]
    packed = x[0]
    for k in range(1, m):
        packed = packed + (x[k] << (_BITS * k))
    within, block_tot = _scan_blocks(packed)          # (n,), (n / 16,)
    group_inc, group_tot = _scan_blocks(block_tot)    # (n / 16,), (n / 256,)
    field = (1 << _BITS) - 1
    ranks, totals = [], []
    for k in range(m):
        def f(a, k=k):
            return (a >> (_BITS * k)) & field
        g = f(group_tot)
        g_before = jnp.cumsum(g, dtype=jnp.int32) - g            # (n / 256,)
        b_before = f(group_inc) - f(block_tot) + jnp.repeat(g_before, BLOCK)  # (n / 16,)
        inc = f(within) + jnp.repeat(b_before, BLOCK)
        ranks.append(inc - x[k])
        totals.append(inc[-1])
    return jnp.stack(ranks), jnp.stack(totals)
