"""Synthetic G-buffers for the anti-aliasing tests: any object with SceneGBuffer's fields works."""

from __future__ import annotations

import dataclasses

import numpy as np
from hypothesis import strategies as st


@dataclasses.dataclass
class SyntheticGBuffer:
    """The fields of ``jaxrtg.raster.SceneGBuffer`` as plain NumPy arrays (see jaxrtg.aa.validate)."""

    tri_id: np.ndarray
    material_id: np.ndarray
    depth: np.ndarray
    position: np.ndarray
    normal: np.ndarray
    uv: np.ndarray
    duv_dx: np.ndarray
    duv_dy: np.ndarray
    sample_offsets: np.ndarray
    pattern: str = "synthetic"


def synthetic_gbuffer(rng: np.random.Generator, h: int, w: int, s: int, *, num_tris: int = 3,
                      num_materials: int = 2, background: float = 0.2, normal_jitter: float = 0.3,
                      depth_jitter: float = 0.05) -> SyntheticGBuffer:
    """A random G-buffer: a few primitives per pixel, jittered normals and depths around a
    per-primitive base, uv near a per-primitive base, small derivatives."""
    tri = rng.integers(0, num_tris, size=(h, w, s)).astype(np.int32)
    tri = np.where(rng.random((h, w, s)) < background, -1, tri).astype(np.int32)
    mat = np.where(tri >= 0, tri % num_materials, -1).astype(np.int32)
    base_n = rng.normal(size=(num_tris, 3))
    base_n /= np.linalg.norm(base_n, axis=-1, keepdims=True)
    base_n[:, 2] = np.abs(base_n[:, 2]) + 0.5
    n = base_n[np.maximum(tri, 0)] + normal_jitter * rng.normal(size=(h, w, s, 3))
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    base_z = rng.uniform(2.0, 10.0, size=num_tris)
    depth = base_z[np.maximum(tri, 0)] * (1.0 + depth_jitter * rng.random((h, w, s)))
    depth = np.where(tri >= 0, depth, np.inf).astype(np.float32)
    offsets = rng.random((s, 2))
    yy, xx = np.mgrid[0:h, 0:w]
    px = np.stack([xx, yy], -1)[:, :, None, :] + offsets
    pos = np.concatenate([px * 0.01, depth[..., None]], axis=-1)
    pos = np.where(tri[..., None] >= 0, pos, 0.0)
    uv = rng.random((num_tris, 2))[np.maximum(tri, 0)] + 0.01 * px
    dx = np.broadcast_to(np.array([0.01, 0.0]), (h, w, s, 2))
    dy = np.broadcast_to(np.array([0.0, -0.01]), (h, w, s, 2))
    f32 = lambda a: np.ascontiguousarray(a, np.float32)  # noqa: E731
    return SyntheticGBuffer(tri, mat, f32(depth), f32(pos), f32(n), f32(uv), f32(dx), f32(dy), f32(offsets))


@st.composite
def gbuffers(draw, sizes=((3, 4),), spp=(4, 16)):
    """Hypothesis strategy: small random G-buffers. Shapes come from short lists (each new shape
    costs a JIT compile of every stage, so the defaults are one non-square size and two sample
    counts); content is drawn freely."""
    h, w = draw(st.sampled_from(sizes))
    s = draw(st.sampled_from(spp))
    seed = draw(st.integers(0, 2**31 - 1))
    kwargs = dict(num_tris=draw(st.integers(1, 4)), background=draw(st.sampled_from([0.0, 0.3])),
                  normal_jitter=draw(st.sampled_from([0.0, 0.05, 0.5])),
                  depth_jitter=draw(st.sampled_from([0.0, 0.01, 0.2])))
    return synthetic_gbuffer(np.random.default_rng(seed), h, w, s, **kwargs)
