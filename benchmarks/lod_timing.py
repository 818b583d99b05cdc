"""How the lod benchmark times ``cut`` and ``update`` (shared with the A/B runner).

``update`` consumes its previous cut, so a steady-state update is timed from a fresh copy of one
state each call (:func:`clone`, outside the timing: the copy also owns spare output buffers,
as a frame loop's cut does), and a cut as a frame loop ``c = cut(..., out=c)``. The functions
also run against the code before explicit ownership (``jaxrtg.lod.Cut`` without ``state``,
whose results were recycled by a reference-count pool), so that ``benchmarks/lod_ab.py`` times
both the same way.
"""

from __future__ import annotations

import dataclasses
import statistics
import time

from benchmarks.harness import Timing, block

#: Steady-state timing: a median of at least 3 calls and 0.5 s (the small cases get dozens of
#: calls: 2-device times there were bimodal, and a median of 3 moved by 40 % between runs).
TIMING = dict(repeat=3, min_time=0.5)


def owns_state(lod) -> bool:
    """Whether ``lod`` is the explicit-ownership API (``Cut.state``, ``cut(out=)``)."""
    return "state" in {f.name for f in dataclasses.fields(lod.Cut)}


def clone(lod, c, *, margins=None):
    """A copy of the cut ``c`` that an update may consume, owning new buffers: copies of its
    lists, and spare lists (with margins of dtype ``margins`` when given) to write over."""
    import jax.numpy as jnp

    st = c.state

    def copy(a):
        return None if a is None else jnp.array(a, copy=True)

    spare = st.lists._replace(**{k: copy(getattr(st.lists, k)) for k in st.lists._fields})
    if margins is not None and spare.margin is None:
        spare = spare._replace(margin=jnp.zeros(spare.view.shape, margins),
                               culled_margin=jnp.zeros(spare.culled_view.shape, margins))
    lists = st.lists._replace(**{k: copy(getattr(st.lists, k)) for k in st.lists._fields})
    return dataclasses.replace(c, state=dataclasses.replace(st, lists=lists, spare=spare))


def time_fresh(fn, make, *, repeat: int = 3, min_time: float = 0.0, warmup: int = 1) -> Timing:
    """Median wall time of ``fn(make())``, ``make()`` untimed: at least ``repeat`` calls and
    ``min_time`` seconds of timed calls."""
    for _ in range(warmup):
        block(fn(make()))
    times: list[float] = []
    while len(times) < repeat or sum(times) < min_time:
        x = block(make())
        t0 = time.perf_counter()
        block(fn(x))
        times.append(time.perf_counter() - t0)
        del x
        if len(times) >= 1000:
            break
    return Timing(statistics.median(times), min(times), max(times), len(times))


def time_loop(step, x, *, repeat: int = 3, min_time: float = 0.0, warmup: int = 2) -> Timing:
    """Median wall time of one ``x = step(x)`` of a loop (at least ``repeat`` steps and
    ``min_time`` seconds)."""
    for _ in range(warmup):
        x = block(step(x))
    times: list[float] = []
    while len(times) < repeat or sum(times) < min_time:
        t0 = time.perf_counter()
        x = block(step(x))
        times.append(time.perf_counter() - t0)
        if len(times) >= 1000:
            break
    return Timing(statistics.median(times), min(times), max(times), len(times))


def cut_timing(lod, tree, views, tau, cap, *, devices=None, **timing) -> Timing:
    """A steady-state cut: ``c = cut(..., out=c)`` frame after frame (one device), or repeated
    calls (multi-device cuts, and the old API, where a pool recycled dropped results)."""
    def step(c):
        if devices is None and owns_state(lod):
            return lod.cut(tree, views, tau, capacity=cap, out=c)
        return lod.cut(tree, views, tau, capacity=cap, devices=devices)

    return time_loop(step, lod.cut(tree, views, tau, capacity=cap, devices=devices),
                     **{**TIMING, **timing})


def update_timing(lod, tree, previous, views, tau, cap, **kwargs) -> Timing:
    """An update from ``previous`` (a fresh copy of it each call: it is consumed)."""
    if owns_state(lod):
        dtype = tree.dtype

        def make():
            return clone(lod, previous, margins=dtype)
    else:
        def make():
            return previous
    return time_fresh(lambda p: lod.update(tree, p, views, tau, capacity=cap, **kwargs), make,
                      **TIMING)
