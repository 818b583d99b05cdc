"""Hypothesis strategies for ManyLoDs: surfel sets (trees) and views.

Sizes come from a short fixed list so that jitted cuts compile once per size and are shared by
every example and test (compile time dominates the suite).
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

TREE_SIZES = (64, 257)
NUM_VIEWS = 6


@st.composite
def surfel_sets(draw, sizes=TREE_SIZES):
    """(points (M,3), normals (M,3), areas (M,)) float64: uniform, clustered or planar layouts,
    with duplicated points sometimes (equal Morton codes)."""
    m = draw(st.sampled_from(sizes))
    seed = draw(st.integers(0, 2**32 - 1))
    layout = draw(st.sampled_from(["uniform", "clusters", "plane", "duplicates"]))
    rng = np.random.default_rng(seed)
    if layout == "uniform":
        p = rng.random((m, 3))
    elif layout == "clusters":
        centers = rng.random((4, 3))
        p = centers[rng.integers(0, 4, m)] + 0.02 * rng.normal(size=(m, 3))
    elif layout == "plane":
        p = np.c_[rng.random((m, 2)), np.zeros(m)]
    else:
        base = rng.random((max(m // 4, 1), 3))
        p = base[rng.integers(0, base.shape[0], m)]
    n = rng.normal(size=(m, 3))
    if layout == "plane":
        n = np.tile([0.0, 0.0, 1.0], (m, 1)) + 0.3 * n
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    a = rng.uniform(1e-5, 2e-3, m)
    return p, n, a


@st.composite
def view_sets(draw, num_views=NUM_VIEWS):
    """(positions (K,3), directions (K,3)) float64 around and inside the unit cube."""
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-0.5, 1.5, (num_views, 3))
    d = rng.normal(size=(num_views, 3))
    return pos, d / np.linalg.norm(d, axis=1, keepdims=True)


taus = st.sampled_from([0.5, 1.0, 2.0, 4.0])
resolutions = st.sampled_from([8, 32])
