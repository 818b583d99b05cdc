"""Reference ManyLoDs cut: a readable per-view recursive traversal in NumPy / Python.

Same criterion and same output as :func:`jaxrtg.lod.cut` (within a view, pairs here are in
depth-first order; the fast path keeps breadth-first order, so compare per view as sets).
Never imports jit code: it reads the tree's arrays with ``np.asarray`` only.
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


def cut(tree, views, tau: float = 1.0, *, cull_backfaces: bool = False):
    """Per-view recursive traversal: emit a node when it is small or a leaf, skip it when culled,
    otherwise recurse into both children.

    Returns a namespace with ``view``, ``node``, ``offsets``, ``count`` (NumPy int32), ``culled``
    (namespace of the same four for culled markers) and ``stats`` (``tests`` per view).
    """
    tn = _tree_np(tree)
    s = math.sin(min(tau * views.pixel_angle / 2, math.pi / 2))
    pos, axis, planes = _view_arrays(views)
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10 * tree.depth + 100))
    emitted, culled, tests = [], [], []
    for k in range(views.num_views):
        em, cu = [], []
        counter = [0]
        pl = None if planes is None else planes[k]

        def visit(node):
            counter[0] += 1
            code = classify_one(tn, pos[k], axis[k], pl, s, node, cull_backfaces)
            if code == CULL:
                cu.append(node)
            elif code == EMIT:
                em.append(node)
            else:
                visit(int(tn["left"][node]))
                visit(int(tn["right"][node]))

        visit(0)
        emitted.append(em)
        culled.append(cu)
        tests.append(counter[0])
    return SimpleNamespace(**_pairs(emitted), culled=SimpleNamespace(**_pairs(culled)),
                           stats={"tests": np.asarray(tests)})


def _pairs(lists):
    count = np.array([len(x) for x in lists], np.int32)
    offsets = np.concatenate([[0], np.cumsum(count)]).astype(np.int32)
    node = np.array([n for x in lists for n in x], np.int32)
    view = np.repeat(np.arange(len(lists), dtype=np.int32), count)
    return dict(view=view, node=node, offsets=offsets, count=count)
