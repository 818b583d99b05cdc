"""evaluate(..., out=previous): the donated result's memory holds the new one, bit for bit the
same values, the compiled module aliases the output onto the donated input, no retrace between
frames, and every misuse of ``out`` is an InputError."""

from __future__ import annotations

import importlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxrtg
from jaxrtg.subdiv import Subdivided, evaluate, plan
from tests.subdiv.util import mesh

E = importlib.import_module("jaxrtg.subdiv.evaluate")
CASES = [("irregular", 2, "shading"), ("cube_tri", 3, "shading"), ("grid", 2, "limit")]


def _frames(m, T, dtype, seed=0):
    rng = np.random.default_rng(seed)
    V = np.asarray(m.vertices, np.float64)
    shape = (T,) + V.shape if T else V.shape
    return (V + rng.normal(scale=0.05, size=shape)).astype(dtype)


def _check_same(p, V):
    """Two successive frames, the second written into the first's donated memory, equal fresh
    evaluations bit for bit."""
    out = None
    for k in range(2):
        Vk = V + np.asarray(0.01 * k, V.dtype)
        want = evaluate(p, Vk)
        out = evaluate(p, Vk, out=out)
        for name, a, b in zip(Subdivided._fields, out, want):
            assert a.dtype == b.dtype == V.dtype and a.shape == b.shape, name
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=name)


@pytest.mark.parametrize("name,level,normals", CASES)
@pytest.mark.parametrize("T", [0, 3], ids=["single", "batch"])
def test_bitwise_equal_to_fresh_evaluation(name, level, normals, T):
    m = mesh(name)
    _check_same(plan(m.faces, level=level, normals=normals), _frames(m, T, np.float32))


def test_bitwise_equal_float64_and_catmark(x64):
    m = mesh("irregular")
    _check_same(plan(m.faces, level=3), _frames(m, 1, np.float64))
    c = jaxrtg.mesh.cube(quads=True)
    _check_same(plan(c, level=2, scheme="catmark"), _frames(c, 0, np.float64))


@pytest.mark.parametrize("T", [0, 2], ids=["single", "batch"])
def test_compiled_output_aliases_the_donated_input(T):
    m = mesh("irregular")
    p = plan(m.faces, level=2)
    V = jnp.asarray(_frames(m, T, np.float32))
    out = evaluate(p, V)
    hlo = E.program(jax.default_backend()).lower(p, V, out).compile().as_text()
    assert "input_output_alias" in hlo


def test_donated_result_is_consumed_and_its_memory_reused():
    m = mesh("irregular")
    p = plan(m.faces, level=2)
    V = _frames(m, 0, np.float32)
    first = evaluate(p, V)
    ptr = first.positions.unsafe_buffer_pointer()
    second = evaluate(p, V, out=first)
    assert first.positions.is_deleted() and first.normals.is_deleted()
    assert second.positions.unsafe_buffer_pointer() == ptr
    with pytest.raises(jaxrtg.InputError, match="has been deleted"):
        evaluate(p, V, out=first)


def test_frame_loop_does_not_retrace():
    m = mesh("irregular")
    p = plan(m.faces, level=2)
    program = E.program(jax.default_backend())
    out = evaluate(p, _frames(m, 0, np.float32, seed=9))
    out = evaluate(p, _frames(m, 0, np.float32, seed=8), out=out)
    before = program._cache_size()
    for seed in range(4):
        out = evaluate(p, _frames(m, 0, np.float32, seed=seed), out=out)
    jax.block_until_ready(out)
    assert program._cache_size() == before


def test_out_errors():
    m = mesh("irregular")
    p = plan(m.faces, level=2)
    V = _frames(m, 0, np.float32)
    N = p.num_vertices
    with pytest.raises(jaxrtg.InputError, match="out must be a jaxrtg.subdiv.Subdivided"):
        evaluate(p, V, out=(jnp.zeros((N, 3)),) * 2)
    with pytest.raises(jaxrtg.InputError, match=r"out.positions must be a jax.Array"):
        evaluate(p, V, out=Subdivided(np.zeros((N, 3), np.float32), jnp.zeros((N, 3))))
    with pytest.raises(jaxrtg.InputError, match=r"out.positions is \(2, \d+, 3\) float32, but"):
        evaluate(p, V, out=Subdivided(jnp.zeros((2, N, 3)), jnp.zeros((2, N, 3))))
    with pytest.raises(jaxrtg.InputError, match=r"out.normals is .* float16, but"):
        evaluate(p, V, out=Subdivided(jnp.zeros((N, 3), jnp.float32), jnp.zeros((N, 3), jnp.float16)))
    same = jnp.zeros((N, 3), jnp.float32)
    with pytest.raises(jaxrtg.InputError, match="are the same array"):
        evaluate(p, V, out=Subdivided(same, same))
    with pytest.raises(jaxrtg.InputError, match="vertices contain NaN"):
        evaluate(p, np.full_like(V, np.nan), out=evaluate(p, V))
    with pytest.raises(jaxrtg.InputError, match="a traced call .* cannot"):
        jax.jit(lambda v, o: evaluate(p, v, out=o))(V, evaluate(p, V))


def test_positions_only_plans(x64):
    """normals="none": positions only (normals None), the same positions as a shading plan,
    donation included."""
    m = mesh("irregular")
    V = _frames(m, 0, np.float64)
    a = plan(m.faces, level=2, normals="none")
    b = plan(m.faces, level=2)
    out = evaluate(a, V)
    assert out.normals is None
    np.testing.assert_allclose(np.asarray(out.positions), np.asarray(evaluate(b, V).positions), atol=1e-13)
    again = evaluate(a, V, out=out)
    assert again.normals is None and out.positions.is_deleted()
    t = jaxrtg.subdiv.adaptive(a, V, levels=np.full(len(a.coarse_edges), 2))
    assert t.normals is None and len(t.faces) == len(a.faces)
