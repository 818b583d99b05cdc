"""Host side of the rasterizer: input validation and the static plan (bucket capacities).

Triangles are binned by the size of their clipped, screen-clamped pixel bounding box: a triangle
whose box fits in K x K pixels goes to bucket K (one K x K block of fragments per triangle);
larger triangles are cut into (triangle, 32 x 32 screen tile) pairs. Bucket populations depend on
the camera, so :func:`plan_raster` counts them with the same jitted classifier the kernel uses
and rounds each count up to a small set of sizes (so that similar inputs share one compile).
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.raster.patterns import check_pattern
from jaxrtg.raster.setup import clipped_bbox, triangle_setup
from jaxrtg.scene.camera import Camera

#: Bucket block sizes (kx, ky) in pixels, by increasing area: a triangle whose box fits in
#: kx x ky pixels is drawn as one such block. Rectangular buckets keep thin triangles cheap.
BUCKETS = ((1, 1), (2, 2), (4, 2), (2, 4), (4, 4), (8, 4), (4, 8), (8, 8), (16, 8), (8, 16),
           (16, 16), (32, 32))
#: Screen tile size for triangles larger than the largest bucket.
TILE = 32


def round_capacity(n: int, minimum: int = 16) -> int:
    """Smallest of {2^k, 1.25 * 2^k, 1.5 * 2^k, 1.75 * 2^k} >= n (0 stays 0): at most 25 % waste."""
    n = int(n)
    if n <= 0:
        return 0
    n = max(n, minimum)
    p = 1 << (n - 1).bit_length()  # next power of two >= n
    for frac in (5, 6, 7):
        c = (p // 2) * frac // 4
        if c >= n:
            return c
    return p


@dataclasses.dataclass(frozen=True)
class RasterPlan:
    """Static shapes of one rasterization (hashable: a static argument of the jitted kernel).

    Attributes:
        width, height, spp: image size and samples per pixel (the offsets themselves are an
            argument of the kernel, so that every pattern shares one compile).
        num_faces: padded face count the kernel is compiled for (>= the real count).
        num_vertices: padded vertex count.
        capacities: per bucket of :data:`BUCKETS`, how many triangles it holds.
        tile_triangles: capacity for triangles larger than every bucket.
        tile_pairs: capacity for (large triangle, screen tile) pairs.
        cull_backfaces: drop triangles that are clockwise on screen.
    """

    width: int
    height: int
    spp: int
    num_faces: int
    num_vertices: int
    capacities: tuple
    tile_triangles: int
    tile_pairs: int
    cull_backfaces: bool = False

    def fragment_budget(self) -> int:
        """Fragments (sample tests) the kernel evaluates per camera."""
        blocks = sum(c * kx * ky for c, (kx, ky) in zip(self.capacities, BUCKETS))
        return (blocks + self.tile_pairs * TILE * TILE) * self.spp

    def grown(self) -> "RasterPlan":
        """The same plan with every non-zero capacity doubled (retry after an overflow)."""
        return dataclasses.replace(
            self, capacities=tuple(2 * c for c in self.capacities),
            tile_triangles=2 * self.tile_triangles, tile_pairs=2 * self.tile_pairs)


def compute_dtype(vertices) -> jnp.dtype:
    """float64 when x64 is enabled and the vertices are float64, else float32."""
    if jax.config.jax_enable_x64 and np.asarray(vertices).dtype == np.float64:
        return jnp.float64
    return jnp.float32


def classify(vertices, faces, camera, cull_backfaces: bool):
    """Per-triangle setup and bucket index (traceable; the kernel and the plan share it).

    Returns:
        dict with coef (F,3,3), absdet (F,), x0, x1, y0, y1 (F,) int32, bucket (F,) int32
        (-1 culled, ``len(BUCKETS)`` for tiled), ntiles (F,) int32.
    """
    view = camera.to_view(vertices)
    coef, absdet, front, tri = triangle_setup(view, faces, camera)
    x0, x1, y0, y1, visible = clipped_bbox(tri, camera)
    valid = visible & (absdet > 0)
    if cull_backfaces:
        valid = valid & front
    w, h = x1 - x0 + 1, y1 - y0 + 1
    bucket = jnp.full(w.shape, len(BUCKETS), jnp.int32)
    for b in reversed(range(len(BUCKETS))):  # first (smallest) fitting bucket wins
        kx, ky = BUCKETS[b]
        bucket = jnp.where((w <= kx) & (h <= ky), b, bucket)
    bucket = jnp.where(valid, bucket, -1)
    ntiles = (x1 // TILE - x0 // TILE + 1) * (y1 // TILE - y0 // TILE + 1)
    ntiles = jnp.where(bucket == len(BUCKETS), ntiles, 0)
    return dict(coef=coef, absdet=absdet, x0=x0, x1=x1, y0=y0, y1=y1, bucket=bucket, ntiles=ntiles)


@functools.partial(jax.jit, static_argnames=("cull_backfaces", "batched"))
def _bucket_counts(vertices, faces, camera, cull_backfaces: bool, batched: bool):
    def one(cam):
        c = classify(vertices, faces, cam, cull_backfaces)
        counts = jnp.stack([jnp.sum(c["bucket"] == b) for b in range(len(BUCKETS) + 1)])
        return counts.astype(jnp.int32), jnp.sum(c["ntiles"])

    if batched:
        counts, pairs = jax.vmap(one)(camera)
        return counts.max(axis=0), pairs.max()
    return one(camera)


def check_inputs(vertices, faces, camera, spp, pattern, cull_backfaces):
    """Eager validation; returns (vertices ndarray, faces int32 ndarray, spp int, batched bool)."""
    if isinstance(vertices, jax.core.Tracer) or isinstance(faces, jax.core.Tracer):
        raise InputError("rasterize plans on the host and cannot be traced; inside jit use "
                         "plan_raster(...) outside and rasterize_planned(plan, ...) inside")
    if not isinstance(camera, Camera):
        raise InputError(f"camera must be a jaxrtg.scene.Camera, got {type(camera).__name__}")
    v = np.asarray(vertices)
    if v.ndim != 2 or v.shape[1] != 3 or v.dtype.kind not in "fiu":
        raise InputError(f"vertices must be a (V, 3) real array, got shape {v.shape} dtype {v.dtype}")
    if not np.all(np.isfinite(v)):
        bad = int(np.argwhere(~np.isfinite(v))[0, 0])
        raise InputError(f"vertex {bad} has NaN or inf coordinates: {v[bad].tolist()}")
    f = np.asarray(faces)
    if f.ndim != 2 or f.shape[1] != 3:
        raise InputError(f"faces must be (F, 3) triangles, got shape {f.shape}")
    if f.dtype.kind not in "iu":
        raise InputError(f"faces must be an integer array, got dtype {f.dtype}")
    if f.size and (f.min() < 0 or f.max() >= len(v)):
        bad = int(np.argwhere((f < 0) | (f >= len(v)))[0, 0])
        raise InputError(f"face {bad} {f[bad].tolist()} indexes a vertex outside [0, {len(v)})")
    spp = check_pattern(spp, pattern)
    if not isinstance(cull_backfaces, (bool, np.bool_)):
        raise InputError(f"cull_backfaces must be a bool, got {cull_backfaces!r}")
    batched = np.ndim(camera.eye) == 2
    if np.ndim(camera.eye) not in (1, 2):
        raise InputError(f"camera.eye must be (3,) or stacked (B, 3), got shape {np.shape(camera.eye)}")
    if camera.width * camera.height * spp >= 2**31 - 1:
        raise InputError(f"{camera.width}x{camera.height}x{spp} samples overflow int32 sample indices")
    return v, f.astype(np.int32), spp, batched


def pad_mesh(vertices: np.ndarray, faces: np.ndarray, num_vertices: int, num_faces: int):
    """Pad with zero vertices and degenerate faces [0, 0, 0] (culled: zero area)."""
    v = np.zeros((num_vertices, 3), vertices.dtype)
    v[: len(vertices)] = vertices
    f = np.zeros((num_faces, 3), np.int32)
    f[: len(faces)] = faces
    return v, f


def plan_raster(vertices, faces, camera, *, spp: int = 1, pattern: str = "grid",
                cull_backfaces: bool = False, min_capacity: int = 0, min_faces: int = 64) -> RasterPlan:
    """Validate the input and size the kernel's buckets for it (host; one small jitted pass).

    ``camera`` may be stacked (:func:`jaxrtg.scene.stack_cameras`): capacities are then the
    maximum over the cameras. ``min_capacity`` gives every bucket (and the tile-pair list) at
    least that capacity and ``min_faces`` pads the mesh to at least that many faces and
    vertices: many small inputs then share one compiled kernel (used by the tests).

    Example:
        >>> import numpy as np
        >>> from jaxrtg.scene import Camera
        >>> cam = Camera.look_at([0, 0, 3], [0, 0, 0], [0, 1, 0], 60.0, 32, 24)
        >>> plan = plan_raster(np.eye(3), [[0, 1, 2]], cam, spp=4)
        >>> plan.spp, plan.width
        (4, 32)
    """
    v, f, spp, batched = check_inputs(vertices, faces, camera, spp, pattern, cull_backfaces)
    nf = round_capacity(max(len(f), min_faces), 64)
    nv = round_capacity(max(len(v), min_faces), 64)
    vp, fp = pad_mesh(v, f, nv, nf)
    dtype = compute_dtype(v)
    counts, pairs = _bucket_counts(jnp.asarray(vp, dtype), jnp.asarray(fp), camera,
                                   cull_backfaces=bool(cull_backfaces), batched=batched)
    counts = np.maximum(np.asarray(counts), int(min_capacity))
    return RasterPlan(
        width=int(camera.width), height=int(camera.height), spp=spp,
        num_faces=nf, num_vertices=nv,
        capacities=tuple(round_capacity(c) for c in counts[:-1]),
        tile_triangles=round_capacity(counts[-1]), tile_pairs=round_capacity(max(int(pairs), int(min_capacity))),
        cull_backfaces=bool(cull_backfaces))
