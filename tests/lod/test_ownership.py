"""Explicit state and ownership: a Cut is a pytree with a typed state; update (and cut(out=))
consume the previous cut and write over the buffers it owns, so frame loops alternate two sets
of buffers; a consumed cut is refused; memory an array still views is never written; a Tree is
frozen (nothing is written into it)."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
import pytest

import jaxrtg
from jaxrtg import lod
from jaxrtg.lod.state import CutState, Lists
from tests.lod.checks import CAPACITY, assert_same_cut, sphere_tree


def _frames(n, rng, k=6):
    pos, d = 0.5 * rng.uniform(-1, 1, (k, 3)), rng.normal(size=(k, 3))
    out = []
    for _ in range(n):
        pos = pos + rng.normal(scale=0.02, size=pos.shape)
        d = d + rng.normal(scale=0.02, size=d.shape)
        out.append(lod.Views(pos, d, 32))
    return out


def _host(c):
    return [np.asarray(a).copy() for a in (c.view, c.node, c.offsets, c.culled.view, c.culled.node)]


def _ptr(c):
    return c.state.lists.view.unsafe_buffer_pointer(), c.state.lists.node.unsafe_buffer_pointer()


@pytest.fixture(scope="module")
def scene():
    """A 257-surfel sphere tree in float64 and 6 views (the update tests' tree size, view count,
    dtype and capacity: their compiled cut and update programs are shared; the tests using it
    take the ``x64`` fixture)."""
    rng = np.random.default_rng(3)
    with jax.enable_x64(True):
        tree = sphere_tree(257, rng)
        frames = _frames(5, rng)
        held = [lod.cut(tree, v, 1.0, capacity=CAPACITY) for v in frames]  # all held
        return tree, frames, held, [_host(c) for c in held]


def test_frame_loops_alternate_two_buffer_sets_and_equal_held_results(scene, x64):
    tree, frames, held, want = scene
    for step in ("cut", "update"):
        seen, c = [], lod.cut(tree, frames[0], 1.0, capacity=CAPACITY)
        for v, w, h in zip(frames, want, held):
            c = lod.cut(tree, v, 1.0, out=c) if step == "cut" else lod.update(tree, c, v)
            seen.append(_ptr(c))
            if step == "cut":
                for a, b in zip(_host(c), w):
                    np.testing.assert_array_equal(a, b)
            else:   # an update equals a fresh cut per view as sets
                assert_same_cut(c, h, len(v))
        # from the second frame on, the buffers of the result two frames back come back
        assert seen[2] == seen[0] and seen[3] == seen[1] and seen[4] == seen[2], (step, seen)
        assert seen[1] != seen[0]
    for c, w in zip(held, want):                  # never written while held
        for a, b in zip(_host(c), w):
            np.testing.assert_array_equal(a, b)


def test_a_consumed_cut_is_refused(scene, x64):
    tree, frames, _, _ = scene
    # (the first cut is not held: its buffers, c1's spare, can be donated)
    c1 = lod.update(tree, lod.cut(tree, frames[0], 1.0, capacity=CAPACITY), frames[1])
    c2 = lod.update(tree, c1, frames[2])          # donates c1's spare
    for again in (lambda: lod.update(tree, c1, frames[3]),
                  lambda: lod.cut(tree, frames[3], 1.0, out=c1)):
        with pytest.raises(jaxrtg.InputError, match="consumed by an earlier update"):
            again()
    assert lod.update(tree, c2, frames[3]).stats["certified_update"]


def test_pairs_held_after_their_cut_was_consumed_are_never_written(scene, x64):
    tree, frames, held, want = scene
    c = lod.cut(tree, frames[0], 1.0, capacity=CAPACITY)
    kept = _host(c)
    node = c.node                                  # an array of the cut, the Cut consumed below
    for v in frames[1:]:
        c = lod.update(tree, c, v)
    np.testing.assert_array_equal(np.asarray(node), kept[1])


def test_cut_is_a_pytree_with_a_typed_state(scene, x64):
    tree, frames, _, _ = scene
    c = lod.update(tree, lod.cut(tree, frames[0], 1.0, capacity=CAPACITY), frames[1])
    st = c.state
    assert isinstance(st, CutState) and isinstance(st.lists, Lists)
    assert st.lists.view.shape == (st.config.emit_capacity,)
    assert st.lists.margin.shape == st.lists.view.shape and bool(st.has_margins)
    assert st.kappa >= 1 and st.tree == tree.fingerprint
    assert st.pose.shape == (6, 6) and st.kind == "hemisphere" and st.resolution == 32
    leaves, treedef = jax.tree.flatten(c)
    assert any(x is st.lists.view for x in leaves) and any(x is c.node for x in leaves)
    back = jax.tree.unflatten(treedef, leaves)
    assert back.tau == c.tau and back.state.config == st.config and back.stats == c.stats
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.stats = {}


def _dtype(x):
    return getattr(x, "dtype", type(x))


def _signature(args, kwargs):
    """What the jit cache keys a call on: the arguments' pytree structure, every array leaf's
    shape and dtype, and the static arguments (``cfg``, ``x_rows``)."""
    dyn = (args, {k: v for k, v in kwargs.items() if k not in ("cfg", "x_rows")})
    leaves, treedef = jax.tree.flatten(dyn)
    return (treedef, tuple((np.shape(x), _dtype(x)) for x in leaves),
            kwargs.get("cfg", args[8] if len(args) > 8 else None),
            kwargs.get("x_rows", args[9] if len(args) > 9 else None))


def test_update_is_one_program_from_a_fresh_cut_on(scene, x64, monkeypatch):
    """The first update after a cut (every item tested) and the certified ones after it call the
    update program with one signature (one compile): a fresh cut's state has the structure of
    an updated one's (margins as arrays, a has_margins flag, a spare set), and certified or not
    is a traced flag. (The old code compiled two programs: 20 s each on a 2-core CPU.)"""
    from jaxrtg.lod import update_kernel, updates

    calls = []

    def recording(*args, **kwargs):
        calls.append(_signature(args, kwargs))
        return update_kernel.update_jit(*args, **kwargs)

    monkeypatch.setattr(updates, "update_jit", recording)
    tree, frames, _, _ = scene
    c = lod.cut(tree, frames[0], 1.0, capacity=CAPACITY)
    states, certified = [c.state], []
    for v in frames[1:]:
        c = lod.update(tree, c, v)
        states.append(c.state)
        certified.append(c.stats["certified_update"])
        if len(states) == 2:
            compiled = update_kernel.update_jit._cache_size()
    assert certified == [False, True, True, True]
    assert [bool(s.has_margins) for s in states] == [False, True, True, True, True]
    assert len(calls) == 4 and all(sig == calls[0] for sig in calls), calls
    # (the structure of every state: one treedef, leaves of the same dtypes)
    structure = {(jax.tree.structure(s), tuple(map(_dtype, jax.tree.leaves(s))))
                 for s in states}
    assert len(structure) == 1, structure
    assert update_kernel.update_jit._cache_size() == compiled


def test_tree_is_frozen_and_its_arrays_are_made_once(scene, x64):
    tree, frames, _, _ = scene
    names = {f.name for f in dataclasses.fields(tree)}
    arrays = tree.arrays
    c = lod.cut(tree, frames[0], 1.0, capacity=CAPACITY)
    lod.update(tree, c, frames[1])
    assert set(vars(tree)) == names               # nothing written into the tree
    assert tree.arrays is arrays
    with pytest.raises(dataclasses.FrozenInstanceError):
        tree.center = None
    p = np.random.default_rng(0).normal(size=(tree.num_surfels, 3))
    moved = lod.refit(tree, p, -p, np.full(tree.num_surfels, 0.01))
    assert moved.fingerprint.topology == tree.fingerprint.topology
    assert moved.fingerprint.node_data != tree.fingerprint.node_data
    assert moved.arrays is not arrays


def test_float64_tree_arrays_keep_the_tree_dtype():
    rng = np.random.default_rng(1)
    with jax.enable_x64(True):
        tree = sphere_tree(64, rng)
        assert tree.dtype == np.float64
        assert tree.arrays.sphere.dtype == np.float64 and tree.arrays.rows.dtype == np.float64
    tree32 = sphere_tree(64, rng)
    assert tree32.arrays.sphere.dtype == np.float32


def test_multi_device_cuts_have_no_state(x64):
    # (float64, 64 surfels, 6 views: the one-device cut shares the cut tests' program)
    rng = np.random.default_rng(2)
    tree = sphere_tree(64, rng)
    views = _frames(1, rng)[0]
    c = lod.cut(tree, views, 1.0, capacity=CAPACITY, devices=jax.devices()[:1])
    assert c.state is None
    with pytest.raises(jaxrtg.InputError, match="no state"):
        lod.update(tree, c, views)
    with pytest.raises(jaxrtg.InputError, match="out= reuses a one-device cut"):
        lod.cut(tree, views, 1.0, devices=jax.devices()[:1],
                out=lod.cut(tree, views, 1.0, capacity=CAPACITY))
