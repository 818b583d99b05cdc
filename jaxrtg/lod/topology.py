"""The tree's topology on the host: LBVH by Morton codes, depth-first pre-order node ids.

Surfels are sorted by 63-bit Morton codes (21 bits per axis) and ranges are split level by
level, all in parallel, at the highest differing code bit, clamped to the middle half of the
range so that the depth stays below log_{4/3} M + 2. Node ids are depth-first pre-order: a
node's subtree is the id range ``[i, i + size[i])``, its left child is ``i + 1``.
"""

from __future__ import annotations

import hashlib

import numpy as np

__all__ = ["topology", "topology_key"]


def _morton(points: np.ndarray) -> np.ndarray:
    """63-bit Morton codes (21 bits per axis) of points in their bounding box."""
    lo = points.min(axis=0)
    extent = np.maximum(points.max(axis=0) - lo, 1e-30)
    q = np.clip(((points - lo) / extent.max() * (2**21 - 1)), 0, 2**21 - 1).astype(np.uint64)

    def spread(x):
        x = x & np.uint64(0x1FFFFF)
        x = (x | (x << np.uint64(32))) & np.uint64(0x1F00000000FFFF)
        x = (x | (x << np.uint64(16))) & np.uint64(0x1F0000FF0000FF)
        x = (x | (x << np.uint64(8))) & np.uint64(0x100F00F00F00F00F)
        x = (x | (x << np.uint64(4))) & np.uint64(0x10C30C30C30C30C3)
        x = (x | (x << np.uint64(2))) & np.uint64(0x1249249249249249)
        return x

    return (spread(q[:, 0]) << np.uint64(2)) | (spread(q[:, 1]) << np.uint64(1)) | spread(q[:, 2])


def _split(codes: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """LBVH split of sorted-code ranges [lo, hi): where the highest differing Morton bit flips,
    clamped to the middle half of the range so that depth stays O(log M)."""
    n = hi - lo
    a = codes[lo]
    b = codes[hi - 1]
    diff = a ^ b
    # highest differing bit; ranges of equal codes split at the middle
    hb = np.zeros(lo.shape, np.uint64)
    nz = diff != 0
    hb[nz] = np.uint64(1) << np.floor(np.log2(diff[nz].astype(np.float64))).astype(np.uint64)
    # float64 log2 can round up for values near a power of two: fix to the true highest bit
    over = nz & (hb > diff)
    hb[over] >>= np.uint64(1)
    prefix = a & ~(hb - np.uint64(1)) & ~hb
    split = np.searchsorted(codes, prefix | hb, side="left").astype(np.int64)
    split = np.where(nz, split, lo + n // 2)
    quarter = np.maximum(n // 4, 1)
    return np.clip(split, lo + quarter, hi - quarter)


def topology(points: np.ndarray, leaf_size: int) -> dict:
    """The tree's topology arrays (see :class:`~jaxrtg.lod.Tree`) for (M, 3) float64 ``points``
    and leaves of at most ``leaf_size`` surfels, plus ``key``, its fingerprint."""
    codes = _morton(points)
    order = np.argsort(codes, kind="stable")
    codes = codes[order]
    m = points.shape[0]
    # breadth-first construction, one level at a time, every range split in parallel
    lo_levels, hi_levels, par_levels = [np.array([0])], [np.array([m])], [np.array([-1])]
    while True:
        lo, hi = lo_levels[-1], hi_levels[-1]
        inner = (hi - lo) > leaf_size
        if not inner.any():
            break
        li, hi_i = lo[inner], hi[inner]
        s = _split(codes, li, hi_i)
        base = sum(x.size for x in lo_levels[:-1])
        parents = base + np.flatnonzero(inner)
        lo_levels.append(np.stack([li, s], 1).ravel())
        hi_levels.append(np.stack([s, hi_i], 1).ravel())
        par_levels.append(np.repeat(parents, 2))
    lo_b = np.concatenate(lo_levels)
    hi_b = np.concatenate(hi_levels)
    par_b = np.concatenate(par_levels)
    lvl_b = np.concatenate([np.full(x.size, i) for i, x in enumerate(lo_levels)])
    nb = lo_b.size
    # children in BFS numbering: the two nodes whose parent is b, left first
    left_b = np.full(nb, -1, np.int64)
    kids = np.flatnonzero(par_b >= 0)
    left_b[par_b[kids[::2]]] = kids[::2]
    # subtree sizes bottom-up, then pre-order ids top-down, level by level
    size_b = np.ones(nb, np.int64)
    starts = np.cumsum([0] + [x.size for x in lo_levels])
    for lv in range(len(lo_levels) - 1, 0, -1):
        idx = np.arange(starts[lv], starts[lv + 1])
        np.add.at(size_b, par_b[idx], size_b[idx])
    pre = np.zeros(nb, np.int64)
    for lv in range(len(lo_levels) - 1):
        idx = np.arange(starts[lv], starts[lv + 1])
        idx = idx[left_b[idx] >= 0]
        lb = left_b[idx]
        pre[lb] = pre[idx] + 1
        pre[lb + 1] = pre[idx] + 1 + size_b[lb]
    def perm(x):
        out = np.empty_like(x)
        out[pre] = x
        return out
    parent = np.where(par_b >= 0, pre[np.maximum(par_b, 0)], -1)
    left = np.where(left_b >= 0, pre[np.maximum(left_b, 0)], -1)
    right = np.where(left_b >= 0, pre[np.maximum(left_b + 1, 0) % nb], -1)
    first, count = lo_b, hi_b - lo_b
    t = {k: perm(v).astype(np.int32) for k, v in dict(
        parent=parent, left=left, right=right, level=lvl_b, size=size_b, first=first,
        count=count).items()}
    t["leaf_surfel"] = np.where(t["left"] < 0, order[t["first"]], -1).astype(np.int32)
    t["order"] = order.astype(np.int32)
    t["level_nodes"] = np.argsort(t["level"], kind="stable").astype(np.int32)
    t["level_offsets"] = np.searchsorted(t["level"][t["level_nodes"]],
                                         np.arange(len(lo_levels) + 1)).astype(np.int32)
    t["inner_nodes"], t["inner_rank"] = _inner_order(t["left"], t["level_nodes"])
    t["key"] = topology_key(t["parent"], t["order"], leaf_size)
    return t


def _inner_order(left: np.ndarray, level_nodes: np.ndarray):
    """(inner node ids in level order (I,), row of every node in that order (N,), -1 for
    leaves): the rows of the expansion table (:mod:`jaxrtg.lod.expansion`)."""
    inner = level_nodes[left[level_nodes] >= 0].astype(np.int32)
    rank = np.full(left.shape[0], -1, np.int32)
    rank[inner] = np.arange(inner.size, dtype=np.int32)
    return inner, rank


def topology_key(parent: np.ndarray, order: np.ndarray, leaf_size: int) -> str:
    """A fingerprint of a topology: a hash of its parent array, surfel order and leaf size (the
    rest of the topology follows from them)."""
    h = hashlib.blake2b(digest_size=12)
    for a in (np.ascontiguousarray(parent, np.int32), np.ascontiguousarray(order, np.int32)):
        h.update(a.tobytes())
    h.update(str(int(leaf_size)).encode())
    return h.hexdigest()
