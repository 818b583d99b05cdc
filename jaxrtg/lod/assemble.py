"""A :class:`~jaxrtg.lod.Cut` from the outputs of the cut or update programs.

One device: the cut's pairs are prefixes of the program's capacity-sized output buffers (on
CPU zero-copy NumPy views of them, placed in one call: copying the prefixes cost more than
placing them). Several devices: the per-device prefixes concatenated view-major on the first.
"""

from __future__ import annotations

import jax
import numpy as np

from jaxrtg.lod.engine import Config
from jaxrtg.lod.state import Cut, CutState, Pairs

__all__ = ["SMALL", "SMALL_PARTS", "assemble", "assemble_devices", "on_cpu"]

#: The small results of a one-device program, fetched to the host in one transfer.
SMALL = ("overflow", "stats", "offsets", "culled_offsets")
#: The small results of each device's program in a multi-device cut.
SMALL_PARTS = ("overflow", "stats", "count", "culled_count")


def on_cpu(x) -> bool:
    """Whether ``x`` (a device or a fully addressable array) lives in host memory."""
    if isinstance(x, jax.Array):
        return x.is_fully_addressable and all(d.platform == "cpu" for d in x.devices())
    return x is not None and x.platform == "cpu"


def _prefixes(lists) -> list:
    """:class:`Pairs` of (view, node, offsets, counts, total) buffers: their prefixes. On CPU
    without a copy: NumPy views of the buffers, placed zero-copy, all in one call (each
    placement has a fixed cost)."""
    bufs = [b for v, n, _, _, _ in lists for b in (v, n)]
    if all(on_cpu(b) for b in bufs):
        views = [np.asarray(b)[:t] for v, n, _, _, t in lists for b, t in ((v, t), (n, t))]
        placed = jax.device_put(views, next(iter(bufs[0].devices())))
    else:
        placed = [b[:t] for v, n, _, _, t in lists for b in (v, n)]
    return [Pairs(placed[2 * i], placed[2 * i + 1], off, cnt)
            for i, (_, _, off, cnt, _) in enumerate(lists)]


def _stats(stats: dict, cfg: Config, retries: int) -> dict:
    st = {k: int(v) for k, v in stats.items()}
    st.update(capacity=cfg.emit_capacity, retries=retries, chunk=cfg.chunk)
    return st


def _required(emitted: int, culled: int, max_live: int, num_views: int) -> int:
    """The smallest capacity that holds a cut (culled markers get a quarter of it)."""
    return int(max(emitted, max_live, num_views, 4 * culled if culled > num_views else 0))


def assemble(res: dict, small: dict, cfg: Config, tau: float, cull_backfaces: bool,
             retries: int, state: CutState, extra_stats: dict | None = None) -> Cut:
    """The :class:`Cut` of one device's program result ``res`` (``small``: its :data:`SMALL`
    entries on the host), owning the buffers of ``state``."""
    ne, nc = int(small["offsets"][-1]), int(small["culled_offsets"][-1])
    lists = res["lists"]
    em, cu = _prefixes([(lists.view, lists.node, res["offsets"], res["count"], ne),
                        (lists.culled_view, lists.culled_node, res["culled_offsets"],
                         res["culled_count"], nc)])
    stats = _stats(small["stats"], cfg, retries)
    over = bool(small["overflow"])
    if not over:
        stats["required_capacity"] = _required(ne, nc, stats["max_live"], cfg.num_views)
    stats.update(extra_stats or {})
    return Cut(em.view, em.node, em.offsets, em.count, cu, over, stats, tau,
               bool(cull_backfaces), state)


def assemble_devices(parts, cfg: Config, view_base, tau, cull_backfaces, retries,
                     num_views: int, device) -> Cut:
    """The :class:`Cut` of per-device results ``parts`` (with their :data:`SMALL_PARTS` on the
    host; device d's views start at ``view_base[d]``), concatenated on ``device``."""
    K = num_views
    em = _concat(parts, "", "count", view_base, K, device)
    cu = _concat(parts, "culled_", "culled_count", view_base, K, device)
    stats = {k: int(sum(int(p["stats"][k]) for p in parts)) for k in parts[0]["stats"]}
    stats["passes"] = max(int(p["stats"]["passes"]) for p in parts)
    stats["max_live"] = max(int(p["stats"]["max_live"]) for p in parts)
    stats.update(capacity=cfg.emit_capacity, retries=retries, chunk=cfg.chunk,
                 devices=len(parts))
    over = any(bool(p["overflow"]) for p in parts)
    if not over:
        # the largest buffer any device needed (capacity is per device)
        stats["required_capacity"] = max(
            _required(int(np.sum(p["count"])), int(np.sum(p["culled_count"])),
                      int(p["stats"]["max_live"]), cfg.num_views) for p in parts)
    return Cut(em.view, em.node, em.offsets, em.count, cu, over, stats, tau,
               bool(cull_backfaces), None)


def _concat(parts, pre: str, ckey: str, view_base, K, device) -> Pairs:
    """Per-device pairs concatenated view-major on ``device`` (device d holds views from
    view_base[d]); each part's valid prefix is cut on its own device first."""
    def buf(p, name):
        return getattr(p["lists"], pre + name)

    cnts = [np.asarray(p[ckey]) for p in parts]
    totals = [int(c.sum()) for c in cnts]
    cnt = np.concatenate(cnts)[:K].astype(np.int32)
    off = np.concatenate([[0], np.cumsum(cnt)]).astype(np.int32)
    if on_cpu(device) and all(on_cpu(buf(p, "view")) for p in parts):
        # host devices share memory: concatenate NumPy views of the buffers and place the
        # result once (eager slices, adds and cross-device copies cost more)
        v, nd = np.empty(sum(totals), np.int32), np.empty(sum(totals), np.int32)
        at = 0
        for p, b, n in zip(parts, view_base, totals):
            np.add(np.asarray(buf(p, "view"))[:n], np.int32(b), out=v[at:at + n])
            nd[at:at + n] = np.asarray(buf(p, "node"))[:n]
            at += n
        return Pairs(*jax.device_put((v, nd, off, cnt), device))
    vs, ns = [], []
    for p, base, total in zip(parts, view_base, totals):
        vs.append(jax.device_put(buf(p, "view")[:total] + np.int32(base), device))
        ns.append(jax.device_put(buf(p, "node")[:total], device))
    return Pairs(jax.numpy.concatenate(vs), jax.numpy.concatenate(ns),
                 jax.device_put(off, device), jax.device_put(cnt, device))
