"""Prefix counts for compaction: ``exclusive_ranks`` of masks and ``category_ranks`` (a stable
partition's destinations), faster than ``cumsum`` on CPU.

``jnp.cumsum`` lowers to an associative scan (dozens of strided slices and pads), the largest
single cost of a cut pass on CPU when it ranked the pass's slots. Here up to three
masks are packed into one int32 per element (10 bits each), cut into blocks of :data:`BLOCK`
along the minor axis and scanned by an unrolled running sum over the block's columns, twice
(elements within blocks, then block totals within groups of blocks: sums of at most
``BLOCK**2`` = 256 fit a 10-bit field), leaving a cumsum over 1/256 of the elements per mask.
Nothing here is CPU-specific: it is plain elementwise XLA.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import lax

__all__ = ["BLOCK", "category_ranks", "computed_once", "exclusive_ranks", "pair_destinations",
           "pair_ranks"]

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


def _check_categories(n: int, num_categories: int, minimum: int) -> None:
    if num_categories > _MAX_MASKS or n % (BLOCK * BLOCK) or n < minimum:
        raise ValueError(f"needs <= {_MAX_MASKS} categories and n a multiple of "
                         f"{BLOCK * BLOCK}, >= {minimum}; got {num_categories}, {n}")


def _one_hot(cat, num_categories: int):
    """(packed one-hot field of each element's category (0 for "none"), its shift, some)."""
    some = cat < num_categories
    shift = _BITS * jnp.where(some, cat, 0)
    return jnp.where(some, jnp.left_shift(1, shift), 0).astype(jnp.int32), shift, some


def _packed_exclusive(x, num_categories: int):
    """Exclusive prefix sums of packed counts ``x`` (n,) (each field's group sums < 2**10):
    (packed counts before each element inside its group of 256 (n,), per category the counts
    of the groups before each group (n / 256,), totals (num_categories,))."""
    within, block_tot = _scan_blocks(x)              # packed, (n,), (n / 16,)
    group_inc, group_tot = _scan_blocks(block_tot)   # packed, (n / 16,), (n / 256,)
    field = (1 << _BITS) - 1
    g_before, totals = [], []
    for k in range(num_categories):
        g = (group_tot >> (_BITS * k)) & field
        inc = jnp.cumsum(g, dtype=jnp.int32)
        g_before.append(inc - g)
        totals.append(inc[-1])
    b_before = group_inc - block_tot                # packed, (n / 16,)
    local = within - x + jnp.repeat(b_before, BLOCK)
    return local, g_before, jnp.stack(totals)


def computed_once(x, pred_source):
    """``x`` (a pytree of arrays) as a fusion boundary: XLA fuses (recomputes) cheap producers
    into each of their consumers, and a per-element consumer of a small table or of a gather
    recomputes it per element; a conditional on a runtime value (``pred_source``, any int or
    bool array) is a fusion boundary (``optimization_barrier`` is removed before fusion on
    CPU)."""
    p = pred_source.reshape(-1)[0] >= 0
    return lax.cond(p | ~p, lambda a: a, lambda a: jax.tree.map(lambda t: t + 0, a), x)


def _field_rank(local, g_before, cat, shift, some, num_categories: int, none=0):
    """The category field of ``local`` plus the category's groups before (selects and repeats,
    no gathers: XLA vectorizes the per-element loop only without them); ``none`` for elements
    of no category."""
    group = jnp.repeat(g_before[-1], BLOCK * BLOCK)
    for k in range(num_categories - 2, -1, -1):
        group = jnp.where(cat == k, jnp.repeat(g_before[k], BLOCK * BLOCK), group)
    rank = ((local >> shift) & ((1 << _BITS) - 1)) + group
    return jnp.where(some, rank, none)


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
    _check_categories(cat.shape[0], num_categories, 4 * BLOCK * BLOCK)
    x, shift, some = _one_hot(cat, num_categories)
    local, g_before, totals = _packed_exclusive(x, num_categories)
    return _field_rank(local, g_before, cat, shift, some, num_categories), totals


def pair_destinations(cat0: jax.Array, cat1: jax.Array, starts) -> tuple:
    """Destinations of a stable partition of the interleaved sequence ``cat0[0], cat1[0],
    cat0[1], ...`` without building it: one scan over the pairs (both one-hot fields summed,
    at most 512 per group of 256 pairs), the second element of a pair after the first.

    Args:
        cat0, cat1: (n,) int32 in [0, m] with m = len(starts) - 1 <= 3 categories (m:
            "none"), n a multiple of 256. Pass them materialized (:func:`computed_once`): the
            scans read them several times.
        starts: m + 1 int32 scalars: where each category's elements go, then the destination
            of every "none" element.

    Returns:
        (dest0 (n,), dest1 (n,) int32: ``starts[c]`` plus the same-category elements before
        the element in the interleaved sequence, ``starts[m]`` for "none"; totals (m,) int32).

    Example:
        >>> import jax.numpy as jnp
        >>> d0, d1, t = pair_destinations(jnp.array([0, 1] * 128), jnp.array([0, 3] * 128),
        ...                               [0, 1000, 2000, -1])
        >>> d0[:4].tolist(), d1[:4].tolist(), t.tolist()
        ([0, 1000, 2, 1001], [1, -1, 3, -1], [256, 128, 0])
    """
    m = len(starts) - 1
    _check_categories(cat0.shape[0], m, BLOCK * BLOCK)
    x0, shift0, some0 = _one_hot(cat0, m)
    x1, shift1, some1 = _one_hot(cat1, m)
    local, g_before, totals = _packed_exclusive(x0 + x1, m)
    # per group and category: where its first element goes (small tables, computed once, not
    # per element)
    base = [g + jnp.asarray(st, jnp.int32) for g, st in zip(g_before, starts)]
    local, base = computed_once((local, base), cat0)
    d0 = _field_rank(local, base, cat0, shift0, some0, m, starts[m])
    # the second element also counts the first when their categories agree
    d1 = _field_rank(local, base, cat1, shift1, some1, m, starts[m]) \
        + (some1 & (cat0 == cat1)).astype(jnp.int32)
    return d0, d1, totals


def pair_ranks(cat0: jax.Array, cat1: jax.Array,
               num_categories: int = 3) -> tuple[jax.Array, jax.Array, jax.Array]:
    """:func:`pair_destinations` from 0 for every category (0 for "none"): the ranks of the
    interleaved sequence ``cat0[0], cat1[0], cat0[1], ...`` within their categories.

    Example:
        >>> import jax.numpy as jnp
        >>> r0, r1, t = pair_ranks(jnp.array([0, 1] * 128), jnp.array([0, 3] * 128), 3)
        >>> r0[:4].tolist(), r1[:4].tolist(), t.tolist()
        ([0, 0, 2, 1], [1, 0, 3, 0], [256, 128, 0])
    """
    return pair_destinations(cat0, cat1, [0] * (num_categories + 1))
