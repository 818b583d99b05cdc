"""``update``: the cut of moved views / a new tau / a refitted tree, from the previous cut.

The host side: checks, which buffers the update program reads and writes (it consumes the
previous cut, see :mod:`jaxrtg.lod.state`), whether certificates apply, retries, and the
amortized path (``views_subset``: a subset's items cut out, updated as a problem of their own
and merged back). The program itself is :mod:`jaxrtg.lod.update_kernel`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.errors import CapacityError, InputError
from jaxrtg.lod.assemble import SMALL, assemble
from jaxrtg.lod.certify import ITEM_CHUNK, choose_kappa, suspect_capacity, view_motion
from jaxrtg.lod.criterion import check_tau, sin_half_angle
from jaxrtg.lod.cuts import check_unconsumed, check_views, cut, fresh_lists, home, make_config, \
    pow2, sized, state_of
from jaxrtg.lod.engine import Config, workspace
from jaxrtg.lod.resources import ROOM, SCRATCH
from jaxrtg.lod.sizing import needed_capacity, walk_counts
from jaxrtg.lod.state import Cut, CutState, Lists, Pairs, no_buffers
from jaxrtg.lod.update_kernel import merge_jit, seed_rows, update_jit

__all__ = ["update"]

ROOM.watch(update_jit)


def update(tree, previous: Cut, views, tau: float | None = None, *, views_subset=None,
           capacity: int | None = None, cull_backfaces: bool | None = None,
           strict: bool = True, retry: bool = True) -> Cut:
    """The cut for new ``views`` / ``tau`` / refitted ``tree``, from the previous frame's cut.

    Exactly equal (per view, as sets) to ``cut(tree, views, tau)``. With ``views_subset``
    (indices), only those views are updated and the others keep their previous cut (amortized
    updates, see :func:`~jaxrtg.lod.round_robin`).

    ``previous`` is consumed (its buffers are handed to the result, which writes the next frame
    over them): pass it to ``update`` once, as in the frame loop

        c = lod.cut(tree, views_0, tau)
        for views_t in frames:
            c = lod.update(tree, c, views_t)

    Its pairs stay readable while held; passing it again raises :class:`~jaxrtg.InputError`.

    Args:
        tree: the tree of ``previous`` or a :func:`~jaxrtg.lod.refit` of it (same topology).
        previous: a one-device :class:`~jaxrtg.lod.Cut` from :func:`cut` or :func:`update`
            with as many views as ``views``.
        views: the new :class:`~jaxrtg.lod.Views`.
        tau: new threshold; default ``previous.tau``.
        views_subset: indices of the views to update (the others keep their pairs).
        capacity: pairs per buffer; default the previous one (grown on overflow to the exact
            need in one step).
        cull_backfaces: default ``previous.cull_backfaces``.
        strict, retry: as in :func:`~jaxrtg.lod.cut`; on overflow with ``strict=False`` the result
            is a fresh coarser ``cut(..., strict=False)``, flagged ``overflow=True``.

    Returns:
        :class:`~jaxrtg.lod.Cut`; ``stats`` adds expanded and collapsed items, certified (items
        kept untested), appended (the most rows of one appended region: new emitted items, new
        culled markers, items to expand) and certified_update.

    Example:
        >>> c = jaxrtg.lod.cut(tree, views, 1.0)                     # doctest: +SKIP
        >>> c = jaxrtg.lod.update(tree, c, moved_views)              # doctest: +SKIP
    """
    views = check_views(views, tree.dtype)
    st = check_unconsumed(previous, "previous")
    t = previous.tau if tau is None else check_tau(tau)
    cbf = previous.cull_backfaces if cull_backfaces is None else bool(cull_backfaces)
    K = views.num_views
    if len(previous.count) != K:
        raise InputError(f"previous cut has {len(previous.count)} views, views has {K}")
    if st.tree.topology != tree.fingerprint.topology:
        raise InputError("tree is not the previous cut's tree or a refit of it: update needs "
                         "the same topology")
    if capacity is not None and int(capacity) < 1:
        raise InputError(f"capacity must be >= 1, got {capacity}")
    active = np.ones(K, bool)
    if views_subset is not None:
        idx = np.asarray(views_subset).reshape(-1)
        bad = (idx < -K) | (idx >= K)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InputError(f"views_subset indices must be in [0, {K}): views_subset[{i}] is "
                             f"{idx[i]}")
        sub = np.unique(idx % K)
        if sub.size < K:
            res = _amortized(tree, previous, st, views, t, sub, capacity, cbf, strict, retry)
            if res is not None:
                return res
            # the merged cut does not fit the previous buffers: masked full update below
            active[:] = False
            active[sub] = True
    return _update(tree, previous, st, views, t, cbf, active, capacity, strict, retry)


def _update(tree, previous: Cut, st: CutState, views, tau: float, cbf: bool,
            active: np.ndarray, capacity, strict: bool, retry: bool,
            extra_stats: dict | None = None) -> Cut:
    K = views.num_views
    s = np.asarray(sin_half_angle(tau, views.pixel_angle), tree.dtype)
    cap = st.config.emit_capacity if capacity is None else int(capacity)
    pose = np.concatenate([views.positions, views.directions], 1)
    root = tree.root_sphere
    spare = st.spare  # (donated to the first call)
    # (the previous update needed the wide program: start there, see CutState.wide)
    wide, counted, retries = bool(st.wide), False, 0
    # (set when the suspects outgrew their buffer, or would have: CutState.skip_certificates)
    uncertified = bool(st.skip_certificates)
    while True:
        cfg = make_config(tree, K, cap, cbf)
        # seeds to expand fit the frontier buffer: it holds as many pairs as the previous cut
        cfg = cfg._replace(frontier_capacity=max(cfg.frontier_capacity,
                                                 st.config.frontier_capacity))
        if len(previous) <= cfg.emit_capacity and len(previous.culled) <= cfg.cull_capacity:
            same_shape = st.lists.matches(cfg)
            certified = not uncertified and _certifiable(st, previous, tree, views, tau, cbf,
                                                         active, same_shape)
            # (uncertified: fresh margins, weighted for motion like this frame's; any weight is
            # valid; the motion then only predicts whether next frame's suspects fit)
            kappa = st.kappa if certified else choose_kappa(st.pose, pose, root[:3], root[3])
            motion = view_motion(st.pose, pose, root[:3], root[3], kappa)
            lists = st.lists if same_shape else _resized(previous, cfg, home(tree.arrays))
            outs = _outputs(spare, cfg, tree.dtype, home(tree.arrays))
            spare = None
            out = _run(tree, views, s, lists, previous, active, motion, kappa, cfg, certified,
                       cfg.frontier_capacity if wide else seed_rows(cfg), outs)
            del outs
            small = jax.device_get({k: out[k] for k in SMALL + ("retry_wide",
                                                                 "retry_uncertified",
                                                                 "crowded")})
            if not bool(small["overflow"]):
                # wide again next frame while the items to expand outgrow the frame loop's buffer
                again = wide and int(small["stats"]["appended"]) > seed_rows(cfg)
                state = state_of(cfg, out["lists"], st.lists, tree, views, kappa, True, again,
                                 bool(small["crowded"]))
                return assemble(out, small, cfg, tau, cbf, retries, state,
                                {"certified_update": certified, **(extra_stats or {})})
            spare = out["lists"]  # (nobody else holds them: the next try writes over them)
            redo = False
            if certified and bool(small["retry_uncertified"]):
                # too many suspects: the same capacity, every item tested
                uncertified = redo = True
            if not wide and bool(small["retry_wide"]):
                # more appended items than the frame loop's program holds: the same capacity in
                # the wide one (a second compiled program)
                wide = redo = True
            if redo:
                continue
        if not strict:
            return cut(tree, views, tau, capacity=cap, cull_backfaces=cbf, strict=False)
        if not retry:
            raise CapacityError(f"update needs more than capacity={cap} pairs per buffer")
        if counted:  # (the count and the update disagree on a float tie: grow)
            cap = pow2(cap * 4)
        else:
            need = needed_capacity(*walk_counts(tree, views, s, cbf)[:2], K)
            cap, counted = max(sized(need), cfg.emit_capacity + 2), True
        retries += 1


def _run(tree, views, s, lists: Lists, previous: Cut, active, motion, kappa, cfg: Config,
         certified: bool, x_rows: int, outs: Lists) -> dict:
    """One update program call, its workspace and temporaries from the scratch arena."""
    fdt, dev = tree.dtype, home(tree.arrays)
    # (new buffers committed to the tree's device, as recycled ones are: see cuts.home)
    wkey, skey = ("workspace", cfg, None), ("update scratch", cfg, fdt.name)
    ws = SCRATCH.take(wkey, lambda: jax.device_put(workspace(cfg), dev))
    scratch = SCRATCH.take(skey, lambda: _scratch(cfg, fdt, dev))
    # the host inputs in one transfer (each transfer has a fixed cost; the device arrays are
    # passed as they are)
    va = {k: np.asarray(v, fdt) for k, v in views.arrays_host().items()}
    va, small = jax.device_put((va, (s, active, motion.astype(fdt), np.asarray(kappa, fdt),
                                     np.bool_(certified))))
    prev = dict(lists=lists, count_e=jnp.int32(len(previous)),
                count_c=jnp.int32(len(previous.culled)), offsets=previous.offsets,
                culled_offsets=previous.culled.offsets)
    out, ws, scratch = update_jit(tree.arrays, va, small[0], prev, *small[1:], cfg, x_rows,
                                  ws, outs, scratch)
    ROOM.after_call()
    SCRATCH.give(wkey, ws)
    SCRATCH.give(skey, scratch)
    return out


def _outputs(spare: Lists | None, cfg: Config, dtype, device) -> Lists:
    """The update's output lists: ``spare``'s buffers where they have ``cfg``'s shapes, else
    new ones on ``device``."""
    if spare is None or not spare.matches(cfg):
        return fresh_lists(cfg, dtype, device)
    return spare


def _scratch(cfg: Config, dtype, device=None) -> dict:
    """The update's capacity-sized temporaries for ``cfg`` (contents ignored): margins by row
    and the suspects' view, node and row (certified or not: one program's inputs)."""
    # (margins by row of both lists in one buffer: the emitted items', then the culled markers')
    specs = {"dm": (cfg.emit_capacity + cfg.cull_capacity + 2 * ITEM_CHUNK, dtype)}
    for pre, rows in (("", cfg.emit_capacity), ("culled_", cfg.cull_capacity)):
        n = suspect_capacity(rows)
        specs.update({pre + "sus_view": (n, jnp.int32), pre + "sus_node": (n, jnp.int32),
                      pre + "sus_pos": (n, jnp.int32)})
    return {k: jnp.zeros(n, dt, device=device) for k, (n, dt) in specs.items()}


def _certifiable(st: CutState, previous: Cut, tree, views, tau: float, cull_backfaces: bool,
                 active: np.ndarray, same_shape: bool) -> bool:
    """Whether the previous items' margins (see :mod:`jaxrtg.lod.certify`) apply: they come from
    an update of hemisphere views of the same resolution, tau and tree (its fingerprint: a
    refit has other node data), without back-face culling, all views updated, buffers of the
    same shape."""
    return (bool(st.has_margins) and same_shape and bool(active.all())
            and not cull_backfaces and not previous.cull_backfaces and tau == previous.tau
            and st.tree == tree.fingerprint and views.kind == "hemisphere"
            and st.kind == "hemisphere" and views.resolution == st.resolution)


def _resized(previous: Cut, cfg: Config, device) -> Lists:
    """The previous pairs padded / cut to the list shapes of ``cfg`` (-1 past the end)."""
    def fit(x, n):
        x = x[:n]
        return jnp.concatenate([x, jnp.full(n - x.shape[0], -1, jnp.int32)])

    e, c = cfg.emit_capacity, cfg.cull_capacity
    # (margins are not read: the previous ones do not apply to other shapes)
    return Lists(fit(previous.view, e), fit(previous.node, e), fit(previous.culled.view, c),
                 fit(previous.culled.node, c),
                 jnp.zeros(e, previous.state.lists.margin.dtype, device=device),
                 jnp.zeros(c, previous.state.lists.margin.dtype, device=device))


# ----------------------------------------------------------------------------- amortized


def _subset_index(offsets: np.ndarray, sub: np.ndarray):
    """(item indices, subset-local view of each) of the items of views ``sub``."""
    lengths = offsets[sub + 1] - offsets[sub]
    total = int(lengths.sum())
    starts = np.repeat(offsets[sub] - (np.cumsum(lengths) - lengths), lengths)
    return (starts + np.arange(total)).astype(np.int32), \
        np.repeat(np.arange(sub.size, dtype=np.int32), lengths)


def _amortized(tree, previous: Cut, st: CutState, views, tau, sub, capacity, cbf, strict,
               retry) -> Cut | None:
    """Update only the views ``sub``: cut out their items, update them as a K' = |sub| problem,
    and merge back with the other views' unchanged pairs (cost ~ the subset's items plus one
    copy of the rest). None when the merged cut would not fit the previous buffers."""
    K = views.num_views
    items = [_subset_index(np.asarray(p.offsets), sub) for p in (previous, previous.culled)]
    ne, nc = items[0][0].size, items[1][0].size
    # the subset problem gets buffers for its own size (pow2 buckets share compilations)
    # (the caller's capacity is for all K views: the subset's is scaled to its own items)
    cap_sub = pow2(int(max(ne, nc, sub.size) * 1.5) + 64)
    if capacity is not None:
        cap_sub = min(cap_sub, int(capacity))
    scfg = make_config(tree, int(sub.size), cap_sub, cbf)
    if ne > scfg.emit_capacity or nc > scfg.cull_capacity:
        return None
    parts = []
    for pairs, (idx, local), length in zip((previous, previous.culled), items,
                                           (scfg.emit_capacity, scfg.cull_capacity)):
        node = jnp.full(length, -1, jnp.int32).at[:idx.size].set(jnp.asarray(pairs.node)[idx])
        view = jnp.full(length, -1, jnp.int32).at[:idx.size].set(jnp.asarray(local))
        cnt = np.asarray(pairs.count)[sub]
        offs = np.concatenate([[0], np.cumsum(cnt)]).astype(np.int32)
        parts.append((view, node, idx.size, jnp.asarray(offs), jnp.asarray(cnt)))
    (ev, en, ne, eo, ec), (cv, cn, nc, co, cc) = parts
    # the subset problem's outputs are scratch (merged into new arrays below)
    okey = ("subset outputs", scfg)
    # (its margins are not read, has_margins is False: zeros of their shapes, kept for reuse)
    mkey = ("subset margins", scfg, tree.dtype.name)
    dev = home(tree.arrays)
    zeros = SCRATCH.take(mkey, lambda: tuple(jnp.zeros(n, tree.dtype, device=dev) for n in
                                             (scfg.emit_capacity, scfg.cull_capacity)))
    sub_state = CutState(scfg, Lists(ev, en, cv, cn, *zeros),
                         SCRATCH.take(okey, lambda: no_buffers(tree.dtype)), st.pose[sub], 1.0,
                         np.bool_(False), st.tree, st.kind, st.resolution)
    sub_prev = Cut(ev[:ne], en[:ne], eo, ec, Pairs(cv[:nc], cn[:nc], co, cc), False, {},
                   previous.tau, previous.cull_backfaces, sub_state)
    new = _update(tree, sub_prev, sub_state, views.take(sub), tau, cbf, np.ones(sub.size, bool),
                  cap_sub, strict, retry, {"updated_views": int(sub.size)})
    SCRATCH.give(mkey, zeros)
    keep = np.ones(K, bool)
    keep[sub] = False
    out = {}
    for name, old, fresh, cap in (("", previous, new, st.config.emit_capacity),
                                  ("culled_", previous.culled, new.culled,
                                   st.config.cull_capacity)):
        counts = np.asarray(old.count).copy()
        counts[sub] = np.asarray(fresh.count)
        offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        if offsets[-1] > cap:
            return None
        v, n = merge_jit(getattr(st.lists, name + "node"), jnp.asarray(old.offsets),
                         jnp.asarray(keep), jnp.asarray(offsets),
                         getattr(new.state.lists, name + "node"), jnp.asarray(sub, jnp.int32),
                         jnp.asarray(fresh.offsets))
        out[name] = (v, n, offsets, counts)
    if new.state is not None:
        SCRATCH.give(("subset outputs", new.state.config), new.state.lists)
    (v, n, o, c), (cv2, cn2, co2, cc2) = out[""], out["culled_"]
    pose = st.pose.copy()
    pose[sub] = np.concatenate([views.positions[sub], views.directions[sub]], 1)
    # no margins (the kept views' items have none for this frame's pose): the buffers of the
    # margins of the cut two frames back (nobody holds them), else new ones
    margins = (st.spare.margin, st.spare.culled_margin) if st.spare.matches(st.config) else \
        tuple(jnp.zeros(n, tree.dtype, device=dev) for n in (st.config.emit_capacity,
                                                             st.config.cull_capacity))
    state = CutState(st.config, Lists(v, n, cv2, cn2, *margins), st.lists,
                     pose, 1.0, np.bool_(False), tree.fingerprint, views.kind, views.resolution)
    total = int(o[-1]), int(co2[-1])
    # (offsets and counts committed, as an update's are: the next update's inputs)
    o, c, co2, cc2 = jax.device_put((o, c, co2, cc2), dev)
    return Cut(v[:total[0]], n[:total[0]], o, c, Pairs(cv2[:total[1]], cn2[:total[1]], co2, cc2),
               bool(new.overflow), new.stats, tau, cbf, state)
