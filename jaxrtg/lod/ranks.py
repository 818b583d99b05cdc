"""Prefix counts for compaction: ``exclusive_ranks`` of masks and ``category_ranks`` (a stable
partition's destinations), faster than ``cumsum`` on CPU.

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

__all__ = ["BLOCK", "category_ranks", "exclusive_ranks"]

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


def category_ranks(cat: jax.Array, num_categories: int = 3) -> tuple[jax.Array, jax.Array]:
    """Ranks of elements within their category: a stable partition's destinations.

    Args:
        cat: (n,) int32 in [0, num_categories]; ``num_categories`` itself means "none".
            num_categories <= 3, n a multiple of 256 and at least 1024.

    Returns:
        (rank (n,) int32: elements of the same category before each element (0 for "none"),
        totals (num_categories,) int32).

    Example:
        >>> import jax.numpy as jnp
        >>> r, t = category_ranks(jnp.array([0, 2, 0, 1, 3, 2] * 256), 3)
        >>> r[:6].tolist(), t.tolist()
        ([0, 0, 1, 0, 0, 1], [512, 256, 512])
    """
    n = cat.shape[0]
    if num_categories > _MAX_MASKS or n % (BLOCK * BLOCK) or n < 4 * BLOCK * BLOCK:
        raise ValueError(f"category_ranks needs <= {_MAX_MASKS} categories and n a multiple "
                         f"of {BLOCK * BLOCK}, >= {4 * BLOCK * BLOCK}; got {num_categories}, {n}")
    some = cat < num_categories
    shift = _BITS * jnp.where(some, cat, 0)
    x = jnp.where(some, jnp.left_shift(1, shift), 0).astype(jnp.int32)
    within, block_tot = _scan_blocks(x)              # packed, (n,), (n / 16,)
    group_inc, group_tot = _scan_blocks(block_tot)   # packed, (n / 16,), (n / 256,)
    field = (1 << _BITS) - 1
    g_before, totals = [], []
    for k in range(num_categories):
        g = (group_tot >> (_BITS * k)) & field
        inc = jnp.cumsum(g, dtype=jnp.int32)
        g_before.append(inc - g)
        totals.append(inc[-1])
    # packed counts before each element inside its group of 256, then the field of its category
    # (selects and repeats, no gathers: XLA vectorizes the per-element loop only without them)
    b_before = group_inc - block_tot                # packed, (n / 16,)
    local = within - x + jnp.repeat(b_before, BLOCK)
    group = jnp.repeat(g_before[-1], BLOCK * BLOCK)
    for k in range(num_categories - 2, -1, -1):
        group = jnp.where(cat == k, jnp.repeat(g_before[k], BLOCK * BLOCK), group)
    rank = ((local >> shift) & field) + group
    return jnp.where(some, rank, 0), jnp.stack(totals)
