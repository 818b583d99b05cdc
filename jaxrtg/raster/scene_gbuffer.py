"""Deferred G-buffer of a :class:`~jaxrtg.scene.Scene`: everything a deferred shader needs per sample."""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.errors import InputError
from jaxrtg.raster.attributes import _planar
from jaxrtg.raster.plan import compute_dtype
from jaxrtg.raster.driver import rasterize
from jaxrtg.scene.camera import Camera
from jaxrtg.scene.scene import Scene


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SceneGBuffer:
    """Per-sample G-buffer of a scene (H, W image, S samples per pixel).

    Attributes:
        tri_id: (H, W, S) int32 face index, -1 background.
        material_id: (H, W, S) int32 index into ``scene.materials``, -1 background.
        depth: (H, W, S) float32 view depth along ``camera.forward``, +inf background.
        position: (H, W, S, 3) float32 world position (zeros on background).
        normal: (H, W, S, 3) float32 unit shading normal: ``scene.normals`` interpolated and
            renormalised when the scene has normals, else the geometric face normal
            ``normalize((v1 - v0) x (v2 - v0))``. It is **not** flipped towards the camera: a
            back face seen from behind keeps its outward normal (shaders decide). Zeros on
            background.
        uv: (H, W, S, 2) float32 texture coordinates (zeros when the scene has no uv).
        duv_dx, duv_dy: (H, W, S, 2) float32 exact screen-space derivatives of uv per pixel
            (x right, y down); zeros without uv and on background.
        sample_offsets: (S, 2) float32 sample positions in the pixel, in [0, 1)^2.
        pattern: the sample pattern's name (static).
    """

    tri_id: jax.Array
    material_id: jax.Array
    depth: jax.Array
    position: jax.Array
    normal: jax.Array
    uv: jax.Array
    duv_dx: jax.Array
    duv_dy: jax.Array
    sample_offsets: jax.Array
    pattern: str = dataclasses.field(metadata=dict(static=True), default="rotated")

    @property
    def spp(self) -> int:
        return int(self.tri_id.shape[-1])

    @property
    def shape(self) -> tuple[int, int, int]:
        """(H, W, S)."""
        return tuple(self.tri_id.shape)


@jax.jit
def _face_normals(vertices, faces):
    t = vertices[faces]
    n = jnp.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    return n / jnp.maximum(jnp.linalg.norm(n, axis=-1, keepdims=True), jnp.finfo(n.dtype).tiny)


@jax.jit
def _normalize(n):
    length = jnp.linalg.norm(n, axis=-1, keepdims=True)
    return jnp.where(length > 0, n / jnp.where(length > 0, length, 1.0), 0.0)


def gbuffer(scene: Scene, camera: Camera | None = None, *, spp: int = 16, pattern: str = "rotated",
            cull_backfaces: bool = False, min_capacity: int = 0, min_faces: int = 64) -> SceneGBuffer:
    """Rasterize ``scene`` and fill a deferred :class:`SceneGBuffer`.

    Args:
        scene: a :class:`~jaxrtg.scene.Scene`.
        camera: a single camera; ``None`` uses ``scene.camera``.
        spp, pattern: samples per pixel and pattern (see :func:`~jaxrtg.raster.rasterize`).
        cull_backfaces: passed to the rasterizer.
        min_capacity, min_faces: passed to the rasterizer (lower bounds of its pair lists and
            padded mesh, see :func:`~jaxrtg.raster.plan_raster`): scenes of one size (as many
            vertices and faces) then share one compiled kernel. The NumPy twin has no such lists
            and takes neither, as ``reference.raster.rasterize``.

    Example:
        >>> from jaxrtg.scene import cornell_box
        >>> s = cornell_box(width=32, height=32)
        >>> g = gbuffer(s, spp=4)
        >>> g.normal.shape, g.pattern
        ((32, 32, 4, 3), 'rotated')
    """
    if not isinstance(scene, Scene):
        raise InputError(f"gbuffer needs a jaxrtg.scene.Scene, got {type(scene).__name__}")
    camera = scene.camera if camera is None else camera
    if camera is None:
        raise InputError(f"scene {scene.name!r} has no default camera; pass camera=")
    if not isinstance(camera, Camera) or np.ndim(camera.eye) != 1:
        raise InputError("gbuffer needs a single jaxrtg.scene.Camera (vmap over gbuffer for stacks)")
    g = rasterize(scene.vertices, scene.faces, camera, spp=spp, pattern=pattern, cull_backfaces=cull_backfaces,
                  min_capacity=min_capacity, min_faces=min_faces)
    dtype = compute_dtype(scene.vertices)
    as_j = lambda a: None if a is None else jnp.asarray(a, dtype)  # noqa: E731
    return _fields(g.tri_id, g.depth, g.sample_offsets, as_j(scene.vertices), jnp.asarray(scene.faces),
                   jnp.asarray(scene.face_material), as_j(scene.normals), as_j(scene.uv), camera, pattern=pattern)


@functools.partial(jax.jit, static_argnames=("pattern",))
def _fields(tri, depth, offsets, v, f, face_material, normals, uv, camera, pattern: str) -> SceneGBuffer:
    """Everything after visibility, in one jitted function (eager ops on (H, W, S, C) arrays
    would each allocate and copy hundreds of MB at 1280x720x16)."""
    hit = tri >= 0
    material = jnp.where(hit, face_material[jnp.maximum(tri, 0)], -1)
    # One interpolation of all per-vertex channels: position (3), [normal (3)], [uv (2)].
    columns = [v] + [a for a in (normals, uv) if a is not None]
    attrs = jnp.concatenate(columns, axis=1)
    nch = attrs.shape[1]
    attrs, duv_dx, duv_dy = _planar(tri, offsets, camera.to_view(v), f, attrs, camera,
                                    deriv_from=nch - 2 if uv is not None else nch)
    position = attrs[..., :3]
    if normals is not None:
        normal = _normalize(attrs[..., 3:6])
    else:
        normal = jnp.where(hit[..., None], _face_normals(v, f)[jnp.maximum(tri, 0)], 0.0)
    if uv is not None:
        uvs = attrs[..., -2:]
    else:
        uvs = duv_dx = duv_dy = jnp.zeros(tri.shape + (2,), v.dtype)
    f32 = lambda a: a.astype(jnp.float32)  # noqa: E731
    return SceneGBuffer(tri_id=tri, material_id=material.astype(jnp.int32), depth=f32(depth),
                        position=f32(position), normal=f32(normal), uv=f32(uvs), duv_dx=f32(duv_dx),
                        duv_dy=f32(duv_dy), sample_offsets=offsets, pattern=pattern)
