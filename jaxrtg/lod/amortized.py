"""Amortized updates: refresh a subset of the views, keep the others' cuts (``views_subset``)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxrtg.lod.certify import ITEM_CHUNK
from jaxrtg.lod.cuts import Cut, Pairs, _pow2, make_config
from jaxrtg.lod.engine import Config

__all__ = ["amortized_update"]



def _subset_index(offsets: np.ndarray, sub: np.ndarray):
    """(item indices, subset-local view of each) of the items of views ``sub``."""
    lengths = offsets[sub + 1] - offsets[sub]
    total = int(lengths.sum())
    starts = np.repeat(offsets[sub] - (np.cumsum(lengths) - lengths), lengths)
    return (starts + np.arange(total)).astype(np.int32), \
        np.repeat(np.arange(sub.size, dtype=np.int32), lengths)


def amortized_update(tree, previous: Cut, views, tau, sub, capacity, cbf, strict, retry):
    """Update only the views ``sub``: cut out their items, update them as a K' = |sub| problem,
    and merge back with the other views' unchanged pairs (cost ~ the subset's items plus one
    copy of the rest). None when the merged cut would not fit the previous buffers."""
    K = views.num_views
    e_cap = previous.buffers["view"].shape[0]
    c_cap = previous.buffers["culled_view"].shape[0]
    items = [_subset_index(np.asarray(p.offsets), sub) for p in (previous, previous.culled)]
    ne, nc = items[0][0].size, items[1][0].size
    # the subset problem gets buffers for its own size (pow2 buckets share compilations)
    # (the caller's capacity is for all K views: the subset's is scaled to its own items)
    cap_sub = _pow2(int(max(ne, nc, sub.size) * 1.5) + 64)
    if capacity is not None:
        cap_sub = min(cap_sub, int(capacity))
    scfg = make_config(tree, int(sub.size), cap_sub, cbf)
    lengths = (scfg.emit_capacity, scfg.cull_capacity)
    if ne > lengths[0] or nc > lengths[1]:
        return None
    parts = []
    for pairs, (idx, local), length in zip((previous, previous.culled), items, lengths):
        node = jnp.full(length, -1, jnp.int32).at[:idx.size].set(jnp.asarray(pairs.node)[idx])
        view = jnp.full(length, -1, jnp.int32).at[:idx.size].set(jnp.asarray(local))
        cnt = np.asarray(pairs.count)[sub]
        offs = np.concatenate([[0], np.cumsum(cnt)]).astype(np.int32)
        parts.append((view, node, idx.size, offs, cnt))
    (ev, en, ne, eo, ec), (cv, cn, nc, co, cc) = parts
    pcfg: Config = previous.buffers["cfg"]
    sub_prev = Cut(ev[:ne], en[:ne], jnp.asarray(eo), jnp.asarray(ec),
                   Pairs(cv[:nc], cn[:nc], jnp.asarray(co), jnp.asarray(cc)), False, {},
                   previous.tau, previous.cull_backfaces,
                   {"view": ev, "node": en, "culled_view": cv, "culled_node": cn,
                    "cfg": scfg, "num_nodes": previous.buffers["num_nodes"]})
    from jaxrtg.lod.incremental import update

    new = update(tree, sub_prev, views.take(sub), tau, capacity=cap_sub, cull_backfaces=cbf,
                 strict=strict, retry=retry)
    keep = np.ones(K, bool)
    keep[sub] = False
    out = {}
    for name, old, fresh, cap in (("", previous, new, e_cap),
                                  ("culled_", previous.culled, new.culled, c_cap)):
        counts = np.asarray(old.count).copy()
        counts[sub] = np.asarray(fresh.count)
        offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        if offsets[-1] > cap:
            return None
        v, n = _merge_jit(previous.buffers[name + "view"], previous.buffers[name + "node"],
                          jnp.int32(len(old)), jnp.asarray(old.offsets), jnp.asarray(keep),
                          jnp.asarray(offsets), new.buffers[name + "view"],
                          new.buffers[name + "node"], jnp.int32(len(fresh)),
                          jnp.asarray(sub, jnp.int32), jnp.asarray(fresh.offsets))
        out[name] = (v, n, offsets, counts)
    stats = dict(new.stats, updated_views=int(sub.size))
    total = int(out[""][2][-1]), int(out["culled_"][2][-1])
    (v, n, o, c), (cv2, cn2, co2, cc2) = out[""], out["culled_"]
    buffers = {"view": v, "node": n, "culled_view": cv2, "culled_node": cn2, "cfg": pcfg,
               "num_nodes": tree.num_nodes}
    return Cut(v[:total[0]], n[:total[0]], jnp.asarray(o), jnp.asarray(c),
               Pairs(cv2[:total[1]], cn2[:total[1]], jnp.asarray(co2), jnp.asarray(cc2)),
               bool(new.overflow), stats, tau, cbf, buffers)


@jax.jit
def _merge_jit(old_v, old_n, old_count, old_off, keep, new_off, sub_v, sub_n, sub_count, sub,
               sub_off):
    """The merged view-major list, written chunk by chunk with contiguous stores (no scatter):
    output row j belongs to view v = the run of ``new_off`` holding j (binary search over K+1
    offsets); kept views copy from the previous list, updated views from the subset's."""
    cap = old_v.shape[0]
    cp = ITEM_CHUNK
    i32 = jnp.int32
    K = keep.shape[0]
    local = jnp.zeros(K, i32).at[sub].set(jnp.arange(sub.shape[0], dtype=i32))
    total = new_off[-1]

    def body(c):
        off, out_v, out_n = c
        j = off + jnp.arange(cp, dtype=i32)
        # views of the rows off..off+cp: the first by binary search, then +1 at each view start
        # inside the chunk (a K-element scatter and a chunk prefix sum, not a search per row)
        v0 = jnp.searchsorted(new_off, off, side="right").astype(i32) - 1
        starts = new_off[1:] - off
        starts = jnp.where((starts > 0) & (starts < cp), starts, cp)  # (negative would wrap)
        marks = jnp.zeros(cp, i32).at[starts].add(1, mode="drop")
        marks = marks.at[0].set(0)
        v = jnp.clip(v0 + jnp.cumsum(marks), 0, K - 1)
        rank = j - new_off[v]
        src_old = jnp.clip(old_off[v] + rank, 0, cap - 1)
        src_sub = jnp.clip(sub_off[local[v]] + rank, 0, sub_n.shape[0] - 1)
        ok = j < total
        n = jnp.where(keep[v], old_n[src_old], sub_n[src_sub])
        out_v = lax.dynamic_update_slice(out_v, jnp.where(ok, v, -1), (off,))
        out_n = lax.dynamic_update_slice(out_n, jnp.where(ok, n, -1), (off,))
        return off + cp, out_v, out_n

    init = (jnp.int32(0), jnp.full(cap + cp, -1, i32), jnp.full(cap + cp, -1, i32))
    _, out_v, out_n = lax.while_loop(lambda c: c[0] < total, body, init)
    return out_v[:cap], out_n[:cap]
