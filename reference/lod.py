"""Reference ManyLoDs cut and update: readable per-view traversals in NumPy / Python.

Same criterion, signatures and output as :func:`jaxrtg.lod.cut` and :func:`jaxrtg.lod.update`
(within a view, pairs here are in depth-first order or, for an update, previous order then new;
the fast path keeps breadth-first order, so compare per view as sets). The options that size or
place the fast path's buffers (``capacity``, ``strict``, ``retry``, ``devices``, ``chunk``,
``out``) are accepted so that a test can call either; the reference has no buffers and never
overflows. Never imports jit code: it reads the tree's arrays with ``np.asarray`` only.
"""

from __future__ import annotations

import math
import sys
from types import SimpleNamespace

import numpy as np

REFINE, EMIT, CULL = 0, 1, 2


def _view_arrays(views):
    pos = np.asarray(views.positions, np.float64)
    axis = np.asarray(views.directions, np.float64)
    planes = views.frustum_normals() if views.kind == "pinhole" else None
    return pos, axis, planes


def classify_one(tree_np, p, n, planes, s, node, cull_backfaces):
    """Code of one node seen from one view (the criterion of jaxrtg.lod.criterion)."""
    c = tree_np["center"][node]
    r = tree_np["radius"][node]
    w = c - p
    d = math.sqrt(float(w @ w))
    culled = float(w @ n) < -r
    if planes is not None:
        culled = culled or bool(np.any(planes @ w < -r))
    if cull_backfaces and d > 0:
        alpha = math.asin(min(r / d, 1.0))
        ta = tree_np["cone_angle"][node] + alpha
        toward = float(tree_np["cone_axis"][node] @ (-w)) / d
        culled = culled or (ta < math.pi / 2 and toward < -math.sin(ta))
    if culled:
        return CULL
    small = d > r and r <= d * s
    if small or tree_np["left"][node] < 0:
        return EMIT
    return REFINE


def _tree_np(tree) -> dict:
    return {k: np.asarray(getattr(tree, k)) for k in
            ("center", "radius", "cone_axis", "cone_angle", "left", "right")}


def _sin_half(tau: float, views) -> float:
    return math.sin(min(tau * views.pixel_angle / 2, math.pi / 2))


def _traverse(tn, code_of, node, emitted, culled) -> int:
    """Emit ``node`` when small or a leaf, skip it when culled, else recurse into both
    children; returns the tests made."""
    code = code_of(node)
    if code == CULL:
        culled.append(node)
    elif code == EMIT:
        emitted.append(node)
    else:
        return 1 + sum(_traverse(tn, code_of, int(tn[k][node]), emitted, culled)
                       for k in ("left", "right"))
    return 1


def cut(tree, views, tau: float = 1.0, *, capacity=None, cull_backfaces: bool = False,
        strict: bool = True, retry: bool = True, devices=None, chunk=None, out=None):
    """Per-view recursive traversal: emit a node when it is small or a leaf, skip it when culled,
    otherwise recurse into both children.

    Returns a namespace with ``view``, ``node``, ``offsets``, ``count`` (NumPy int32), ``culled``
    (namespace of the same four for culled markers), ``stats`` (``tests`` per view), ``tau``
    and ``cull_backfaces``.
    """
    tn = _tree_np(tree)
    s = _sin_half(tau, views)
    pos, axis, planes = _view_arrays(views)
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10 * tree.depth + 100))
    emitted, culled, tests = [], [], []
    for k in range(views.num_views):
        pl = None if planes is None else planes[k]
        em, cu = [], []

        def code_of(node):
            return classify_one(tn, pos[k], axis[k], pl, s, node, cull_backfaces)

        tests.append(_traverse(tn, code_of, 0, em, cu))
        emitted.append(em)
        culled.append(cu)
    return _result(emitted, culled, tests, tau, cull_backfaces)


def update(tree, previous, views, tau: float | None = None, *, views_subset=None,
           capacity=None, cull_backfaces: bool | None = None, strict: bool = True,
           retry: bool = True):
    """The cut of ``views`` from ``previous`` (a reference or a fast cut of as many views) by
    the local rules of an incremental update, view by view: each previous item n (emitted or
    culled marker) is settled by testing it and its parent p:

    - p refines (or n is the root): n stays with its new code, or is traversed as by
      :func:`cut` if it now refines;
    - p does not refine: walk up to the topmost ancestor a whose parent refines; the item on
      a's leftmost path (``first[n] == first[a]``) is replaced by a, the others vanish.

    Views not in ``views_subset`` (indices; default all) keep their previous pairs. Returns a
    namespace like :func:`cut`'s; ``stats["tests"]`` counts two tests per previous item of an
    updated view plus the traversals' tests (as the fast path's uncertified update).
    """
    tau = float(previous.tau if tau is None else tau)
    cbf = bool(previous.cull_backfaces if cull_backfaces is None else cull_backfaces)
    tn = _tree_np(tree)
    parent, first = np.asarray(tree.parent), np.asarray(tree.first)
    s = _sin_half(tau, views)
    pos, axis, planes = _view_arrays(views)
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10 * tree.depth + 100))
    K = views.num_views
    subset = set(range(K)) if views_subset is None else {int(i) % K for i in
                                                         np.asarray(views_subset).reshape(-1)}
    lists = [(np.asarray(p.offsets), np.asarray(p.node)) for p in (previous, previous.culled)]
    emitted, culled, tests = [], [], []
    for k in range(K):
        items = [(int(n), status) for (off, node), status in zip(lists, (EMIT, CULL))
                 for n in node[off[k]:off[k + 1]]]
        em, cu = [], []
        if k not in subset:
            em = [n for n, status in items if status == EMIT]
            cu = [n for n, status in items if status == CULL]
            emitted.append(em)
            culled.append(cu)
            tests.append(0)
            continue
        pl = None if planes is None else planes[k]

        def code_of(node):
            return classify_one(tn, pos[k], axis[k], pl, s, node, cbf)

        count = 0
        for n, _ in items:
            count += 2
            p = int(parent[n])
            if p < 0 or code_of(p) == REFINE:
                count += _traverse(tn, code_of, n, em, cu) - 1  # (n itself counted above)
                continue
            a = p
            while parent[a] >= 0 and code_of(int(parent[a])) != REFINE:
                a = int(parent[a])
            if first[n] == first[a]:
                (cu if code_of(a) == CULL else em).append(a)
        emitted.append(em)
        culled.append(cu)
        tests.append(count)
    return _result(emitted, culled, tests, tau, cbf)


def _result(emitted, culled, tests, tau, cull_backfaces):
    return SimpleNamespace(**_pairs(emitted), culled=SimpleNamespace(**_pairs(culled)),
                           stats={"tests": np.asarray(tests)}, tau=float(tau),
                           cull_backfaces=bool(cull_backfaces))


def _pairs(lists):
    count = np.array([len(x) for x in lists], np.int32)
    offsets = np.concatenate([[0], np.cumsum(count)]).astype(np.int32)
    node = np.array([n for x in lists for n in x], np.int32)
    view = np.repeat(np.arange(len(lists), dtype=np.int32), count)
    return dict(view=view, node=node, offsets=offsets, count=count)
