"""Pinhole camera: a JAX pytree, so functions of a camera jit and vmap over stacked cameras.

Conventions (used by the rasterizer, G-buffers and every renderer in jaxrtg):

- World space is right-handed. The camera looks along ``forward``; ``right`` and ``up`` span the
  image plane; ``(right, up, forward)`` is orthonormal with ``right = normalize(forward × up_hint)``.
- Pixel (x, y) covers [x, x+1) × [y, y+1); x grows to the right, y grows downwards; the image is
  ``height`` rows of ``width`` pixels. Continuous pixel coordinates are floats in [0, W) × [0, H).
- Depth is the view-space distance along ``forward`` (not the Euclidean distance, not NDC).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxrtg.errors import InputError


def _unit(v: np.ndarray, name: str) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64).reshape(3)
    if not np.all(np.isfinite(v)):
        raise InputError(f"{name} must be finite, got {v.tolist()}")
    n = float(np.linalg.norm(v))
    if n == 0.0:
        raise InputError(f"{name} must be non-zero")
    return v / n


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Camera:
    """A pinhole camera.

    Attributes:
        eye: (3,) camera centre in world space.
        right, up, forward: (3,) orthonormal camera axes in world space.
        tan_half_fov: () tan(fov_y / 2).
        near, far: () clipping distances along ``forward`` (near > 0).
        width, height: image size in pixels (static: part of the pytree structure).

    Build one with :meth:`Camera.look_at`. Stack cameras with ``jax.tree.map(jnp.stack, ...)``
    (see :func:`stack_cameras`) to vmap a renderer over them.
    """

    eye: jax.Array
    right: jax.Array
    up: jax.Array
    forward: jax.Array
    tan_half_fov: jax.Array
    near: jax.Array
    far: jax.Array
    width: int = dataclasses.field(metadata=dict(static=True), default=64)
    height: int = dataclasses.field(metadata=dict(static=True), default=64)

    @staticmethod
    def look_at(eye, target, up, fov_y_deg: float, width: int, height: int, *,
                near: float = 1e-3, far: float = 1e6) -> "Camera":
        """Camera at ``eye`` looking at ``target``; ``up`` is a hint (need not be orthogonal).

        Args:
            eye, target, up: (3,) world-space points / direction.
            fov_y_deg: vertical field of view in degrees, in (0, 180).
            width, height: image size in pixels (>= 1).
            near, far: clip distances along the view axis, 0 < near < far.

        Example:
            >>> cam = Camera.look_at([0, 0, 5], [0, 0, 0], [0, 1, 0], 45.0, 64, 48)
            >>> xy, depth = cam.project([[0.0, 0.0, 0.0]])
            >>> [round(float(v), 3) for v in xy[0]], round(float(depth[0]), 3)
            ([32.0, 24.0], 5.0)
        """
        eye_np = np.asarray(eye, dtype=np.float64).reshape(3)
        target_np = np.asarray(target, dtype=np.float64).reshape(3)
        if not (np.all(np.isfinite(eye_np)) and np.all(np.isfinite(target_np))):
            raise InputError("camera eye and target must be finite")
        forward = _unit(target_np - eye_np, "camera direction (target - eye)")
        up_hint = _unit(up, "camera up")
        right = np.cross(forward, up_hint)
        if np.linalg.norm(right) < 1e-9:
            raise InputError("camera up is parallel to the view direction")
        right /= np.linalg.norm(right)
        true_up = np.cross(right, forward)
        if not (0.0 < float(fov_y_deg) < 180.0):
            raise InputError(f"fov_y_deg must be in (0, 180), got {fov_y_deg}")
        if int(width) < 1 or int(height) < 1:
            raise InputError(f"camera size must be >= 1 pixel, got {width}x{height}")
        if not (0.0 < near < far):
            raise InputError(f"need 0 < near < far, got near={near}, far={far}")
        f32 = lambda a: jnp.asarray(a, dtype=jnp.float32)  # noqa: E731
        return Camera(
            eye=f32(eye_np), right=f32(right), up=f32(true_up), forward=f32(forward),
            tan_half_fov=f32(math.tan(math.radians(float(fov_y_deg)) / 2.0)),
            near=f32(near), far=f32(far), width=int(width), height=int(height),
        )

    @property
    def aspect(self) -> float:
        return self.width / self.height

    @property
    def fov_y_deg(self):
        return jnp.degrees(2.0 * jnp.arctan(self.tan_half_fov))

    def to_view(self, points) -> jax.Array:
        """World points (..., 3) -> view-space (x right, y up, z forward) (..., 3)."""
        p = jnp.asarray(points) - self.eye.astype(jnp.result_type(points, jnp.float32))
        basis = jnp.stack([self.right, self.up, self.forward]).astype(p.dtype)
        return p @ basis.T

    def view_to_pixel(self, view) -> jax.Array:
        """View-space points (..., 3) -> continuous pixel coordinates (..., 2) (y down)."""
        view = jnp.asarray(view)
        z = view[..., 2]
        sy = self.tan_half_fov.astype(view.dtype)
        sx = sy * self.aspect
        x_ndc = view[..., 0] / (z * sx)
        y_ndc = view[..., 1] / (z * sy)
        px = (x_ndc + 1.0) * 0.5 * self.width
        py = (1.0 - y_ndc) * 0.5 * self.height
        return jnp.stack([px, py], axis=-1)

    def project(self, points):
        """World points (N, 3) -> (pixel_xy (N, 2), depth (N,)); depth along ``forward``.

        Points behind the camera get a negative depth and meaningless pixel coordinates.
        """
        view = self.to_view(points)
        return self.view_to_pixel(view), view[..., 2]

    def generate_rays(self, pixel_xy):
        """Continuous pixel coordinates (..., 2) -> (origins (..., 3), unit directions (..., 3))."""
        xy = jnp.asarray(pixel_xy, dtype=jnp.result_type(pixel_xy, jnp.float32))
        sy = self.tan_half_fov.astype(xy.dtype)
        sx = sy * self.aspect
        x_ndc = xy[..., 0] / self.width * 2.0 - 1.0
        y_ndc = 1.0 - xy[..., 1] / self.height * 2.0
        d = (x_ndc[..., None] * sx * self.right.astype(xy.dtype)
             + y_ndc[..., None] * sy * self.up.astype(xy.dtype)
             + self.forward.astype(xy.dtype))
        d = d / jnp.linalg.norm(d, axis=-1, keepdims=True)
        o = jnp.broadcast_to(self.eye.astype(xy.dtype), d.shape)
        return o, d


def stack_cameras(cameras) -> Camera:
    """Stack N cameras of one image size into one batched Camera (every array leaf gains a
    leading (N,) axis) for ``jax.vmap``."""
    cameras = list(cameras)
    sizes = {(c.width, c.height) for c in cameras}
    if len(sizes) != 1:
        raise InputError(f"cameras to stack must share one image size, got {sorted(sizes)}")
    return jax.tree.map(lambda *xs: jnp.stack(xs), *cameras)
