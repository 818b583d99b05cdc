"""Per-sample attribute interpolation and exact screen-space derivatives from a GBuffer."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.raster.kernel import GBuffer, edge_values, sample_positions
from jaxrtg.raster.setup import triangle_setup


def _as_columns(attribute, num_vertices: int | None, name: str = "attribute"):
    a = attribute if isinstance(attribute, jax.Array) else np.asarray(attribute)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2 or (num_vertices is not None and a.shape[0] != num_vertices):
        want = f"({num_vertices}, C)" if num_vertices is not None else "(V, C)"
        raise InputError(f"{name} must be per-vertex {want} or (V,), got shape {np.shape(attribute)}")
    return a


@jax.jit
def _interpolate(tri_id, bary, faces, attribute):
    corner = jnp.take(faces, jnp.maximum(tri_id, 0), axis=0)  # (..., 3)
    vals = jnp.take(attribute, corner, axis=0)  # (..., 3, C)
    out = jnp.einsum("...k,...kc->...c", bary.astype(vals.dtype), vals)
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


@jax.jit
def _derivatives(tri_id, offsets, view_vertices, faces, attribute, camera):
    coef = triangle_setup(view_vertices, faces, camera)[0]
    h, w, _ = tri_id.shape
    px, py = sample_positions(w, h, offsets.astype(coef.dtype))
    e, c = edge_values(coef, tri_id, px, py)  # 3 x (H, W, S); c[i][k]: A, B, C of edge i
    total = e[0] + e[1] + e[2]
    safe = jnp.where(total != 0, total, 1.0)
    vals = jnp.take(attribute, jnp.take(faces, jnp.maximum(tri_id, 0), axis=0), axis=0)  # (H,W,S,3,C)
    hit = (tri_id >= 0)[..., None]
    out = []
    for k in (0, 1):  # d/dpx uses A, d/dpy uses B: db_i = (dE_i - b_i * sum dE) / sum E
        de_sum = c[0][k] + c[1][k] + c[2][k]
        d = sum(((c[i][k] - e[i] / safe * de_sum) / safe)[..., None].astype(vals.dtype) * vals[..., i, :]
                for i in range(3))
        out.append(jnp.where(hit, d, 0.0))
    return out[0], out[1]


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
    return _derivatives(gbuffer.tri_id, gbuffer.sample_offsets, view, jnp.asarray(f), jnp.asarray(a, dtype), camera)
