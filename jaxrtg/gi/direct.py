"""Direct light from point lights at arbitrary points (G-buffer samples, surfels)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from jaxrtg.gi.paraboloid import dot

__all__ = ["direct_radiance"]


@jax.jit
def direct_radiance(light_position, light_power, points, normals, albedo, visibility):
    """Diffuse radiance (N, 3) float32 reflected at points lit by point lights:
    ``sum_l albedo / pi · I_l c_l · max(0, n · w_l) / d_l^2 · V_l``.

    Args:
        light_position: (L, 3) light positions (scene units).
        light_power: (L, 3) radiant intensity times colour (W/sr).
        points, normals, albedo: (N, 3) positions, unit normals, diffuse albedo.
        visibility: (L, N) in [0, 1] (:func:`~jaxrtg.gi.cube_visibility`, or exact).
    """
    v = light_position[:, None, :] - points[None]
    d2 = dot(v, v)
    cos = jnp.maximum(dot(normals[None], v), 0.0) * jax.lax.rsqrt(
        jnp.maximum(d2, 1e-30))
    e = jnp.einsum("ln,lc->nc", cos / jnp.maximum(d2, 1e-30) * visibility, light_power)
    return albedo / math.pi * e
