"""evaluate_into: the donated-buffer path equals evaluate bit for bit, aliases its output onto the
donated input in the compiled module, does not retrace between frames, and checks its input."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxrtg
from jaxrtg.subdiv import Subdivided, empty_output, evaluate, evaluate_into, plan
from jaxrtg.subdiv.evaluate_into import _evaluate_into
from tests.subdiv.util import mesh

CASES = [("irregular", 2, "shading"), ("cube_tri", 3, "shading"), ("grid", 2, "limit")]


def _frames(m, T, dtype, seed=0):
    rng = np.random.default_rng(seed)
    V = np.asarray(m.vertices, np.float64)
    shape = (T,) + V.shape if T else V.shape
    return (V + rng.normal(scale=0.05, size=shape)).astype(dtype)


def _check_same(p, V):
    """evaluate_into over two successive frames (the second one into the first's buffers)
    equals evaluate on each frame, bit for bit."""
    out = empty_output(p, V)
    for k in range(2):
        Vk = V + np.asarray(0.01 * k, V.dtype)
        want = evaluate(p, Vk)
        out = evaluate_into(p, Vk, out)
        for name, a, b in zip(Subdivided._fields, out, want):
            assert a.dtype == b.dtype == V.dtype and a.shape == b.shape, name
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=name)


@pytest.mark.parametrize("name,level,normals", CASES)
@pytest.mark.parametrize("T", [0, 1, 3], ids=["single", "batch1", "batch"])
def test_bitwise_equal_to_evaluate_float32(name, level, normals, T):
    m = mesh(name)
    _check_same(plan(m.faces, level=level, normals=normals), _frames(m, T, np.float32))


@pytest.mark.parametrize("T", [0, 3], ids=["single", "batch"])
def test_bitwise_equal_to_evaluate_float64(x64, T):
    m = mesh("irregular")
    _check_same(plan(m.faces, level=3), _frames(m, T, np.float64))


def test_batch_frames_match_single_frames():
    # Each frame of a batch written in place equals that frame evaluated alone (to rounding: the
    # batched program is a loop over the same per-frame program, which XLA may fuse differently).
    m = mesh("irregular")
    p = plan(m.faces, level=2)
    V = _frames(m, 4, np.float32)
    out = evaluate_into(p, V, empty_output(p, V))
    for t in range(4):
        one = evaluate(p, V[t])
        np.testing.assert_allclose(np.asarray(out.positions[t]), np.asarray(one.positions), atol=1e-6)
        np.testing.assert_allclose(np.asarray(out.normals[t]), np.asarray(one.normals), atol=1e-6)


@pytest.mark.parametrize("T", [0, 2], ids=["single", "batch"])
def test_compiled_output_aliases_the_donated_input(T):
    m = mesh("irregular")
    p = plan(m.faces, level=2)
    V = jnp.asarray(_frames(m, T, np.float32))
    hlo = _evaluate_into.lower(p, V, empty_output(p, V)).compile().as_text()
    assert "input_output_alias" in hlo


def test_donated_buffer_is_consumed_and_reused():
    m = mesh("irregular")
    p = plan(m.faces, level=2)
    V = _frames(m, 0, np.float32)
    first = empty_output(p, V)
    ptr = first.positions.unsafe_buffer_pointer()
    second = evaluate_into(p, V, first)
    assert first.positions.is_deleted() and first.normals.is_deleted()
    assert second.positions.unsafe_buffer_pointer() == ptr
    with pytest.raises(jaxrtg.InputError, match="has been deleted"):
        evaluate_into(p, V, first)


def test_no_retrace_between_frames():
    m = mesh("irregular")
    p = plan(m.faces, level=2)
    out = evaluate_into(p, _frames(m, 0, np.float32, seed=9), empty_output(p, m.vertices.shape))
    before = _evaluate_into._cache_size()
    for seed in range(4):
        out = evaluate_into(p, _frames(m, 0, np.float32, seed=seed), out)
    jax.block_until_ready(out)
    assert _evaluate_into._cache_size() == before


def test_empty_output_shapes_and_dtype(x64):
    m = mesh("irregular")
    p = plan(m.faces, level=2)
    a = empty_output(p, (5,) + m.vertices.shape)
    assert a.positions.shape == a.normals.shape == (5, p.num_vertices, 3)
    assert a.positions.dtype == np.float32
    b = empty_output(p, np.zeros(m.vertices.shape, np.float64))
    assert b.normals.shape == (p.num_vertices, 3) and b.normals.dtype == np.float64


def test_errors():
    m = mesh("irregular")
    p = plan(m.faces, level=2)
    V = _frames(m, 0, np.float32)
    nv = m.vertices.shape[0]
    with pytest.raises(jaxrtg.InputError, match="must be a jaxrtg.subdiv.Plan"):
        empty_output("plan", V)
    with pytest.raises(jaxrtg.InputError, match=r"must be \(V, 3\) or \(T, V, 3\)"):
        empty_output(p, (nv, 2))
    with pytest.raises(jaxrtg.InputError, match="rows but the plan was built for"):
        empty_output(p, (nv + 1, 3))
    with pytest.raises(jaxrtg.InputError, match="dtype must be floating point"):
        empty_output(p, V.shape, dtype=np.int32)
    with pytest.raises(jaxrtg.InputError, match="out must be a jaxrtg.subdiv.Subdivided"):
        evaluate_into(p, V, (jnp.zeros((p.num_vertices, 3)),) * 2)
    with pytest.raises(jaxrtg.InputError, match=r"out.positions must be a jax.Array"):
        evaluate_into(p, V, Subdivided(np.zeros((p.num_vertices, 3), np.float32),
                                       jnp.zeros((p.num_vertices, 3))))
    with pytest.raises(jaxrtg.InputError, match=r"out.positions is \(2, \d+, 3\) float32, but"):
        evaluate_into(p, V, empty_output(p, (2,) + V.shape))
    with pytest.raises(jaxrtg.InputError, match=r"out.normals is .* float16, but"):
        evaluate_into(p, V, Subdivided(jnp.zeros((p.num_vertices, 3), jnp.float32),
                                       jnp.zeros((p.num_vertices, 3), jnp.float16)))
    same = jnp.zeros((p.num_vertices, 3), jnp.float32)
    with pytest.raises(jaxrtg.InputError, match="are the same array"):
        evaluate_into(p, V, Subdivided(same, same))
    with pytest.raises(jaxrtg.InputError, match="vertices contain NaN"):
        evaluate_into(p, np.full_like(V, np.nan), empty_output(p, V))
    with pytest.raises(jaxrtg.InputError, match="cannot donate inside jit"):
        jax.jit(lambda o: evaluate_into(p, V, o))(empty_output(p, V))
