"""NumPy reference rasterizer and point splatter: one triangle at a time, written to be read.

Same conventions as :mod:`jaxrtg.raster` (and the same signature for :func:`rasterize`):

- pixel (x, y) covers [x, x+1) x [y, y+1), y down; sample s of pixel (x, y) is at
  (x + ox[s], y + oy[s]);
- a triangle covers a sample when the sample is strictly inside, or on an edge that the
  top-left rule assigns to it (a *left* edge has the inside to its right, a *top* edge is
  horizontal with the inside below); "on the edge" means within a rounding bound of it
  (|E_i| <= 8 eps |lo| |hi - lo| |d(p)|), so that samples at shared vertices are decided
  consistently by the rule rather than by rounding noise;
- edge functions are 2D-homogeneous: with the eye at the view-space origin and d(p) the view ray
  through pixel position p (d_z = 1), E_i(p) = d(p) . (v_j x v_k); barycentrics b_i = E_i / sum E
  are perspective-correct and depth = |det(v0, v1, v2)| / sum E;
- samples with depth outside [near, far] are rejected (exact near-plane clipping);
- the nearest triangle wins; exact depth ties go to the smaller triangle index (triangles are
  drawn in index order and replace a sample only when strictly nearer).

Never imports jit code: cameras and scenes are read through their array fields (the one
exception class, ``jaxrtg.InputError``, is plain Python).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from jaxrtg.errors import InputError

PATTERNS = ("grid", "rotated", "halton")
EDGE_ULPS = 8.0  # see jaxrtg.raster.setup: edge values within rounding of 0 count as 0
DET_ULPS = 16.0  # and a det within DET_ULPS * eps * |v| |e1| |e2| of 0 is an edge-on triangle


def _radical_inverse(i: int, base: int) -> float:
    r, f = 0.0, 1.0 / base
    while i > 0:
        r += (i % base) * f
        i //= base
        f /= base
    return r


def sample_offsets(spp: int, *, pattern: str = "grid") -> np.ndarray:
    """(spp, 2) float64 offsets in [0, 1)^2 (see jaxrtg.raster.patterns for the definitions)."""
    if pattern not in PATTERNS:
        raise InputError(f"unknown sample pattern {pattern!r}")
    n = math.isqrt(spp)
    if pattern == "halton":
        return np.array([[_radical_inverse(k, 2), _radical_inverse(k, 3)] for k in range(1, spp + 1)])
    if n * n != spp:
        raise InputError(f"pattern {pattern!r} needs spp to be a perfect square")
    out = []
    for k in range(spp):
        i, j = divmod(k, n)
        if pattern == "grid":
            out.append([(j + 0.5) / n, (i + 0.5) / n])
        else:  # rotated grid: lattice spanned by (n, 1)/spp and (-1, n)/spp
            out.append([(j * n + (n - 1 - i) + 0.5) / spp, (i * n + j + 0.5) / spp])
    return np.array(out, np.float64)


def _camera(camera) -> SimpleNamespace:
    f = lambda a: np.asarray(a, np.float64)  # noqa: E731
    return SimpleNamespace(eye=f(camera.eye), basis=np.stack([f(camera.right), f(camera.up), f(camera.forward)]),
                           tan=float(camera.tan_half_fov), near=float(camera.near), far=float(camera.far),
                           width=int(camera.width), height=int(camera.height))


def _cross_canonical(p, q):
    """p x q = lo x (hi - lo), computed from the lexicographically smaller point ``lo`` (so that
    q x p is exactly its negation), and the scale |lo| |hi - lo| of its rounding error."""
    lo, hi, sign = (q, p, -1.0) if tuple(q) < tuple(p) else (p, q, 1.0)
    return sign * np.cross(lo, hi - lo), np.linalg.norm(lo) * np.linalg.norm(hi - lo)


def _edge_coefficients(tri, cam):
    """(3, 3) rows (A, B, C) with E_i(px, py) = A px + B py + C (inside > 0), |det|, front."""
    v0, v1, v2 = tri
    edges = [_cross_canonical(v1, v2), _cross_canonical(v2, v0), _cross_canonical(v0, v1)]
    n = np.stack([e[0] for e in edges])
    e1, e2 = v1 - v0, v2 - v0
    area = np.cross(e1, e2)
    near = min(tri, key=lambda v: float(np.dot(v, v)))  # det from the vertex nearest the eye
    det = float(np.dot(near, area))
    # Collinear (zero-area) and edge-on triangles (plane through the eye, to within the rounding
    # bound of det) cover nothing.
    eps = np.finfo(np.float64).eps
    bound = DET_ULPS * eps * np.linalg.norm(e1) * np.linalg.norm(e2)
    if np.linalg.norm(area) <= bound or abs(det) <= bound * np.linalg.norm(near):
        det = 0.0
    m = n * np.sign(det)
    sy = cam.tan
    sx = sy * (cam.width / cam.height)
    ax, ay, cx, cy = 2.0 * sx / cam.width, -2.0 * sy / cam.height, -sx, sy
    # d(px, py) = (ax px + cx, ay py + cy, 1)
    coef = np.stack([m[:, 0] * ax, m[:, 1] * ay, m[:, 0] * cx + m[:, 1] * cy + m[:, 2]], axis=1)
    # Rounding bound of E_i per unit |d(p)|: |E_i| below it counts as exactly on the edge.
    noise = EDGE_ULPS * np.finfo(np.float64).eps * np.array([e[1] for e in edges])
    return coef, abs(det), det > 0, noise


def _bbox(tri, cam):
    """Inclusive pixel box (x0, x1, y0, y1) of the triangle's part with z >= near, or None."""
    pts = [v for v in tri if v[2] >= cam.near]
    for a, b in ((tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0])):
        if (a[2] - cam.near) * (b[2] - cam.near) < 0:  # edge crosses the near plane
            t = (cam.near - a[2]) / (b[2] - a[2])
            p = a + t * (b - a)
            pts.append(np.array([p[0], p[1], cam.near]))
    if not pts or min(v[2] for v in tri) > cam.far:
        return None
    sy = cam.tan
    sx = sy * cam.width / cam.height
    xs = [(p[0] / p[2] / sx + 1.0) * 0.5 * cam.width for p in pts]
    ys = [(1.0 - p[1] / p[2] / sy) * 0.5 * cam.height for p in pts]
    eps = 1.0 / 256.0  # generous: the box only limits the work, coverage decides
    clamp = lambda v, hi: int(math.floor(min(max(v, -1.0), hi + 1.0)))  # noqa: E731
    x0, x1 = max(clamp(min(xs) - eps, cam.width), 0), min(clamp(max(xs) + eps, cam.width), cam.width - 1)
    y0, y1 = max(clamp(min(ys) - eps, cam.height), 0), min(clamp(max(ys) + eps, cam.height), cam.height - 1)
    if x0 > x1 or y0 > y1:
        return None
    return x0, x1, y0, y1


def rasterize(vertices, faces, camera, *, spp: int = 1, pattern: str = "grid", cull_backfaces: bool = False):
    """Reference rasterizer: same signature and results as ``jaxrtg.raster.rasterize``.

    Returns a namespace with tri_id (H, W, S) int32 (-1 background), depth (H, W, S) float64
    (+inf background), bary (H, W, S, 3) float64 and sample_offsets (S, 2).
    """
    cam = _camera(camera)
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or not np.all(np.isfinite(v)):
        raise InputError("vertices must be finite (V, 3)")
    if f.ndim != 2 or f.shape[1] != 3:
        raise InputError("faces must be (F, 3)")
    offsets = sample_offsets(spp, pattern=pattern)
    w, h, s = cam.width, cam.height, len(offsets)
    view = (v - cam.eye) @ cam.basis.T
    tri_id = np.full((h, w, s), -1, np.int32)
    depth = np.full((h, w, s), np.inf)
    bary = np.zeros((h, w, s, 3))
    for t, face in enumerate(f):
        tri = view[face]
        coef, absdet, front, noise = _edge_coefficients(tri, cam)
        if absdet == 0 or (cull_backfaces and not front):
            continue
        box = _bbox(tri, cam)
        if box is None:
            continue
        x0, x1, y0, y1 = box
        sy = cam.tan
        sx = sy * cam.width / cam.height
        ax, ay, cx, cy = 2.0 * sx / cam.width, -2.0 * sy / cam.height, -sx, sy  # d(p) = (ax px + cx, ay py + cy, 1)
        px = np.arange(x0, x1 + 1, dtype=np.float64)[None, :, None] + offsets[:, 0]  # (1, bw, S)
        py = np.arange(y0, y1 + 1, dtype=np.float64)[:, None, None] + offsets[:, 1]  # (bh, 1, S)
        e = [a * px + b * py + c for a, b, c in coef]  # three (bh, bw, S) edge functions
        ray_len = np.sqrt((ax * px + cx) ** 2 + (ay * py + cy) ** 2 + 1.0)  # |d(p)|
        inside = np.ones(np.broadcast_shapes(px.shape, py.shape), bool)
        for (a, b, _), ei, tol in zip(coef, e, noise):
            owns_edge = a > 0 or (a == 0 and b > 0)  # top-left rule
            on_edge = np.abs(ei) <= tol * ray_len
            inside &= ((ei > 0) & ~on_edge) | (on_edge & owns_edge)
        total = e[0] + e[1] + e[2]
        with np.errstate(divide="ignore", invalid="ignore"):
            z = absdet / total
        inside &= (z >= cam.near) & (z <= cam.far)
        region = (slice(y0, y1 + 1), slice(x0, x1 + 1))
        nearer = inside & (z < depth[region])  # strictly nearer: the smaller id keeps ties
        depth[region] = np.where(nearer, z, depth[region])
        tri_id[region] = np.where(nearer, t, tri_id[region])
        for i in range(3):
            bary[region + (slice(None), i)] = np.where(nearer, e[i] / np.where(nearer, total, 1.0),
                                                        bary[region + (slice(None), i)])
    return SimpleNamespace(tri_id=tri_id, depth=depth, bary=bary, sample_offsets=offsets)


def gbuffer(scene, camera=None, *, spp: int = 16, pattern: str = "rotated", cull_backfaces: bool = False):
    """Reference deferred G-buffer: same signature and fields as ``jaxrtg.raster.gbuffer``, float64.

    Per sample: tri_id, material_id (-1 background), depth, world position, normal (the scene's
    normals interpolated and renormalised, else the face normal normalize((v1 - v0) x (v2 - v0))),
    uv and its exact screen derivatives duv_dx, duv_dy (d/dpx of sum a_i E_i / sum E_i, per
    pixel), sample_offsets and pattern, as a namespace of NumPy arrays; zeros on background.
    """
    camera = scene.camera if camera is None else camera
    if camera is None:
        raise InputError(f"scene {scene.name!r} has no default camera; pass camera=")
    g = rasterize(scene.vertices, scene.faces, camera, spp=spp, pattern=pattern, cull_backfaces=cull_backfaces)
    cam = _camera(camera)
    v = np.asarray(scene.vertices, np.float64)
    f = np.asarray(scene.faces)
    hit = g.tri_id >= 0
    t = np.maximum(g.tri_id, 0)
    corners = f[t]  # (H, W, S, 3) vertex indices of each sample's triangle

    def interpolate(attr):
        a = np.asarray(attr, np.float64)[corners]  # (H, W, S, 3 corners, C)
        return np.where(hit[..., None], np.einsum("hwsi,hwsic->hwsc", g.bary, a), 0.0)

    position = interpolate(v)
    if scene.normals is not None:
        n = interpolate(scene.normals)
    else:
        tri = v[f]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])[t]
    length = np.linalg.norm(n, axis=-1, keepdims=True)
    normal = np.where(hit[..., None] & (length > 0), n / np.where(length > 0, length, 1.0), 0.0)
    zeros = np.zeros(g.tri_id.shape + (2,))
    uv, duv_dx, duv_dy = zeros, zeros, zeros
    if scene.uv is not None:
        uv = interpolate(scene.uv)
        view = (v - cam.eye) @ cam.basis.T
        coef = np.stack([_edge_coefficients(view[face], cam)[0] for face in f])[t]  # (H, W, S, 3, 3)
        h, w, _ = g.tri_id.shape
        px = np.arange(w)[None, :, None] + g.sample_offsets[:, 0]
        py = np.arange(h)[:, None, None] + g.sample_offsets[:, 1]
        e = coef[..., 0] * px[..., None] + coef[..., 1] * py[..., None] + coef[..., 2]  # (H, W, S, 3)
        total = np.where(hit, e.sum(axis=-1), 1.0)[..., None]
        a = np.asarray(scene.uv, np.float64)[corners]  # (H, W, S, 3, 2)
        for k, out in ((0, "dx"), (1, "dy")):  # d(sum a_i E_i / sum E_i) = (sum a_i c_i - a sum c_i) / sum E
            c = coef[..., k]
            d = (np.einsum("hwsi,hwsic->hwsc", c, a) - uv * c.sum(axis=-1, keepdims=True)) / total
            d = np.where(hit[..., None], d, 0.0)
            duv_dx, duv_dy = (d, duv_dy) if out == "dx" else (duv_dx, d)
    material = np.where(hit, np.asarray(scene.face_material)[t], -1).astype(np.int32)
    return SimpleNamespace(tri_id=g.tri_id, material_id=material, depth=g.depth, position=position, normal=normal,
                           uv=uv, duv_dx=duv_dx, duv_dy=duv_dy, sample_offsets=g.sample_offsets, pattern=pattern)


def splat_points(points, depth, map_index, num_maps: int, resolution: int, *, return_ids: bool = False):
    """Reference point splatting: point k lands in pixel floor(points[k]) of map map_index[k].

    Points are continuous pixel coordinates in [0, R)^2 (x right, y down); points outside, with
    a map index outside [0, num_maps) or a non-finite depth are dropped. Returns (num_maps, R, R)
    depth (+inf empty) and, with ``return_ids``, (num_maps, R, R) int32 point ids (-1 empty;
    smallest index among equal depths).
    """
    pts = np.asarray(points, np.float64)
    d = np.asarray(depth, np.float64)
    m = np.asarray(map_index)
    r = int(resolution)
    out = np.full((num_maps, r, r), np.inf)
    ids = np.full((num_maps, r, r), -1, np.int32)
    for k in range(len(d)):
        if not np.all(np.isfinite(pts[k])):
            continue
        x, y = math.floor(pts[k, 0]), math.floor(pts[k, 1])
        if not (0 <= m[k] < num_maps and 0 <= x < r and 0 <= y < r and np.isfinite(d[k])):
            continue
        if d[k] < out[m[k], y, x]:
            out[m[k], y, x] = d[k]
            ids[m[k], y, x] = k
    return (out, ids) if return_ids else out
