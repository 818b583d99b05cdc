"""``cut``: many-view level-of-detail cuts, the host side (capacity, retry, devices, ownership)."""

from __future__ import annotations

import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.errors import CapacityError, InputError
from jaxrtg.lod.assemble import SMALL, SMALL_PARTS, assemble, assemble_devices, on_cpu
from jaxrtg.lod.compaction import place
from jaxrtg.lod.criterion import check_tau, sin_half_angle
from jaxrtg.lod.engine import MIN_CHUNK, Config, bfs, roots, workspace
from jaxrtg.lod.resources import ROOM, SCRATCH
from jaxrtg.lod.sizing import needed_capacity, walk_counts
from jaxrtg.lod.state import Cut, CutState, Lists, no_buffers
from jaxrtg.lod.tree import check_points_range
from jaxrtg.lod.views import Views

__all__ = ["cut"]

CHUNK = 1 << 15
#: Headroom over the exact need when a cut sizes its own buffers (frame-to-frame growth).
MULTIPLIER = 1.5


def pow2(n: int) -> int:
    """The smallest power of 2 >= n (>= 1)."""
    return 1 << max(int(math.ceil(math.log2(max(int(n), 1)))), 0)


def sized(need: int) -> int:
    """A capacity for an exact ``need``: :data:`MULTIPLIER` times it, rounded up to an eighth of
    its power of 2 (capacities are static shapes: nearby needs share one compiled program)."""
    n = int(math.ceil(need * MULTIPLIER))
    step = max(pow2(n) // 8, MIN_CHUNK)
    return -(-n // step) * step


def cull_capacity(capacity: int, num_views: int) -> int:
    """Culled markers held for a capacity: a quarter of it (markers sit high in the tree, a few
    percent of the emitted pairs in the benchmarks), at least one per view."""
    return int(max(capacity // 4, num_views))


def make_config(tree, num_views: int, capacity: int, cull_backfaces: bool,
                chunk: int | None = None) -> Config:
    """The static :class:`~jaxrtg.lod.engine.Config` of a cut of ``num_views`` views with
    ``capacity`` pairs per buffer (at least one per view)."""
    # passes from a bound on the depth (splits keep at least a quarter of a range per side), so
    # trees of one size share one compiled cut
    m = max(tree.num_surfels, 1)
    depth_bound = int(math.ceil(math.log(m) / math.log(4 / 3))) + 2 if m > 1 else 1
    capacity = max(int(capacity), int(num_views))
    chunk = max(MIN_CHUNK, pow2(chunk or min(CHUNK, pow2(max(capacity, 2)))))
    capacity = capacity + capacity % 2
    return Config(num_views=int(num_views), emit_capacity=int(capacity),
                  cull_capacity=cull_capacity(capacity, num_views),
                  frontier_capacity=int(capacity), chunk=int(chunk),
                  max_passes=int(max(depth_bound, tree.depth)) + 1,
                  cull_backfaces=bool(cull_backfaces))


def home(tr) -> jax.Device:
    """The device of a one-device cut or update: its tree arrays' (``tr``). The buffers the
    calls create are committed to it: a jitted program compiles anew when an argument's
    committedness changes, and a buffer recycled from an earlier call's outputs is committed,
    so a fresh uncommitted one would compile every program twice (the first frame and the
    second). None for arrays spread over several devices (buffers left uncommitted)."""
    devices = tr.sphere.devices()
    return next(iter(devices)) if len(devices) == 1 else None


def fresh_lists(cfg: Config, margin_dtype, device=None) -> Lists:
    """New :class:`~jaxrtg.lod.state.Lists` for ``cfg`` (-1, margins 0 of ``margin_dtype``),
    committed to ``device`` (see :func:`home`)."""
    E, C = cfg.emit_capacity, cfg.cull_capacity

    def ints(n):
        return jnp.full(n, -1, jnp.int32, device=device)

    margins = tuple(jnp.zeros(n, margin_dtype, device=device) for n in (E, C))
    return Lists(ints(E), ints(E), ints(C), ints(C), *margins)


def _finish(st, cfg: Config, tr, outs):
    """Place emitted, pending (on overflow) and culled pairs view-major, into ``outs`` (the
    view, node, culled view and culled node buffers; a cut computes no margins)."""
    K = cfg.num_views
    # a pending (view, row) pair stands for the row's node itself (the virtual root's: the root)
    pend = st.pending(cfg, tr.inner_node)
    pend_count = pend[0][2] + pend[1][2]
    sources = st.sources(cfg, culled=False) + pend
    # (a cut's sources are its passes' pairs, rarely shorter than the passes x views keys)
    ov, on, ocv, ocn = outs
    ev, en, eo, ec = place(sources, K, (ov, on), short=False)
    cv, cn, co, cc = place(st.sources(cfg, culled=True), K, (ocv, ocn), short=False)
    stats = dict(tests=st.tests, passes=st.passes, max_live=st.max_live, pending=pend_count)
    return dict(lists=(ev, en, cv, cn), offsets=eo, count=ec, culled_offsets=co,
                culled_count=cc, overflow=st.over, stats=stats)


@partial(jax.jit, static_argnames=("cfg",), donate_argnames=("ws", "outs"))
def _cut_jit(tr, va, s, num_real, cfg: Config, ws, outs):
    st = bfs(tr, va, s, roots(cfg.num_views, tr), num_real, cfg, ws)
    return _finish(st, cfg, tr, outs), (st.y0, st.y1)


ROOM.watch(_cut_jit)


def run_cut(tr, va, s, num_real, cfg: Config, outs: Lists, device=None) -> dict:
    """One cut program call with a pass workspace from the scratch arena (the pairs go into
    the donated view / node buffers of ``outs``; its margin buffers are not the program's:
    a cut computes none, and a pass-through output could cost a copy, so they are attached
    to the result as they are)."""
    key = ("workspace", cfg, device)
    ws = SCRATCH.take(key, lambda: jax.device_put(workspace(cfg), device or home(tr)))
    out, ws = _cut_jit(tr, va, s, num_real, cfg, ws, tuple(outs[:4]))
    SCRATCH.give(key, ws)
    out["lists"] = Lists(*out["lists"], outs.margin, outs.culled_margin)
    return out


def check_views(views, dtype) -> Views:
    if not isinstance(views, Views):
        raise InputError(f"views must be jaxrtg.lod.Views, got {type(views).__name__}")
    check_points_range("view positions", views.positions, dtype)
    return views


def check_unconsumed(c: Cut, name: str) -> CutState:
    """``c``'s state, refused when it is missing (a multi-device cut) or was consumed."""
    if not isinstance(c, Cut):
        raise InputError(f"{name} must be a jaxrtg.lod.Cut, got {type(c).__name__}")
    if c.state is None:
        raise InputError(f"{name} has no state (a multi-device cut): it cannot be updated or "
                         "reused; recompute it with cut")
    st = c.state
    if st.lists.consumed() or st.spare.consumed():
        raise InputError(f"{name} was consumed by an earlier update or cut(out=...): pass the "
                         "cut that call returned")
    return st


def state_of(cfg: Config, lists: Lists, spare: Lists | None, tree, views, kappa: float = 1.0,
             has_margins: bool = False, wide: bool = False, skip_certificates: bool = False):
    """The :class:`~jaxrtg.lod.state.CutState` of a one-device result (``spare``: the buffers
    it may write over next, kept where they have ``cfg``'s shapes)."""
    if spare is None or not spare.matches(cfg):
        spare = no_buffers(tree.dtype)
    pose = np.concatenate([views.positions, views.directions], 1)
    return CutState(cfg, lists, spare, pose, float(kappa), np.bool_(has_margins),
                    tree.fingerprint, views.kind, views.resolution, np.bool_(wide),
                    np.bool_(skip_certificates))


def cut(tree, views: Views, tau: float = 1.0, *, capacity: int | None = None,
        cull_backfaces: bool = False, strict: bool = True, retry: bool = True,
        devices=None, chunk: int | None = None, out: Cut | None = None) -> Cut:
    """Compute every view's level-of-detail cut through ``tree``.

    Args:
        tree: :class:`~jaxrtg.lod.Tree`.
        views: :class:`~jaxrtg.lod.Views` (positions within
            :func:`~jaxrtg.lod.tree.coordinate_limit` of the origin).
        tau: threshold (> 0): nodes of at most tau pixels are emitted.
        capacity: pairs per buffer (emitted, culled, frontier); default ``out``'s, or, without
            ``out``, the exact need (a stackless count of every view's cut) times 1.5.
        cull_backfaces: also cull nodes whose normal cone faces away from the view.
        strict: on overflow, retry (``retry=True``, with the capacity the exact count needs, in
            one step) or raise :class:`~jaxrtg.CapacityError` (``retry=False``);
            ``strict=False`` returns the valid coarser cut with ``overflow=True``.
        devices: a list of devices to shard the views axis over (tree replicated); results are
            identical to one device (``capacity`` is then per device).
        chunk: frontier pairs per chunk of a pass (tuning; rounded to a power of 2 >= 512).
        out: a one-device :class:`Cut` whose buffers this cut writes over (donated): in a loop
            ``c = cut(tree, views_t, tau, out=c)`` no frame allocates. ``out`` is consumed:
            do not pass it to ``cut`` or ``update`` again.

    Returns:
        :class:`~jaxrtg.lod.Cut`.

    Example:
        >>> c = jaxrtg.lod.cut(tree, views, tau=1.0)          # doctest: +SKIP
        >>> c.node[c.offsets[0]:c.offsets[1]]                 # view 0's cut  # doctest: +SKIP
    """
    t = check_tau(tau)
    views = check_views(views, tree.dtype)
    if out is not None:
        if devices is not None:
            raise InputError("out= reuses a one-device cut's buffers; a multi-device cut "
                             "assembles new arrays: leave out out=")
        ost = check_unconsumed(out, "out")
    K = views.num_views
    cbf = bool(cull_backfaces)
    s = np.asarray(sin_half_angle(t, views.pixel_angle), tree.dtype)
    ndev = 1 if devices is None else len(devices)
    k_local = -(-K // ndev)
    if capacity is not None:
        cap = int(capacity)
        if cap < 1:
            raise InputError(f"capacity must be >= 1, got {capacity}")
    elif out is not None:
        cap = ost.config.emit_capacity
    else:
        cap = sized(needed_capacity(*walk_counts(tree, views, s, cbf)[:2], k_local))
    retries, counted = 0, capacity is None and out is None
    while True:
        cfg = make_config(tree, k_local, cap, cbf, chunk)
        if devices is None:
            if out is not None and ost.spare.matches(cfg):
                outs = ost.spare
            else:
                outs = fresh_lists(cfg, tree.dtype, home(tree.arrays))
            va = views.arrays(tree.dtype)
            res = run_cut(tree.arrays, va, jnp.asarray(s), jnp.int32(K), cfg, outs)
            del outs
            small = jax.device_get({k: res[k] for k in SMALL})
        else:
            parts = _multi_device(tree, views, s, cfg, devices, k_local)
        ROOM.after_call()
        over = bool(small["overflow"]) if devices is None else \
            any(bool(p["overflow"]) for p in parts)
        if not over or not strict:
            if devices is None:
                state = state_of(cfg, res["lists"], out.state.lists if out is not None else None,
                                 tree, views)
                return assemble(res, small, cfg, t, cbf, retries, state)
            res = assemble_devices(parts, cfg, list(np.arange(ndev) * k_local), t, cbf,
                                   retries, K, devices[0])
            for p in parts:  # (assembled into new arrays: the outputs are scratch again)
                SCRATCH.give(p["key"], p["lists"])
            return res
        if not retry:
            raise CapacityError(f"cut needs more than capacity={cfg.emit_capacity} pairs per "
                                "buffer; pass a larger capacity or retry=True")
        if counted:  # (the count and the cut disagree on a float tie: grow)
            cap = pow2(cap * 4)
        else:
            cap = max(sized(needed_capacity(*walk_counts(tree, views, s, cbf)[:2], k_local)),
                      cfg.emit_capacity + 2)
            counted = True
        retries += 1


def _on_device(arrays, device):
    """The tree's arrays on ``device``: on CPU NumPy views placed zero-copy (host devices share
    memory; a copy per call cost more than a small cut), elsewhere a copy."""
    leaves, treedef = jax.tree.flatten(arrays)
    if on_cpu(device) and all(on_cpu(a) for a in leaves):
        leaves = [np.asarray(a) for a in leaves]
    return jax.tree.unflatten(treedef, jax.device_put(leaves, device))


def _multi_device(tree, views: Views, s, cfg: Config, devices, k_local: int) -> list:
    """One cut per device over its contiguous block of ``k_local`` views (the last block padded
    with copies of the last view, which the roots leave out), the tree replicated; each
    result's :data:`~jaxrtg.lod.assemble.SMALL_PARTS` fetched to the host. JAX dispatch is
    asynchronous: the devices run concurrently (on CPU host devices, one core each). Every
    input is placed first: a transfer to a device that is already computing waits for it."""
    K = views.num_views
    # the view arrays once, sliced per device on the host (per-device Views cost two eager
    # conversions and transfers each)
    va_all = {k: v.astype(tree.dtype) for k, v in views.arrays_host().items()}
    inputs = []
    for d, dev in enumerate(devices):
        idx = np.minimum(np.arange(d * k_local, (d + 1) * k_local), K - 1)
        real = np.int32(np.clip(K - d * k_local, 0, k_local))
        va = {k: v[idx] for k, v in va_all.items()}
        key = ("device outputs", cfg, dev)
        inputs.append((_on_device(tree.arrays, dev), jax.device_put((va, s, real), dev), key,
                       SCRATCH.take(key, lambda dev=dev: fresh_lists(cfg, tree.dtype, dev))))
    parts = [run_cut(tr, va, s_d, real, cfg, outs, dev)
             for dev, (tr, (va, s_d, real), _, outs) in zip(devices, inputs)]
    # the small per-device results in one batched transfer (each int() or asarray of a device
    # scalar is a transfer of its own)
    small = jax.device_get([{k: p[k] for k in SMALL_PARTS} for p in parts])
    return [{**p, **h, "key": key} for p, h, (_, _, key, _) in zip(parts, small, inputs)]
