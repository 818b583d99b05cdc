"""CPU peers of the ManyLoDs cut, same criterion and output as ``jaxrtg.lod.cut``.

- :func:`numpy_bfs`: breadth-first over all views at once, one NumPy pass per tree level.
- :func:`numba_dfs`: per-view depth-first traversal with an explicit stack, views spread over
  threads with ``prange`` (the strongest CPU peer). Output goes into per-view slots of a
  capacity given by the caller (like the JAX capacity), then is packed view-major.

Both read the tree and views as float32 NumPy arrays, like the JAX path.
"""

from __future__ import annotations

import math

import numpy as np


def arrays(tree, views, tau):
    """Flat float32/int32 arrays shared by the peers."""
    sph = np.concatenate([np.asarray(tree.center), np.asarray(tree.radius)[:, None]], 1)
    return dict(sph=np.ascontiguousarray(sph, np.float32),
                right=np.ascontiguousarray(tree.right, np.int32),
                left=np.ascontiguousarray(tree.left, np.int32),
                pose=np.ascontiguousarray(np.concatenate([views.positions, views.directions], 1),
                                          np.float32),
                s=np.float32(math.sin(min(tau * views.pixel_angle / 2, math.pi / 2))))


def numpy_bfs(a):
    """Breadth-first cut of every view. Returns (view, node) emitted, (view, node) culled, tests."""
    sph, left, right, pose, s = a["sph"], a["left"], a["right"], a["pose"], a["s"]
    K = pose.shape[0]
    v = np.arange(K, dtype=np.int32)
    n = np.zeros(K, np.int32)
    ev, en, cv, cn = [], [], [], []
    tests = 0
    while v.size:
        tests += v.size
        c = sph[n]
        p = pose[v]
        w = c[:, :3] - p[:, :3]
        r = c[:, 3]
        d = np.sqrt(np.einsum("ij,ij->i", w, w))
        culled = np.einsum("ij,ij->i", w, p[:, 3:]) < -r
        small = (d > r) & (r <= d * s)
        leaf = left[n] < 0
        emit = ~culled & (small | leaf)
        ev.append(v[emit]), en.append(n[emit]), cv.append(v[culled]), cn.append(n[culled])
        ref = ~culled & ~emit
        rv, rn = v[ref], n[ref]
        v = np.repeat(rv, 2)
        n = np.stack([left[rn], right[rn]], 1).reshape(-1)
    ev, en, cv, cn = (np.concatenate(x) for x in (ev, en, cv, cn))
    oe, oc = np.argsort(ev, kind="stable"), np.argsort(cv, kind="stable")
    return (ev[oe], en[oe]), (cv[oc], cn[oc]), tests


_numba_kernel = None


def _kernel():
    global _numba_kernel
    if _numba_kernel is None:
        import numba

        @numba.njit(parallel=True, fastmath=False, cache=False)
        def dfs(sph, left, right, pose, s, cap, out_e, cnt_e, out_c, cnt_c, tests, depth):
            K = pose.shape[0]
            for k in numba.prange(K):
                stack = np.empty(depth + 2, np.int32)
                top = 0
                stack[0] = 0
                ne = 0
                nc = 0
                t = 0
                px, py, pz = pose[k, 0], pose[k, 1], pose[k, 2]
                nx, ny, nz = pose[k, 3], pose[k, 4], pose[k, 5]
                while top >= 0:
                    node = stack[top]
                    top -= 1
                    t += 1
                    wx = sph[node, 0] - px
                    wy = sph[node, 1] - py
                    wz = sph[node, 2] - pz
                    r = sph[node, 3]
                    if wx * nx + wy * ny + wz * nz < -r:
                        if nc < cap:
                            out_c[k, nc] = node
                        nc += 1
                        continue
                    d = math.sqrt(wx * wx + wy * wy + wz * wz)
                    if left[node] < 0 or (d > r and r <= d * s):
                        if ne < cap:
                            out_e[k, ne] = node
                        ne += 1
                        continue
                    # right first so that the left subtree is visited first (pre-order)
                    stack[top + 1] = right[node]
                    stack[top + 2] = left[node]
                    top += 2
                cnt_e[k] = ne
                cnt_c[k] = nc
                tests[k] = t

        @numba.njit(parallel=True, cache=False)
        def pack(out, cnt, offsets, flat):
            for k in numba.prange(out.shape[0]):
                for i in range(cnt[k]):
                    flat[offsets[k] + i] = out[k, i]

        _numba_kernel = (dfs, pack)
    return _numba_kernel


def numba_dfs(a, cap_per_view: int, depth: int, threads: int):
    """Per-view depth-first cut on ``threads`` threads. Returns (node, offsets) emitted,
    (node, offsets) culled, tests; raises if a view needs more than ``cap_per_view``."""
    import numba

    numba.set_num_threads(threads)
    K = a["pose"].shape[0]
    out_e = np.empty((K, cap_per_view), np.int32)
    out_c = np.empty((K, cap_per_view), np.int32)
    cnt_e = np.zeros(K, np.int64)
    cnt_c = np.zeros(K, np.int64)
    tests = np.zeros(K, np.int64)
    dfs, pack = _kernel()
    dfs(a["sph"], a["left"], a["right"], a["pose"], a["s"], cap_per_view, out_e, cnt_e, out_c,
        cnt_c, tests, depth)
    if cnt_e.max() > cap_per_view or cnt_c.max() > cap_per_view:
        raise RuntimeError("numba peer: per-view capacity too small")
    res = []
    for out, cnt in ((out_e, cnt_e), (out_c, cnt_c)):
        off = np.concatenate([[0], np.cumsum(cnt)])
        flat = np.empty(off[-1], np.int32)
        pack(out, cnt, off, flat)
        res.append((flat, off))
    return res[0], res[1], int(tests.sum())
