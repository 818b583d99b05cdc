"""Per-sample attribute interpolation and exact screen-space derivatives from a GBuffer."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.raster.kernel import GBuffer, sample_positions
from jaxrtg.raster.setup import triangle_setup


def _as_columns(attribute, num_vertices: int | None, name: str = "attribute"):
    a = attribute if isinstance(attribute, jax.Array) else np.asarray(attribute)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2 or (num_vertices is not None and a.shape[0] != num_vertices):
        want = f"({num_vertices}, C)" if num_vertices is not None else "(V, C)"
        raise InputError(f"{name} must be per-vertex {want} or (V,), got shape {np.shape(attribute)}")
    return a


def _corner_values(tri_id, faces, attribute):
    """vals[i][c]: channel c of corner i of triangle tri_id, each shaped like tri_id.

    Scalar gathers (one per corner and channel) fuse with the arithmetic that uses them;
    gathering (..., 3, C) blocks first would materialise them (3x slower at 1280x720x16).
    """
    t = jnp.maximum(tri_id, 0)
    corners = [faces[:, i][t] for i in range(3)]
    cols = attribute.T  # (C, V)
    return [[cols[c][corners[i]] for c in range(attribute.shape[1])] for i in range(3)]


@jax.jit
def _interpolate(tri_id, bary, faces, attribute):
    vals = _corner_values(tri_id, faces, attribute)
    b = [bary[..., i].astype(attribute.dtype) for i in range(3)]
    out = jnp.stack([b[0] * vals[0][c] + b[1] * vals[1][c] + b[2] * vals[2][c]
                     for c in range(attribute.shape[1])], axis=-1)
    return jnp.where((tri_id >= 0)[..., None], out, 0.0)


def interpolate(gbuffer: GBuffer, faces, attribute) -> jax.Array:
    """Perspective-correct per-sample interpolation of a per-vertex attribute.

    Args:
        gbuffer: from :func:`~jaxrtg.raster.rasterize` (a stacked-camera GBuffer works too).
        faces: (F, 3) the faces that were rasterized.
        attribute: (V, C) or (V,) per-vertex values (normals, uv, world positions, ...).

    Returns:
        (..., H, W, S, C) interpolated values; zeros on background samples.

    Example:
        >>> import numpy as np
        >>> from jaxrtg.scene import Camera
        >>> from jaxrtg.raster import rasterize
        >>> cam = Camera.look_at([0, 0, 3], [0, 0, 0], [0, 1, 0], 60.0, 32, 24)
        >>> v = np.array([[-1., -1, 0], [1, -1, 0], [0, 1, 0]])
        >>> g = rasterize(v, [[0, 1, 2]], cam)
        >>> p = interpolate(g, [[0, 1, 2]], v)          # world positions per sample
        >>> p.shape
        (24, 32, 1, 3)
    """
    f = np.asarray(faces, np.int32) if not isinstance(faces, jax.Array) else faces
    if f.ndim != 2 or f.shape[1] != 3:
        raise InputError(f"faces must be (F, 3), got shape {f.shape}")
    a = _as_columns(attribute, None)
    return _interpolate(gbuffer.tri_id, gbuffer.bary, jnp.asarray(f), jnp.asarray(a))


@functools.partial(jax.jit, static_argnames=("deriv_from",))
def _planar(tri_id, offsets, view_vertices, faces, attribute, camera, deriv_from: int):
    """Values and exact screen derivatives of per-vertex attributes, from per-triangle planes.

    With E_i = A_i px + B_i py + C_i and b_i = E_i / sum E, an attribute is
    a(p) = N(p) / D(p), N = sum_i a_i E_i and D = sum_i E_i, both affine in p; so per triangle
    and channel three numbers (P, Q, R) = sum_i a_i (A_i, B_i, C_i) give the value, and
    da/dpx = (P - a * sum A) / D, da/dpy = (Q - a * sum B) / D. Channels from ``deriv_from``
    on get derivatives.

    Returns:
        values (H, W, S, C) and ddx, ddy (H, W, S, C - deriv_from); zeros on background.
    """
    coef = triangle_setup(view_vertices, faces, camera)[0]  # (F, 3 edges, (A, B, C))
    corner = attribute[faces]  # (F, 3, C): edge i's plane weights corner i
    tab = jnp.concatenate([jnp.sum(coef, axis=1), jnp.einsum("fik,fic->fck", coef, corner).reshape(len(faces), -1)],
                          axis=1).T  # (3 + 3C, F): scalar gathers fuse with the arithmetic
    h, w, _ = tri_id.shape
    px, py = sample_positions(w, h, offsets.astype(coef.dtype))
    t = jnp.maximum(tri_id, 0)
    g = lambda k: tab[k][t]  # noqa: E731
    den = g(0) * px + g(1) * py + g(2)
    hit = (tri_id >= 0) & (den != 0)
    inv = jnp.where(hit, 1.0 / jnp.where(hit, den, 1.0), 0.0)
    vals, ddx, ddy = [], [], []
    for c in range(attribute.shape[1]):
        p, q, r = g(3 + 3 * c), g(4 + 3 * c), g(5 + 3 * c)
        val = (p * px + q * py + r) * inv
        vals.append(val)
        if c >= deriv_from:
            ddx.append((p - val * g(0)) * inv)
            ddy.append((q - val * g(1)) * inv)
    stack = lambda xs: jnp.stack(xs, axis=-1) if xs else jnp.zeros(tri_id.shape + (0,), coef.dtype)  # noqa: E731
    return stack(vals), stack(ddx), stack(ddy)


def attribute_derivatives(gbuffer: GBuffer, vertices, faces, camera, attribute):
    """Exact screen-space derivatives d/dx, d/dy (per pixel) of an interpolated attribute.

    Within a triangle the attribute is a ratio of affine functions of the pixel position
    (b_i = E_i / sum E); differentiating that ratio gives the exact derivative at each sample,
    which is what texture filtering needs (x right, y down, units: attribute per pixel).

    Args:
        gbuffer: a single-camera GBuffer of ``(vertices, faces)`` seen by ``camera``.
        vertices: (V, 3) world positions; faces: (F, 3); camera: the camera rasterized with.
        attribute: (V, C) or (V,) per-vertex values.

    Returns:
        (ddx, ddy): two (H, W, S, C) arrays; zeros on background samples.

    Example:
        >>> import numpy as np
        >>> from jaxrtg.scene import Camera
        >>> from jaxrtg.raster import rasterize
        >>> cam = Camera.look_at([0, 0, 3], [0, 0, 0], [0, 1, 0], 60.0, 32, 24)
        >>> v = np.array([[-1., -1, 0], [1, -1, 0], [0, 1, 0]])
        >>> g = rasterize(v, [[0, 1, 2]], cam)
        >>> ddx, ddy = attribute_derivatives(g, v, [[0, 1, 2]], cam, v[:, :2])
        >>> round(float(ddx[12, 16, 0, 0]), 4)    # world units per pixel at depth 3: 2 * 3 * tan(30 deg) / 24
        0.1443
    """
    if np.ndim(gbuffer.tri_id) != 3:
        raise InputError("attribute_derivatives needs a single-camera GBuffer (H, W, S); vmap it for stacks")
    v = np.asarray(vertices)
    if v.ndim != 2 or v.shape[1] != 3:
        raise InputError(f"vertices must be (V, 3), got shape {v.shape}")
    f = np.asarray(faces, np.int32)
    if f.ndim != 2 or f.shape[1] != 3:
        raise InputError(f"faces must be (F, 3), got shape {f.shape}")
    a = _as_columns(attribute, len(v))
    dtype = gbuffer.depth.dtype
    view = camera.to_view(jnp.asarray(v, dtype))
    _, ddx, ddy = _planar(gbuffer.tri_id, gbuffer.sample_offsets, view, jnp.asarray(f), jnp.asarray(a, dtype),
                          camera, deriv_from=0)
    return ddx, ddy
