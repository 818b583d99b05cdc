"""CompileRoom drops watched executables when compiled code crowds the process (XLA:CPU maps
each kernel on its own; at vm.max_map_count a compile aborts), and only after a compile."""

from __future__ import annotations

import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrtg import compile_room
from jaxrtg.compile_room import CompileRoom, map_count

linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc (Linux)")


def test_clears_watched_caches_over_the_limit():
    f = jax.jit(lambda x: x * 2 + 1)
    room = CompileRoom(f, limit=2)  # any process holds more than one mapping
    f(jnp.ones(3))
    assert f._cache_size() == 1
    room.after_call()
    assert f._cache_size() == 0 and room.cleared == 1
    assert np.array_equal(np.asarray(f(jnp.ones(3))), np.full(3, 3.0))  # compiles again


def test_keeps_caches_under_the_limit_and_reads_maps_only_after_a_compile(monkeypatch):
    f = jax.jit(lambda x: x - 1)
    room = CompileRoom(f, limit=10**12)
    f(jnp.ones(2))
    room.after_call()
    assert f._cache_size() == 1 and room.cleared == 0

    def fail():
        raise AssertionError("map_count read without a compile")

    monkeypatch.setattr(compile_room, "map_count", fail)
    f(jnp.ones(2))  # cached: no compile
    room.after_call()


@linux
def test_lod_executables_are_dropped_and_their_mappings_freed(monkeypatch):
    """With the cap lowered, a cut and an update compile, their executables are dropped (the
    process's mappings fall back), and the results still equal a fresh cut."""
    import jaxrtg.lod as lod
    from jaxrtg.lod import cuts

    rng = np.random.default_rng(3)
    p = rng.normal(size=(64, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    tree = lod.build_tree(p, p, np.full(64, 0.05))
    views = lod.Views(rng.uniform(-0.3, 0.3, (3, 3)), rng.normal(size=(3, 3)), 16)
    moved = lod.Views(views.positions + 0.01, views.directions, 16)
    before = map_count()
    # a capacity no other test uses: this test compiles its own executables
    c = lod.cut(tree, views, 1.0, capacity=777)
    u = lod.update(tree, c, moved, 1.0)
    grown = map_count()
    monkeypatch.setattr(cuts.ROOM, "limit", 2)
    cleared = cuts.ROOM.cleared  # (the room is shared: earlier tests may have cleared it)
    u2 = lod.update(tree, u, moved, 1.0, capacity=779)  # a new configuration: compiles
    assert cuts.ROOM.cleared == cleared + 1
    assert all(f._cache_size() == 0 for f in cuts.ROOM.functions)
    assert grown - before > 1000  # (a cut and an update: ~2600 mappings)
    assert map_count() < grown - 1000
    fresh = lod.cut(tree, moved, 1.0)
    for k in range(3):
        got = np.sort(np.asarray(u2.node[u2.offsets[k]:u2.offsets[k + 1]]))
        want = np.sort(np.asarray(fresh.node[fresh.offsets[k]:fresh.offsets[k + 1]]))
        assert np.array_equal(got, want)
