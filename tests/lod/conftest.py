"""Fixtures for the lod tests: trees and views shared across tests (one compiled program per
configuration), and the room for compiled code at three quarters of the mapping cap."""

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


#: Share of ``vm.max_map_count`` above which the lod tests drop compiled programs (the rest of
#: the suite: half). A lod test compiles at most three update programs (~2000 mappings each on
#: XLA:CPU) and a few cuts (~750), far below the quarter left; the lod tests' programs total
#: ~38k mappings, so at half the cap the room for compiled code dropped them in the middle of a
#: test and the next compiles dropped them again (measured: 3 update compiles in one test,
#: ~45 s of the room's ~355 s).
LOD_MAP_SHARE = 0.75


@pytest.fixture(autouse=True)
def _room_for_compiled_code():
    """The suite's :func:`tests.conftest._room_for_compiled_code` for the lod tests, at
    :data:`LOD_MAP_SHARE` of the cap instead of half (and the lod room's
    :data:`~jaxrtg.lod.resources.ROOM` with it, during each test): after the test, every
    compiled program is dropped when the mappings pass that share or the resident memory
    passes the suite's limit."""
    from jaxrtg.compile_room import FRACTION
    from jaxrtg.lod.resources import ROOM
    from tests.conftest import MAP_LIMIT, MEMORY_LIMIT, _resident_bytes, map_count

    limit = ROOM.limit
    if limit:
        ROOM.limit = int(limit * LOD_MAP_SHARE / FRACTION)
    try:
        yield
    finally:
        ROOM.limit = limit
    if (MAP_LIMIT and map_count() > MAP_LIMIT * LOD_MAP_SHARE) or _resident_bytes() > MEMORY_LIMIT:
        jax.clear_caches()
