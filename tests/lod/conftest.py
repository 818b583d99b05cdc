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


@pytest.fixture(scope="session")
def sphere4096():
    """A 4096-surfel sphere tree (float32), 48 views inside it at resolution 64 and their cut at
    tau 0.25 (more pairs than two item chunks): the several-chunks tests and the amortized
    tests share its programs (pass ``capacity=cut.stats["capacity"]`` to their cuts)."""
    from tests.lod.checks import sphere_tree

    rng = np.random.default_rng(11)
    tree = sphere_tree(4096, rng)
    pos, d = 0.5 * rng.uniform(-1, 1, (48, 3)), rng.normal(size=(48, 3))
    return tree, pos, d, lod.cut(tree, lod.Views(pos, d, 64), 0.25)
