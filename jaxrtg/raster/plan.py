"""Host side of the rasterizer: input validation and the static plan (fragment capacity).

The kernel enumerates exactly the (triangle, pixel) pairs inside each small triangle's
clipped, screen-clamped pixel bounding box: an exclusive prefix sum of the box areas gives
every triangle a contiguous range of pair slots, so a triangle costs its box area, never a
fixed worst-case budget. Large triangles (whose box is covered by BLOCK x BLOCK blocks with
little waste) are enumerated the same way as (triangle, block) pairs, and each block is
tested and scattered as one window. Both lists are processed in fixed-size chunks to bound
memory. How many pairs there are depends on the camera,
so :func:`plan_raster` counts them with the same jitted classifier the kernel uses and rounds
the count up to a small set of sizes, so that similar inputs share one compiled kernel.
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

#: (triangle, pixel) pairs tested per chunk of the kernel (times spp samples each).
CHUNK = 1 << 15
#: Large triangles are drawn in BLOCK x BLOCK pixel blocks: one index per block, not per pixel.
BLOCK = 8
#: (triangle, block) pairs per chunk: about as many samples as a pixel chunk.
BLOCK_CHUNK = CHUNK // (BLOCK * BLOCK)
#: Most pairs one call may enumerate (int32 prefix sums).
MAX_PAIRS = 2**31 - 2 * CHUNK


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
        pairs: capacity of the (small triangle, pixel) pair list; a multiple of ``chunk``.
        chunk: pairs per chunk (the kernel loops over ``pairs // chunk`` chunks).
        blocks: capacity of the (large triangle, BLOCK x BLOCK pixel block) list, a multiple
            of ``block_chunk``.
        block_chunk: blocks per chunk.

    Back-face culling is an argument of the kernel, not part of the plan (no recompile).
    """

    width: int
    height: int
    spp: int
    num_faces: int
    num_vertices: int
    pairs: int
    chunk: int
    blocks: int = 1
    block_chunk: int = 1

    def fragment_budget(self) -> int:
        """Sample tests the kernel evaluates per camera."""
        return (self.pairs + self.blocks * BLOCK * BLOCK) * self.spp

    def grown(self) -> "RasterPlan":
        """The same plan with twice the capacities (retry after an overflow)."""
        return dataclasses.replace(self, **_capacity(2 * self.pairs, CHUNK, "pairs", "chunk"),
                                   **_capacity(2 * self.blocks, BLOCK_CHUNK, "blocks", "block_chunk"))


def _capacity(count: int, chunk: int, name: str, chunk_name: str) -> dict:
    cap = round_capacity(max(int(count), 1))
    if cap <= chunk:
        return {name: cap, chunk_name: cap}
    return {name: -(-cap // chunk) * chunk, chunk_name: chunk}


def compute_dtype(vertices) -> jnp.dtype:
    """float64 when x64 is enabled and the vertices are float64, else float32."""
    # canonicalize_dtype follows the jax.enable_x64 context manager too (the config flag does not).
    x64 = jax.dtypes.canonicalize_dtype(np.float64) == np.float64
    if x64 and np.asarray(vertices).dtype == np.float64:
        return jnp.float64
    return jnp.float32


def classify(vertices, faces, camera, cull_backfaces):
    """Per-triangle setup and pixel box (traceable; the kernel and the plan share it).

    Returns:
        dict with coef (F,3,3), absdet (F,), noise (F,3), x0, x1, y0, y1 (F,) int32 inclusive
        pixel box; area (F,) int32 box area in pixels for triangles drawn per pixel, else 0;
        nblocks (F,) int32 number of BLOCK x BLOCK blocks covering the box for triangles drawn
        per block, else 0; nbx (F,) blocks per box row; unresolved (F,) bool, triangles in view
        whose orientation the working precision cannot resolve (see
        :func:`~jaxrtg.raster.setup.triangle_setup`). Culled triangles have area = nblocks = 0.
    """
    view = camera.to_view(vertices)
    coef, absdet, front, tri, noise, unresolved = triangle_setup(view, faces, camera)
    x0, x1, y0, y1, visible = clipped_bbox(tri, camera)
    valid = visible & (absdet > 0) & (front | ~jnp.asarray(cull_backfaces, bool))
    w, h = x1 - x0 + 1, y1 - y0 + 1
    nbx, nby = (w + BLOCK - 1) // BLOCK, (h + BLOCK - 1) // BLOCK
    # Blocks when they waste little (the block area is at most 1.5x the box): large triangles.
    large = 2 * nbx * nby * BLOCK * BLOCK <= 3 * w * h
    area = jnp.where(valid & ~large, w * h, 0)
    nblocks = jnp.where(valid & large, nbx * nby, 0)
    # Packed rows for the kernel: one row gather per fragment group is ~2.5x cheaper than a
    # gather per field. ftab: coef (9), noise (3), |det|; itab: x0, x1, y0, y1, nbx.
    ftab = jnp.concatenate([coef.reshape(-1, 9), noise, absdet[:, None]], axis=1)
    itab = jnp.stack([x0, x1, y0, y1, nbx], axis=1)
    return dict(coef=coef, absdet=absdet, noise=noise, x0=x0, x1=x1, y0=y0, y1=y1, area=area,
                nblocks=nblocks, nbx=nbx, ftab=ftab, itab=itab, unresolved=unresolved & visible)


@functools.partial(jax.jit, static_argnames=("batched",))
def _box_areas(vertices, faces, camera, cull_backfaces, batched: bool):
    def one(cam):
        c = classify(vertices, faces, cam, cull_backfaces)
        return c["area"], c["nblocks"], c["unresolved"]

    return jax.vmap(one)(camera) if batched else one(camera)


def check_inputs(vertices, faces, camera, spp, pattern, cull_backfaces):
    """Eager validation; returns (vertices ndarray, faces int32 ndarray, spp int, batched bool)."""
    if isinstance(vertices, jax.core.Tracer) or isinstance(faces, jax.core.Tracer):
        raise InputError("rasterize plans on the host and cannot be traced; inside jit use "
                         "plan_raster(...) outside and rasterize_planned(plan, ...) inside")
    if not isinstance(camera, Camera):
        raise InputError(f"camera must be a jaxrtg.scene.Camera, got {type(camera).__name__}")
    if any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree.leaves(camera)):
        raise InputError("rasterize plans on the host and cannot take a traced camera; pass cameras "
                         "stacked with jaxrtg.scene.stack_cameras (vmapped inside), or jax.vmap "
                         "rasterize_planned with a plan from plan_raster")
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


def _unresolved_error(v, f, camera, where, dtype) -> InputError:
    """The InputError for a face in view whose plane passes too near the eye for ``dtype``."""
    k, face = (int(where[0]), int(where[1])) if len(where) == 2 else (None, int(where[0]))
    eye = np.asarray(camera.eye, np.float64)
    eye = eye[k] if k is not None else eye
    tri = np.asarray(v, np.float64)[f[face]] - eye
    n = np.cross(tri[1] - tri[0], tri[2] - tri[0])
    d = abs(float(np.dot(tri[0], n))) / max(float(np.linalg.norm(n)), 1e-300)
    r = float(np.linalg.norm(tri, axis=1).max())
    view = f" (camera {k})" if k is not None else ""
    return InputError(
        f"face {face} {f[face].tolist()}: its plane passes {d:.3g} from the eye{view} while its vertices are up "
        f"to {r:.3g} away (ratio {d / max(r, 1e-300):.2g}); {np.dtype(dtype).name} cannot tell which side of "
        f"the plane the eye is on (the rasterizer's valid range, docs/raster.md). Split the face into smaller "
        f"triangles, move the camera off its plane, or rasterize float64 vertices with jax_enable_x64")


def pad_mesh(vertices: np.ndarray, faces: np.ndarray, num_vertices: int, num_faces: int):
    """Pad ``vertices`` to ``num_vertices`` rows with zeros and ``faces`` to ``num_faces``
    rows with degenerate faces [0, 0, 0] (culled: zero area)."""
    v = np.zeros((num_vertices, 3), vertices.dtype)
    v[: len(vertices)] = vertices
    f = np.zeros((num_faces, 3), np.int32)
    f[: len(faces)] = faces
    return v, f


def plan_raster(vertices, faces, camera, *, spp: int = 1, pattern: str = "grid",
                cull_backfaces: bool = False, min_capacity: int = 0, min_faces: int = 64) -> RasterPlan:
    """Validate the input and size the kernel's pair list for it (host; one small jitted pass).

    ``camera`` may be stacked (:func:`jaxrtg.scene.stack_cameras`): capacities are then the
    maximum over the cameras. ``min_capacity`` gives the pair list at least that capacity and
    ``min_faces`` pads the mesh to at least that many faces and vertices: many small inputs
    then share one compiled kernel (used by the tests). ``pattern`` names the sample pattern
    (:func:`~jaxrtg.raster.sample_offsets`); ``cull_backfaces`` sizes the lists for a kernel
    that culls back faces.

    Example:
        >>> import numpy as np
        >>> from jaxrtg.scene import Camera
        >>> cam = Camera.look_at([0, 0, 3], [0, 0, 0], [0, 1, 0], 60.0, 32, 24)
        >>> plan = plan_raster(np.eye(3), [[0, 1, 2]], cam, spp=4)
        >>> plan.spp, plan.width
        (4, 32)
    """
    v, f, spp, batched = check_inputs(vertices, faces, camera, spp, pattern, cull_backfaces)
    return plan_checked(v, f, camera, spp, batched, cull_backfaces, min_capacity, min_faces)[0]


def plan_checked(v, f, camera, spp: int, batched: bool, cull_backfaces, min_capacity, min_faces):
    """:func:`plan_raster` of inputs that passed :func:`check_inputs` (its outputs ``v, f, spp,
    batched``); returns (plan, padded vertices, padded faces, compute dtype), so that the caller
    neither validates nor pads twice."""
    for name, value in (("min_capacity", min_capacity), ("min_faces", min_faces)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise InputError(f"{name} must be a non-negative int, got {value!r}")
    nf = round_capacity(max(len(f), min_faces), 64)
    nv = round_capacity(max(len(v), min_faces), 64)
    vp, fp = pad_mesh(v, f, nv, nf)
    dtype = compute_dtype(v)
    areas, nblocks, unresolved = (np.asarray(a) for a in _box_areas(
        jnp.asarray(vp, dtype), jnp.asarray(fp), camera, cull_backfaces=bool(cull_backfaces), batched=batched))
    areas, nblocks = areas.astype(np.int64), nblocks.astype(np.int64)
    if unresolved.any():
        raise _unresolved_error(v, f, camera, np.argwhere(unresolved)[0], dtype)
    pairs = int(areas.sum(axis=-1).max())
    blocks = int(nblocks.sum(axis=-1).max())
    if max(pairs, blocks * BLOCK * BLOCK) > MAX_PAIRS:
        raise InputError(f"{pairs} (triangle, pixel) pairs and {blocks} blocks exceed the kernel's int32 "
                         f"limit {MAX_PAIRS}; split the mesh or lower the resolution")
    plan = RasterPlan(width=int(camera.width), height=int(camera.height), spp=spp, num_faces=nf,
                      num_vertices=nv, **_capacity(max(pairs, int(min_capacity)), CHUNK, "pairs", "chunk"),
                      **_capacity(max(blocks, int(min_capacity) // (BLOCK * BLOCK)), BLOCK_CHUNK,
                                  "blocks", "block_chunk"))
    return plan, vp, fp, dtype
