"""Fixtures for the lod tests: small trees and views in float64, shared across tests."""

from __future__ import annotations

import jax
import numpy as np
import pytest

import jaxrtg.lod as lod


def surfels(m, seed=0, layout="uniform"):
    rng = np.random.default_rng(seed)
    p = rng.random((m, 3))
    if layout == "plane":
        p[:, 2] = 0.0
    n = rng.normal(size=(m, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return p, n, rng.uniform(1e-5, 2e-3, m)


def random_views(k, seed=0, resolution=32, kind="hemisphere"):
    rng = np.random.default_rng(seed)
    return lod.Views(rng.uniform(-0.5, 1.5, (k, 3)), rng.normal(size=(k, 3)), resolution,
                     kind=kind)


@pytest.fixture(scope="module")
def tree257():
    """A 257-surfel tree in float64 (x64 on while building)."""
    with jax.enable_x64(True):
        p, n, a = surfels(257, seed=3)
        return lod.build_tree(p, n, a), (p, n, a)
