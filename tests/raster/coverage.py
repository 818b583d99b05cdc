"""Per-triangle coverage counts from both rasterizers (for fill-rule tests).

jaxrtg: every triangle is rasterized alone, all at once, by vmapping the planned kernel over
face lists that hold one real triangle each (the rest degenerate). reference: one call per
triangle.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

import reference.raster as ref
from jaxrtg.raster import pad_mesh, plan_raster, rasterize_planned, sample_offsets


@functools.partial(jax.jit, static_argnames=("plan",))
def _each(plan, vertices, faces_each, camera, offsets):
    run = lambda f: rasterize_planned(plan, vertices, f, camera, offsets)  # noqa: E731
    g, overflow = jax.vmap(run)(faces_each)
    return g.tri_id >= 0, jnp.any(overflow)


def jax_coverage(vertices, faces, camera, spp, pattern):
    """(F, H, W, S) bool: does triangle t, drawn alone, cover the sample."""
    faces = np.asarray(faces, np.int32)
    # A plan big enough for the largest single triangle: the whole screen.
    plan = plan_raster(vertices, faces[:1], camera, spp=spp, pattern=pattern,
                       min_capacity=camera.width * camera.height, min_faces=64)
    vp, _ = pad_mesh(np.asarray(vertices), faces[:1], plan.num_vertices, plan.num_faces)
    # The batch is padded to a multiple of 128 (degenerate faces) so that tests share compiles.
    each = np.zeros((-(-len(faces) // 128) * 128, plan.num_faces, 3), np.int32)
    each[: len(faces), 0] = faces
    covered, overflow = _each(plan, jnp.asarray(vp, jnp.float32), jnp.asarray(each), camera,
                              jnp.asarray(sample_offsets(spp, pattern=pattern), jnp.float32))
    assert not bool(overflow)
    return np.asarray(covered)[: len(faces)]


def reference_coverage(vertices, faces, camera, spp, pattern):
    """(F, H, W, S) bool from the NumPy reference."""
    return np.stack([ref.rasterize(vertices, np.asarray(faces)[t:t + 1], camera, spp=spp, pattern=pattern).tri_id >= 0
                     for t in range(len(faces))])
