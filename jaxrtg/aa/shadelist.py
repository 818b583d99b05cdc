"""Scheduling: compact one representative per cluster into a fixed-capacity list to shade.

The overflow contract used across jaxrtg (JAX-MD's neighbour-list pattern):

- the host picks a capacity: the plan's own count of clusters to shade rounded up to a bucket
  (:func:`schedule` by default), or :func:`allocate` (a multiplier times an expected count);
- the jitted :func:`compact` fills the list with prefix sums and returns the true count and an
  overflow flag; it never writes past the capacity;
- the host retries with the true count times the multiplier (:func:`schedule`), or, with
  ``strict=False``, keeps the flagged list. The list is ordered so that every pixel's first
  cluster comes before any second cluster; since the capacity is at least one slot per pixel, an
  overflowed list still shades each pixel's first cluster, and :func:`jaxrtg.aa.resolve` gives the
  clusters that did not fit that colour (a valid, coarser image).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.aa.clustering import ClusterPlan
from jaxrtg.errors import CapacityError, InputError


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ShadeList:
    """The compacted list of representatives to shade.

    Attributes:
        sample: (C,) int32 flat index ``(y * W + x) * S + s`` of each slot's representative sample
            (0 in unused slots).
        cluster: (C,) int32 the cluster (within its pixel) each slot stands for.
        valid: (C,) bool slot in use.
        slot: (H, W, S) int32 for cluster c of each pixel, its slot; -1 when the cluster is not
            shaded (unused or background); >= C when it did not fit (overflow).
        count: () int32 clusters that needed a slot (may exceed C).
        overflow: () bool ``count > C``.
    """

    sample: jax.Array
    cluster: jax.Array
    valid: jax.Array
    slot: jax.Array
    count: jax.Array
    overflow: jax.Array

    @property
    def capacity(self) -> int:
        return int(self.sample.shape[0])


def allocate(num_pixels: int, spp: int, *, expected: float = 1.2, capacity_multiplier: float = 1.25) -> int:
    """Host-side capacity for a list over ``num_pixels`` pixels of ``spp`` samples:
    ``expected`` shaded samples per pixel times ``capacity_multiplier``,
    at least one slot per pixel, at most every sample; rounded up to a bucket of pixels/8 so that
    frame-to-frame changes reuse the compiled kernels."""
    if not (capacity_multiplier >= 1.0):
        raise InputError(f"capacity_multiplier must be >= 1, got {capacity_multiplier}")
    return _buckets(num_pixels, spp, int(math.ceil(expected * capacity_multiplier * num_pixels)))


def _buckets(num_pixels: int, spp: int, want: int) -> int:
    """``want`` slots rounded up to a multiple of max(256, pixels / 8), within [pixels, pixels * spp]."""
    bucket = max(256, num_pixels // 8)
    return int(min(num_pixels * spp, bucket * math.ceil(max(want, num_pixels) / bucket)))


@jax.jit
def _slots(plan: ClusterPlan):
    h, w, s = plan.rep.shape
    need = plan.shade
    first = need[..., :1].ravel()
    rest = need[..., 1:].reshape(-1)
    n_first = jnp.sum(first, dtype=jnp.int32)
    slot_first = jnp.cumsum(first, dtype=jnp.int32) - 1
    slot_rest = n_first + jnp.cumsum(rest, dtype=jnp.int32) - 1
    slot = jnp.concatenate([slot_first.reshape(h, w, 1), slot_rest.reshape(h, w, s - 1)], axis=-1)
    slot = jnp.where(need, slot, -1)
    count = n_first + jnp.sum(rest, dtype=jnp.int32)
    return slot, count


def _compact(plan: ClusterPlan, capacity: int) -> ShadeList:
    h, w, s = plan.rep.shape
    slot, count = _slots(plan)
    pix = jnp.arange(h * w, dtype=jnp.int32).reshape(h, w, 1)
    flat = pix * s + jnp.maximum(plan.rep, 0)
    cid = jnp.broadcast_to(jnp.arange(s, dtype=jnp.int32), (h, w, s))
    dest = jnp.where(slot >= 0, slot, capacity).ravel()  # -1 -> dropped
    sample = jnp.zeros(capacity, jnp.int32).at[dest].set(flat.ravel(), mode="drop")
    cluster = jnp.zeros(capacity, jnp.int32).at[dest].set(cid.ravel(), mode="drop")
    valid = jnp.arange(capacity) < jnp.minimum(count, capacity)
    return ShadeList(sample=sample, cluster=cluster, valid=valid, slot=slot, count=count,
                     overflow=count > capacity)


compact = jax.jit(_compact, static_argnames=("capacity",))
compact.__doc__ = """Fill a :class:`ShadeList` of static ``capacity`` from a plan (jit; never truncates silently:
``overflow`` is set and ``count`` is the size needed)."""


def schedule(plan: ClusterPlan, *, capacity: int | None = None, capacity_multiplier: float = 1.25,
             strict: bool = True, retry: bool = True) -> tuple[ShadeList, int]:
    """Compact a plan, retrying on overflow.

    Args:
        plan: from :func:`jaxrtg.aa.classify`.
        capacity: first capacity to try (default: ``plan.shaded`` rounded up to a bucket of
            pixels / 8, which fits); raised to one slot per pixel.
        capacity_multiplier: head-room factor for the first guess and for a retry.
        strict: on overflow, retry (``retry=True``) or raise :class:`jaxrtg.CapacityError`
            (``retry=False``). With ``strict=False`` the overflowed list is returned as is
            (``lst.overflow`` is True and the image will be coarser where clusters did not fit).

    Returns:
        (list, number of compactions run).

    Example:
        >>> lst, tries = schedule(plan)                                    # doctest: +SKIP
        >>> int(lst.count) <= lst.capacity                                 # doctest: +SKIP
        True
    """
    h, w, s = (int(d) for d in plan.rep.shape)
    if not (capacity_multiplier >= 1.0):
        raise InputError(f"capacity_multiplier must be >= 1, got {capacity_multiplier}")
    if capacity is None:
        capacity = _buckets(h * w, s, int(plan.shaded))
    capacity = int(min(max(int(capacity), h * w), h * w * s))
    tries = 0
    while True:
        lst = compact(plan, capacity=capacity)
        tries += 1
        if not bool(lst.overflow) or not strict:
            return lst, tries
        if not retry:
            raise CapacityError(f"shade list overflowed: {int(lst.count)} clusters need slots, "
                                f"capacity {capacity}")
        capacity = _buckets(h * w, s, int(math.ceil(int(lst.count) * capacity_multiplier)))


def shaded_per_pixel(plan: ClusterPlan) -> np.ndarray:
    """(H, W) int32 shaded samples per pixel (the heat map)."""
    return np.asarray(jnp.sum(plan.shade, axis=-1, dtype=jnp.int32))
