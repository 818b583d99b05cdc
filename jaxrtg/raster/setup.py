"""Triangle setup in JAX: homogeneous edge functions, depth, screen bounding boxes.

Every triangle is rasterized with 2D-homogeneous edge functions (Olano & Greer 1997): with the
eye at the origin of view space and ``d(p)`` the (unnormalised, ``d_z = 1``) view ray through
continuous pixel position ``p``, the edge opposite vertex ``i`` is the plane through the eye and
the other two vertices, with normal ``n_i = v_j x v_k``, and

    E_i(p) = n_i . d(p) = A_i * px + B_i * py + C_i        (affine in the pixel coordinates)
    b_i(p) = E_i(p) / sum_j E_j(p)                         (perspective-correct barycentrics)
    depth(p) = |det(v0, v1, v2)| / sum_j E_j(p)            (view depth along ``forward``)

The edge functions are valid for triangles that cross the eye plane, so near-plane clipping is
exact per sample (``depth >= near``); only the bounding box needs the clipped polygon.

Exact watertightness: ``n`` of an edge is computed from its two endpoints in a canonical
(lexicographic) order and negated when the order was swapped, and every later operation is odd
in ``n``. Two triangles that share an edge (same coordinates, any vertex indices) therefore get
bit-exactly opposite edge functions, and the top-left rule gives a sample exactly on the edge to
exactly one of them.
"""

from __future__ import annotations

import jax.numpy as jnp

# Bounding boxes are widened by this many pixels so that rounding in the projection never
# excludes a sample that the (differently rounded) edge functions cover.
BBOX_EPS = 1.0 / 256.0


def view_constants(camera, dtype):
    """(ax, ay, cx, cy): d(p) = (ax * px + cx, ay * py + cy, 1) for the camera's image."""
    sy = camera.tan_half_fov.astype(dtype)
    sx = sy * (camera.width / camera.height)
    return 2.0 * sx / camera.width, -2.0 * sy / camera.height, -sx, sy


def _canonical_cross(p, q):
    """p x q computed from the lexicographically smaller endpoint first (exactly antisymmetric)."""
    px, py, pz = p[..., 0], p[..., 1], p[..., 2]
    qx, qy, qz = q[..., 0], q[..., 1], q[..., 2]
    swap = (qx < px) | ((qx == px) & ((qy < py) | ((qy == py) & (qz < pz))))
    lo = jnp.where(swap[..., None], q, p)
    hi = jnp.where(swap[..., None], p, q)
    n = jnp.cross(lo, hi)
    return jnp.where(swap[..., None], -n, n)


def degenerate_tolerance(dtype) -> float:
    """Relative |det| below which a triangle counts as degenerate or edge-on (about 1e-5 rad)."""
    return 1e-5 if jnp.dtype(dtype) == jnp.float32 else 1e-12


def triangle_setup(view_vertices, faces, camera):
    """Per-triangle edge coefficients and depth numerator.

    Args:
        view_vertices: (V, 3) view-space vertices (``camera.to_view``), float dtype.
        faces: (F, 3) int32.
        camera: the :class:`~jaxrtg.scene.Camera` (single, not stacked).

    Returns:
        coef: (F, 3, 3) ``[edge i, (A, B, C)]``, oriented so that the inside is E > 0.
        absdet: (F,) |det(v0, v1, v2)| (0 for degenerate or edge-on triangles, see
            :func:`degenerate_tolerance`).
        front: (F,) bool, True where the triangle is counter-clockwise on screen (front facing).
        tri: (F, 3, 3) the view-space triangle vertices.
    """
    dtype = view_vertices.dtype
    tri = view_vertices[faces]  # (F, 3, 3)
    v0, v1, v2 = tri[:, 0], tri[:, 1], tri[:, 2]
    n = jnp.stack([_canonical_cross(v1, v2), _canonical_cross(v2, v0), _canonical_cross(v0, v1)], axis=1)
    # det(v0, v1, v2) = v0 . ((v1 - v0) x (v2 - v0)): exactly 0 for repeated vertices even when
    # the compiler fuses multiply-adds (v x v need not round to 0 then).
    area = jnp.cross(v1 - v0, v2 - v0)
    det = jnp.sum(v0 * area, axis=-1)
    # Degenerate (zero-area) and edge-on triangles (plane through the eye) cover nothing.
    scale = jnp.linalg.norm(area, axis=-1) * jnp.max(jnp.linalg.norm(tri, axis=-1), axis=-1)
    det = jnp.where(jnp.abs(det) > degenerate_tolerance(dtype) * scale, det, 0.0)
    # det > 0 <=> counter-clockwise on screen (view space is left-handed: x right, y up, z forward).
    sign = jnp.sign(det).astype(dtype)
    m = n * sign[:, None, None]
    ax, ay, cx, cy = view_constants(camera, dtype)
    a = m[..., 0] * ax
    b = m[..., 1] * ay
    c = m[..., 0] * cx + m[..., 1] * cy + m[..., 2]
    coef = jnp.stack([a, b, c], axis=-1)
    return coef, jnp.abs(det), det > 0, tri


def top_left(coef):
    """(..., 3) bool: edge owns samples exactly on it (top-left rule, y down).

    An edge is *left* when the inside lies to its right (A > 0) and *top* when it is horizontal
    with the inside below (A == 0, B > 0).
    """
    a, b = coef[..., 0], coef[..., 1]
    return (a > 0) | ((a == 0) & (b > 0))


def clipped_bbox(tri, camera):
    """Screen bounding box of the part of each triangle with near <= z (pixel indices).

    Args:
        tri: (F, 3, 3) view-space triangles.
        camera: single camera.

    Returns:
        (x0, x1, y0, y1): (F,) int32 inclusive pixel ranges clamped to the image, and
        ``visible`` (F,) bool (False when the box is empty or the triangle is beyond near/far).
    """
    dtype = tri.dtype
    near = camera.near.astype(dtype)
    far = camera.far.astype(dtype)
    z = tri[..., 2]
    ok_v = z >= near  # (F, 3)
    a = tri
    b = jnp.roll(tri, -1, axis=1)  # edges (0,1), (1,2), (2,0)
    za, zb = a[..., 2], b[..., 2]
    cross = (za - near) * (zb - near) < 0
    t = jnp.where(cross, (near - za) / jnp.where(cross, zb - za, 1.0), 0.0)
    hit = a + t[..., None] * (b - a)
    hit = hit.at[..., 2].set(jnp.where(cross, near, hit[..., 2]))
    pts = jnp.concatenate([tri, hit], axis=1)  # (F, 6, 3)
    ok = jnp.concatenate([ok_v, cross], axis=1)
    zs = jnp.where(ok, pts[..., 2], 1.0)
    ax, ay, cx, cy = view_constants(camera, dtype)
    # Inverse of d(p): px = (x/z - cx) / ax, py = (y/z - cy) / ay.
    px = (pts[..., 0] / zs - cx) / ax
    py = (pts[..., 1] / zs - cy) / ay
    w, h = camera.width, camera.height
    big = jnp.asarray(jnp.inf, dtype)
    bx0 = jnp.min(jnp.where(ok, px, big), axis=1) - BBOX_EPS
    bx1 = jnp.max(jnp.where(ok, px, -big), axis=1) + BBOX_EPS
    by0 = jnp.min(jnp.where(ok, py, big), axis=1) - BBOX_EPS
    by1 = jnp.max(jnp.where(ok, py, -big), axis=1) + BBOX_EPS
    # Clamp before the int conversion (near-plane points can project very far away).
    to_i = lambda v, hi: jnp.floor(jnp.clip(v, -1.0, hi + 1.0)).astype(jnp.int32)  # noqa: E731
    x0 = jnp.maximum(to_i(bx0, w), 0)
    x1 = jnp.minimum(to_i(bx1, w), w - 1)
    y0 = jnp.maximum(to_i(by0, h), 0)
    y1 = jnp.minimum(to_i(by1, h), h - 1)
    visible = jnp.any(ok, axis=1) & (jnp.min(z, axis=1) <= far) & (x0 <= x1) & (y0 <= y1)
    return x0, x1, y0, y1, visible
