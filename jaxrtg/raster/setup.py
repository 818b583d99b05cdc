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

Rounding near vertices: where several edges meet, rounding noise in the edge functions could
make a sample within ~1e-6 px of a shared vertex fall in two fan triangles or in none. Edge
values within a rounding bound of zero, ``|E| <= EDGE_ULPS * eps * |lo| |hi - lo| |d(p)|`` (the same
bound for both triangles of an edge), are therefore treated as exactly zero and decided by the
top-left rule, which is what exact arithmetic does for a sample on an edge or a vertex.
"""

from __future__ import annotations

import jax.numpy as jnp

# Bounding boxes are widened by this many pixels so that rounding in the projection never
# excludes a sample that the (differently rounded) edge functions cover.
BBOX_EPS = 1.0 / 256.0
#: Edge values below this many ulps of |lo| |hi - lo| |d(p)| count as zero (see module docstring).
EDGE_ULPS = 8.0


def view_constants(camera, dtype):
    """(ax, ay, cx, cy): d(p) = (ax * px + cx, ay * py + cy, 1) for the camera's image."""
    sy = camera.tan_half_fov.astype(dtype)
    sx = sy * (camera.width / camera.height)
    return 2.0 * sx / camera.width, -2.0 * sy / camera.height, -sx, sy


def _canonical_cross(p, q):
    """p x q for (..., 3)-component tuples, computed from the lexicographically smaller
    endpoint first and negated when swapped, so that q x p is bit-exactly its negation.
    Also returns |lo| |hi - lo|, the scale of its rounding error (the same for both orders)."""
    (px, py, pz), (qx, qy, qz) = p, q
    swap = (qx < px) | ((qx == px) & ((qy < py) | ((qy == py) & (qz < pz))))
    lx, ly, lz = (jnp.where(swap, b, a) for a, b in ((px, qx), (py, qy), (pz, qz)))
    hx, hy, hz = (jnp.where(swap, a, b) for a, b in ((px, qx), (py, qy), (pz, qz)))
    sign = jnp.where(swap, -1.0, 1.0).astype(px.dtype)
    # lo x hi == lo x (hi - lo): the edge vector form keeps short, distant edges accurate
    # (error ~ eps |lo| |hi - lo| instead of eps |lo| |hi|).
    ex, ey, ez = hx - lx, hy - ly, hz - lz
    n = (ly * ez - lz * ey, lz * ex - lx * ez, lx * ey - ly * ex)
    scale = jnp.sqrt(lx * lx + ly * ly + lz * lz) * jnp.sqrt(ex * ex + ey * ey + ez * ez)
    return tuple(sign * c for c in n), scale


#: Rounding bound of det(v0, v1, v2) in ulps of |v| |e1| |e2| (see :func:`triangle_setup`).
DET_ULPS = 16.0


def triangle_setup(view_vertices, faces, camera):
    """Per-triangle edge coefficients and depth numerator.

    Args:
        view_vertices: (V, 3) view-space vertices (``camera.to_view``), float dtype.
        faces: (F, 3) int32.
        camera: the :class:`~jaxrtg.scene.Camera` (single, not stacked).

    Returns:
        coef: (F, 3, 3) ``[edge i, (A, B, C)]``, oriented so that the inside is E > 0.
        absdet: (F,) |det(v0, v1, v2)|, 0 for triangles that cover nothing: collinear or repeated
            vertices, and planes through the eye (edge-on) to within rounding.
        front: (F,) bool, True where the triangle is counter-clockwise on screen (front facing).
        tri: (F, 3, 3) the view-space triangle vertices.
        noise: (F, 3) per edge, the rounding bound of E_i per unit |d(p)| (see
            :func:`edge_inside`).
        unresolved: (F,) bool, the triangle is not collinear but its det (the eye's distance from
            its plane times twice its area) lies within rounding of 0 without being exactly 0:
            the working precision cannot tell an edge-on triangle from a large one whose plane
            passes very near the eye (see docs/raster.md, "Valid range").

    The det is computed as ``v . ((v1 - v0) x (v2 - v0))`` with v the vertex nearest the eye
    (equal to ``v0 . (...)`` in exact arithmetic): its rounding error is at most about
    ``DET_ULPS * eps * |v| |e1| |e2|``, which is what decides "within rounding of 0".
    """
    dtype = view_vertices.dtype
    tri = view_vertices[faces]  # (F, 3, 3)
    # Components as (F, 3) arrays over the corners; rolling the corner axis gives the edges:
    # edge i runs from corner i+1 to corner i+2, opposite corner i.
    x, y, z = tri[..., 0], tri[..., 1], tri[..., 2]
    r1 = lambda a: jnp.roll(a, -1, axis=1)  # noqa: E731
    r2 = lambda a: jnp.roll(a, -2, axis=1)  # noqa: E731
    (nx, ny, nz), cross_scale = _canonical_cross((r1(x), r1(y), r1(z)), (r2(x), r2(y), r2(z)))  # (F, 3)
    # det(v0, v1, v2) = v . ((v1 - v0) x (v2 - v0)): exactly 0 for repeated vertices even when
    # the compiler fuses multiply-adds (v x v need not round to 0 then).
    ex, ey, ez = x - x[:, :1], y - y[:, :1], z - z[:, :1]  # corner - v0; column 0 is zero
    ax_ = ey[:, 1] * ez[:, 2] - ez[:, 1] * ey[:, 2]
    ay_ = ez[:, 1] * ex[:, 2] - ex[:, 1] * ez[:, 2]
    az_ = ex[:, 1] * ey[:, 2] - ey[:, 1] * ex[:, 2]
    r2v = x * x + y * y + z * z  # (F, 3) squared distances of the corners from the eye
    near = jnp.argmin(r2v, axis=1)[:, None]
    pick = lambda a: jnp.take_along_axis(a, near, axis=1)[:, 0]  # noqa: E731
    det = pick(x) * ax_ + pick(y) * ay_ + pick(z) * az_
    eps = jnp.finfo(dtype).eps
    edges = jnp.sqrt(ex[:, 1] ** 2 + ey[:, 1] ** 2 + ez[:, 1] ** 2) * jnp.sqrt(ex[:, 2] ** 2 + ey[:, 2] ** 2 + ez[:, 2] ** 2)
    collinear = jnp.sqrt(ax_ * ax_ + ay_ * ay_ + az_ * az_) <= DET_ULPS * eps * edges
    within = jnp.abs(det) <= DET_ULPS * eps * jnp.sqrt(pick(r2v)) * edges
    unresolved = ~collinear & within & (det != 0)
    # Collinear (zero-area) and edge-on triangles (plane through the eye) cover nothing.
    det = jnp.where(collinear | within, 0.0, det)
    # det > 0 <=> counter-clockwise on screen (view space is left-handed: x right, y up, z forward).
    sign = jnp.sign(det).astype(dtype)[:, None]
    mx, my, mz = nx * sign, ny * sign, nz * sign
    ax, ay, cx, cy = view_constants(camera, dtype)
    coef = jnp.stack([mx * ax, my * ay, mx * cx + my * cy + mz], axis=-1)
    noise = EDGE_ULPS * eps * cross_scale
    return coef, jnp.abs(det), det > 0, tri, noise, unresolved


def ray_norm(px, py, camera, dtype):
    """|d(p)| of the view ray d = (ax px + cx, ay py + cy, 1) through pixel position p."""
    ax, ay, cx, cy = view_constants(camera, dtype)
    dx, dy = ax * px + cx, ay * py + cy
    return jnp.sqrt(dx * dx + dy * dy + 1.0)


def edge_inside(e, tol, owns):
    """Sample on the inner side of an edge: E > tol, or |E| <= tol and the edge owns it
    (top-left rule). ``tol`` = noise * |d(p)|, identical for both triangles of an edge."""
    return (e > tol) | ((jnp.abs(e) <= tol) & owns)


def top_left(a, b):
    """Edge owns samples exactly on it (top-left rule, y down), from its coefficients A, B.

    An edge is *left* when the inside lies to its right (A > 0) and *top* when it is horizontal
    with the inside below (A == 0, B > 0).
    """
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
    x, y, z = tri[..., 0], tri[..., 1], tri[..., 2]  # (F, 3) each
    ok_v = z >= near
    bx_, by_, bz_ = (jnp.roll(a, -1, axis=1) for a in (x, y, z))  # edges (0,1), (1,2), (2,0)
    cross = (z - near) * (bz_ - near) < 0
    t = jnp.where(cross, (near - z) / jnp.where(cross, bz_ - z, 1.0), 0.0)
    hx, hy = x + t * (bx_ - x), y + t * (by_ - y)
    ok = jnp.concatenate([ok_v, cross], axis=1)  # (F, 6): corners, then near-plane crossings
    xs = jnp.concatenate([x, hx], axis=1)
    ys = jnp.concatenate([y, hy], axis=1)
    zs = jnp.where(ok, jnp.concatenate([z, jnp.broadcast_to(near, z.shape)], axis=1), 1.0)
    ax, ay, cx, cy = view_constants(camera, dtype)
    # Inverse of d(p): px = (x/z - cx) / ax, py = (y/z - cy) / ay.
    px = (xs / zs - cx) / ax
    py = (ys / zs - cy) / ay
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
