"""evaluate's code paths agree: the top-level program (CPU: memory-optimized schedule), a call
traced inside another jit, and separate position / normal matmuls (large outputs) against the
shared one (one matmul for both)."""

from __future__ import annotations

import importlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrtg.subdiv import evaluate, plan
from tests.helpers import assert_close
from tests.subdiv.util import diagonal, mesh

E = importlib.import_module("jaxrtg.subdiv.evaluate")


def _frames(m, T, dtype, seed=0):
    rng = np.random.default_rng(seed)
    V = np.asarray(m.vertices, np.float64)
    shape = (T,) + V.shape if T else V.shape
    return (V + rng.normal(scale=0.05, size=shape)).astype(dtype)


def test_cpu_program_bounds_its_temporaries():
    """The CPU program's memory-optimized schedule writes each group's matmul output before the
    next one is computed: fewer temporary bytes than the default schedule of the same program."""
    m = mesh("irregular")
    p = plan(m.faces, level=5)   # at level 4 (1.3 vs 1.0 MB) the coarse stage's temporaries lead
    V = jnp.asarray(m.vertices, jnp.float32)

    def temp(fn):
        return fn.lower(p, V, None).compile().memory_analysis().temp_size_in_bytes

    assert E.program("cpu") is E.program("cpu")
    assert temp(E.program("cpu")) < temp(jax.jit(E._frames, static_argnums=0))


@pytest.mark.parametrize("T", [0, 3], ids=["single", "batch"])
def test_nested_in_jit_equals_the_top_level_program(T):
    # A traced call is inlined into the caller's program (compiled with the caller's options).
    m = mesh("irregular")
    p = plan(m.faces, level=2)
    V = jnp.asarray(_frames(m, T, np.float32))
    nested = jax.jit(lambda v: evaluate(p, v))(V)
    top = evaluate(p, V)
    assert_close(nested.positions, top.positions, atol=1e-6, name="positions")
    assert_close(nested.normals, top.normals, atol=1e-6, name="normals")


@pytest.mark.parametrize("name,level,scheme", [("irregular", 2, "loop"), ("cube_tri", 2, "loop"),
                                               ("cube", 2, "catmark")])
def test_separate_matmuls_equal_the_shared_one(x64, monkeypatch, name, level, scheme):
    # The shared (S, n, 6) matmul serves small outputs; above SHARED_MATMUL_BYTES positions and
    # normals get one matmul each. Forced here on small meshes (every group a matmul, none
    # evaluated as tap rows), in float64: the same values.
    import jaxrtg

    monkeypatch.setattr(importlib.import_module("jaxrtg.subdiv.device"), "SMALL_GROUP_TAPS", 0)
    m = jaxrtg.mesh.cube(quads=True) if name == "cube" else mesh(name)
    p = plan(m.faces, level=level, scheme=scheme)
    V = jnp.asarray(_frames(m, 2, np.float64))
    run = lambda v: E._frames(p, v, None)  # noqa: E731
    shared = jax.jit(run)(V)
    monkeypatch.setattr(E, "SHARED_MATMUL_BYTES", 0)
    apart = jax.jit(lambda v: E._frames(p, v, None))(V)   # a fresh jit: traced anew
    tol = 1e-12 * diagonal(m.vertices)
    assert_close(apart.positions, shared.positions, atol=tol, name="positions")
    assert_close(apart.normals, shared.normals, atol=1e-12, name="normals")
    # The two traces really differ: one matmul per group, or two (fresh functions: a traced
    # function's jaxpr is cached by identity).
    dots = [str(jax.make_jaxpr(lambda v: E._frames(p, v, None))(V)).count("dot_general")]
    monkeypatch.setattr(E, "SHARED_MATMUL_BYTES", 1 << 40)
    dots.append(str(jax.make_jaxpr(lambda v: E._frames(p, v, None))(V)).count("dot_general"))
    assert dots[0] == 2 * dots[1] > 0
